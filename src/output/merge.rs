//! `hivc-bench merge OUT SHARD_DIR...`: the shards of one campaign (`run --shard I/N`, each
//! on its own machine or scheduler slot) joined into one campaign folder: the CSVs copied,
//! one summary and one manifest in profile order, the tables printed. The shards must be of
//! the same profile, configuration and seed, each index from 1 to N exactly once, and none
//! still running. Since a shard holds whole conditions (every mode with its `none` run), the
//! shards' scores are the campaign's and the merge only joins them.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::output::outdir::{OutDir, OutError, Reuse};
use crate::plan::profile::ShardPart;

/// Why shards cannot be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error(transparent)]
    File(Box<bench_config::fsio::FileError>),
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not valid JSON: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{} is not a shard (its manifest has no `shard`; was it run with --shard?)", dir.display())]
    NotAShard { dir: PathBuf },
    #[error("{} is still running (or was killed: its manifest says `running`)", dir.display())]
    Running { dir: PathBuf },
    #[error("{} is of another campaign: its {what} is {theirs}, the first shard's is {ours}", dir.display())]
    Mismatch {
        dir: PathBuf,
        what: &'static str,
        ours: String,
        theirs: String,
    },
    #[error("shard {index}/{count} is given twice ({} and {})", first.display(), second.display())]
    Twice {
        index: u64,
        count: u64,
        first: PathBuf,
        second: PathBuf,
    },
    #[error("{}: {what}", dir.display())]
    BadRun { dir: PathBuf, what: String },
    #[error("runs missing from completed shards: {missing:?} of {runs}")]
    RunsMissing { missing: Vec<u64>, runs: u64 },
    #[error("shards missing: {missing:?} of {count}")]
    Missing { missing: Vec<u64>, count: u64 },
    #[error("the merged campaign needs about {} (its copies, JSON and the 1 MiB reserve), but {} has only {} free", crate::plan::budget::human_bytes(*.need), .path.display(), crate::plan::budget::human_bytes(*.free))]
    NoSpace { need: u64, free: u64, path: PathBuf },
    #[error("{} is there already; merge into a new folder (nothing was written)", path.display())]
    Taken { path: PathBuf },
    #[error("no shard folders given")]
    Empty,
    #[error(transparent)]
    Out(#[from] OutError),
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// One shard folder as read.
struct ShardDir {
    dir: PathBuf,
    part: ShardPart,
    manifest: Value,
    summary: Value,
}

impl ShardDir {
    /// The runs of `file` (`manifest` or `summary`) of this shard.
    fn runs<'a>(&'a self, file: &'a Value) -> impl Iterator<Item = &'a Value> + 'a {
        self.array(file, "runs")
    }

    /// The elements of the array `key` of `file`.
    fn array<'a>(&'a self, file: &'a Value, key: &'a str) -> impl Iterator<Item = &'a Value> + 'a {
        file[key].as_array().into_iter().flatten()
    }
}

fn read_json(path: PathBuf) -> Result<Value, MergeError> {
    let text = bench_config::fsio::read_text_inside(&path, bench_config::fsio::Kind::Summary)
        .map_err(|e| MergeError::File(Box::new(e)))?;
    serde_json::from_str(&text).map_err(|source| MergeError::Json { path, source })
}

fn read_shard(dir: &Path) -> Result<ShardDir, MergeError> {
    let manifest = read_json(dir.join("manifest.json"))?;
    let summary = read_json(dir.join("summary.json"))?;
    let Ok(part) = serde_json::from_value::<ShardPart>(manifest["shard"].clone()) else {
        return Err(MergeError::NotAShard { dir: dir.into() });
    };
    if manifest["outcome"] == "running" {
        return Err(MergeError::Running { dir: dir.into() });
    }
    if part.index < 1 || part.index > part.count || part.conditions < part.count as usize {
        return Err(MergeError::BadRun {
            dir: dir.into(),
            what: format!(
                "its manifest's shard {}/{} of {} conditions is not one `run --shard` writes",
                part.index, part.count, part.conditions
            ),
        });
    }
    Ok(ShardDir {
        dir: dir.into(),
        part,
        manifest,
        summary,
    })
}

/// What every shard of one campaign has the same: the inputs, the build and the shard plan.
const SAME: [&str; 8] = [
    "profile",
    "config_sha256",
    "seed",
    "bus",
    "clock",
    "version",
    "git_commit",
    "csv",
];

fn same_campaign(first: &ShardDir, s: &ShardDir) -> Result<(), MergeError> {
    let mismatch = |what: &'static str, ours: String, theirs: String| MergeError::Mismatch {
        dir: s.dir.clone(),
        what,
        ours,
        theirs,
    };
    for what in SAME {
        if s.manifest[what] != first.manifest[what] {
            let (ours, theirs) = (&first.manifest[what], &s.manifest[what]);
            return Err(mismatch(what, ours.to_string(), theirs.to_string()));
        }
    }
    let (a, b) = (first.part, s.part);
    let pairs = [
        ("shard count", a.count as usize, b.count as usize),
        ("number of conditions", a.conditions, b.conditions),
        ("number of runs", a.campaign_runs, b.campaign_runs),
    ];
    for (what, ours, theirs) in pairs {
        if ours != theirs {
            return Err(mismatch(what, ours.to_string(), theirs.to_string()));
        }
    }
    Ok(())
}

/// The shards, checked to be the whole of one campaign, in shard order.
fn check(mut shards: Vec<ShardDir>) -> Result<Vec<ShardDir>, MergeError> {
    let Some(first) = shards.first() else {
        return Err(MergeError::Empty);
    };
    for s in &shards {
        same_campaign(first, s)?;
    }
    let count = first.part.count as u64;
    shards.sort_by_key(|s| s.part.index);
    for w in shards.windows(2) {
        if w[0].part.index == w[1].part.index {
            return Err(MergeError::Twice {
                index: w[0].part.index as u64,
                count,
                first: w[0].dir.clone(),
                second: w[1].dir.clone(),
            });
        }
    }
    let missing: Vec<u64> = (1..=count)
        .filter(|i| !shards.iter().any(|s| s.part.index as u64 == *i))
        .collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing { missing, count });
    }
    check_runs(&shards)?;
    Ok(shards)
}

/// Every run of every shard belongs to it (its condition is one of the shard's), no run index
/// or CSV name is claimed twice, each summary lists the runs its manifest lists, and a
/// campaign of completed shards has every run.
fn check_runs(shards: &[ShardDir]) -> Result<(), MergeError> {
    let mut seen = std::collections::BTreeMap::new();
    let mut csvs = std::collections::BTreeSet::new();
    for s in shards {
        let bad = |what: String| MergeError::BadRun {
            dir: s.dir.clone(),
            what,
        };
        let mut listed = std::collections::BTreeMap::new();
        for r in s.runs(&s.manifest) {
            let index = run_number(r, &s.part).map_err(bad)?;
            if let Some(other) = seen.insert(index, s.dir.clone()) {
                return Err(bad(format!("run {index} is also in {}", other.display())));
            }
            listed.insert(index, r["csv"].clone());
        }
        let mut summarised = std::collections::BTreeMap::new();
        for r in s.runs(&s.summary) {
            let index = r["index"].as_u64().unwrap_or(u64::MAX);
            summarised.insert(index, r["csv"].clone());
            if let Some(name) = r["csv"].as_str() {
                if !is_run_log_name(name) {
                    return Err(bad(format!(
                        "run {index}'s log `{name}` is not a run log's name (run-….csv or run-….csv.gz in the folder itself)"
                    )));
                }
                if !csvs.insert(name.to_string()) {
                    return Err(bad(format!("the log {name} is named by two runs")));
                }
            }
        }
        if summarised != listed {
            let (summarised, listed): (Vec<_>, Vec<_>) = (
                summarised
                    .iter()
                    .map(|(i, c)| format!("{i} ({c})"))
                    .collect(),
                listed.iter().map(|(i, c)| format!("{i} ({c})")).collect(),
            );
            return Err(bad(format!(
                "its summary.json lists runs {}, its manifest.json {} (index and log)",
                summarised.join(", "),
                listed.join(", ")
            )));
        }
    }
    let campaign_runs = shards[0].part.campaign_runs as u64;
    let completed = shards.iter().all(|s| s.manifest["outcome"] == "completed");
    let absent: Vec<u64> = (1..=campaign_runs)
        .filter(|i| !seen.contains_key(i))
        .collect();
    if completed && !absent.is_empty() {
        return Err(MergeError::RunsMissing {
            missing: absent,
            runs: campaign_runs,
        });
    }
    Ok(())
}

/// A run log's name as `run` writes it: `run-<index>-<name>.csv[.gz]`, no folder in it.
fn is_run_log_name(name: &str) -> bool {
    name.starts_with("run-")
        && (name.ends_with(".csv") || name.ends_with(".csv.gz"))
        && !name.contains('/')
        && crate::output::outdir::stays_inside(name)
}

/// An input copy's name: inside `inputs/`, no folder on the way a link.
fn input_copy_ok(dir: &Path, name: &str) -> bool {
    let rel = Path::new(name);
    if !name.starts_with("inputs/") || !crate::output::outdir::stays_inside(name) {
        return false;
    }
    let mut at = dir.to_path_buf();
    let parents: Vec<_> = rel.parent().into_iter().flat_map(|p| p.iter()).collect();
    parents.iter().all(|part| {
        at.push(part);
        std::fs::symlink_metadata(&at).is_ok_and(|m| m.is_dir())
    })
}

/// A manifest run's index, its condition checked to belong to shard `part`.
fn run_number(r: &Value, part: &ShardPart) -> Result<u64, String> {
    let (Some(index), Some(condition)) = (r["index"].as_u64(), r["condition"].as_u64()) else {
        return Err("a run of its manifest has no index or condition".into());
    };
    let in_range = |n: u64, of: usize| (1..=of as u64).contains(&n);
    if !in_range(index, part.campaign_runs) || !in_range(condition, part.conditions) {
        return Err(format!(
            "run {index} (condition {condition}) is not one of the campaign's {} runs of {} conditions",
            part.campaign_runs, part.conditions
        ));
    }
    if (condition - 1) % part.count as u64 != part.index as u64 - 1 {
        return Err(format!(
            "run {index} is of condition {condition}, which shard {}/{} does not hold (its conditions are {}, {}, …)",
            part.index,
            part.count,
            part.index,
            part.index + part.count
        ));
    }
    Ok(index)
}

/// Every element of `key` in the shards' JSON, sorted by its `index`.
fn joined(shards: &[ShardDir], pick: impl Fn(&ShardDir) -> &Value) -> Vec<Value> {
    let mut v: Vec<Value> = shards
        .iter()
        .flat_map(|s| pick(s).as_array().cloned().unwrap_or_default())
        .collect();
    v.sort_by_key(|r| r["index"].as_u64().unwrap_or(u64::MAX));
    v
}

/// The merged manifest: the first shard's, with every shard's runs, the outcome of all
/// (the first shard that did not complete gives the reason), the time span of all, the
/// summed budget and where each part came from.
fn manifest(shards: &[ShardDir]) -> Value {
    let mut m = shards[0].manifest.clone();
    m["runs"] = Value::Array(joined(shards, |s| &s.manifest["runs"]));
    m["shard"] = Value::Null;
    let failed = shards.iter().find(|s| s.manifest["outcome"] != "completed");
    if let Some(f) = failed {
        for k in ["outcome", "reason", "reason_text"] {
            m[k] = f.manifest[k].clone();
        }
    }
    let strs = |k: &'static str| -> Vec<&str> {
        shards
            .iter()
            .filter_map(|s| s.manifest[k].as_str())
            .collect()
    };
    m["start_utc"] = json!(strs("start_utc").into_iter().min());
    m["end_utc"] = json!(strs("end_utc").into_iter().max());
    let sum = |k: &str| -> f64 {
        shards
            .iter()
            .filter_map(|s| s.manifest["budget"][k].as_f64())
            .sum()
    };
    for k in ["runs", "cycles", "csv_bytes"] {
        m["budget"][k] = json!(sum(k) as u64);
    }
    for k in ["bench_s", "worst_bench_s"] {
        m["budget"][k] = json!(sum(k));
    }
    m["pid"] = json!(std::process::id());
    m["merged_from"] = Value::Array(
        shards
            .iter()
            .map(|s| {
                json!({
                    "dir": s.dir,
                    "shard": s.part,
                    "host": s.manifest["host"],
                    "outcome": s.manifest["outcome"],
                })
            })
            .collect(),
    );
    m
}

/// Files copied from the shards (shard folder, name in both folders), and their bytes in all.
type Copies = (Vec<(PathBuf, String)>, u64);

/// The files copied from the shards. Every name stays inside its folder and is a regular file
/// there (not a link), checked before anything is written.
fn files_to_copy(shards: &[ShardDir]) -> Result<Copies, MergeError> {
    let (mut files, mut bytes) = (Vec::new(), 0u64);
    for s in shards {
        for r in s.runs(&s.summary) {
            if let Some(name) = r["csv"].as_str() {
                files.push((s.dir.clone(), name.to_string()));
            }
        }
    }
    // the inputs are the same for every shard (one config digest): the first shard's copies
    for i in shards[0].array(&shards[0].manifest, "inputs") {
        if let Some(copy) = i["copy"].as_str() {
            if !input_copy_ok(&shards[0].dir, copy) {
                return Err(MergeError::BadRun {
                    dir: shards[0].dir.clone(),
                    what: format!(
                        "the input copy `{copy}` is not a file of its inputs/ folder (or a folder on the way is a link)"
                    ),
                });
            }
            files.push((shards[0].dir.clone(), copy.to_string()));
        }
    }
    for (dir, name) in &files {
        let path = dir.join(name);
        if !crate::output::outdir::stays_inside(name) {
            return Err(MergeError::Read {
                path,
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    "a file name in the shard's summary or manifest leaves its folder",
                ),
            });
        }
        let f = bench_config::fsio::open_inside(&path, bench_config::fsio::Kind::RunLog)
            .map_err(|e| MergeError::File(Box::new(e)))?;
        bytes = bytes.saturating_add(f.get_ref().metadata().map_or(0, |m| m.len()));
    }
    Ok((files, bytes))
}

/// The copies and the merged JSON must fit the free disk at `out`, with the 1 MiB reserve.
fn check_disk(out: &Path, copies_bytes: u64, shards: &[ShardDir]) -> Result<(), MergeError> {
    let json_bytes: u64 = shards
        .iter()
        .map(|s| (s.summary.to_string().len() + s.manifest.to_string().len()) as u64 * 2)
        .sum();
    let need = copies_bytes
        .saturating_add(json_bytes)
        .saturating_add(crate::output::outdir::BALLAST_BYTES as u64);
    match crate::output::outdir::free_bytes(out) {
        Some(free) if need > free => Err(MergeError::NoSpace {
            need,
            free,
            path: out.into(),
        }),
        _ => Ok(()),
    }
}

/// Copies a shard's file into the merged folder (created new, never through a symlink).
fn copy_file(from: &Path, out: &OutDir, name: &str) -> Result<(), MergeError> {
    let path = out.path().join(name);
    let err = |source| MergeError::Write {
        path: path.clone(),
        source,
    };
    // a shard's log must be its own: a link to a file elsewhere is refused
    let mut src =
        bench_config::fsio::open_inside(&from.join(name), bench_config::fsio::Kind::RunLog)
            .map_err(|e| MergeError::File(Box::new(e)))?;
    if let Some(parent) = Path::new(name)
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
    {
        let mut at = out.path().to_path_buf();
        for part in parent.iter() {
            at = bench_config::fsio::subdir(&at, &part.to_string_lossy())
                .map_err(|e| MergeError::File(Box::new(e)))?;
        }
    }
    let mut dst = out.create(name).map_err(err)?;
    std::io::copy(&mut src, &mut dst).map_err(err)?;
    dst.sync_all().map_err(err)
}

/// The files the merge writes besides the copies.
const WRITTEN: [&str; 4] = [
    "summary.json",
    "results.csv",
    "frequency_response.csv",
    "manifest.json",
];

/// Merges `dirs` into `out`; the merged summary's runs. Everything is checked before `out` is
/// made; when a write fails after that (a full disk), what was written is taken away again.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Vec<Value>, MergeError> {
    let shards = check(
        dirs.iter()
            .map(|d| read_shard(d))
            .collect::<Result<_, _>>()?,
    )?;
    let (files, bytes) = files_to_copy(&shards)?;
    check_disk(out, bytes, &shards)?;
    let names = files.iter().map(|(_, n)| n.as_str()).chain(WRITTEN);
    if let Some(taken) = names
        .clone()
        .find(|n| std::fs::symlink_metadata(out.join(n)).is_ok())
    {
        return Err(MergeError::Taken {
            path: out.join(taken),
        });
    }
    let mut dir = OutDir::open(out, Reuse::Refuse)?;
    let mut created = Vec::new();
    match write_merged(&shards, &files, &mut dir, &mut created) {
        Ok(runs) => Ok(runs),
        Err(e) => {
            // only what this merge made is taken back (a file that was there stays)
            let made: Vec<&str> = created.iter().map(String::as_str).collect();
            dir.discard(&made);
            Err(e)
        }
    }
}

fn write_merged(
    shards: &[ShardDir],
    files: &[(PathBuf, String)],
    dir: &mut OutDir,
    created: &mut Vec<String>,
) -> Result<Vec<Value>, MergeError> {
    for (from, name) in files {
        copy_file(from, dir, name)?;
        created.push(name.clone());
    }
    let out = dir.path().to_path_buf();
    let write = |dir: &mut OutDir, name: &str, bytes: &[u8]| {
        dir.write_atomic(name, bytes)
            .map_err(|source| MergeError::Write {
                path: out.join(name),
                source,
            })
    };
    let pretty = |v: &Value| serde_json::to_string_pretty(v).unwrap_or_default() + "\n";
    let runs = joined(shards, |s| &s.summary["runs"]);
    let profile = shards[0].summary["profile"].clone();
    let summary = json!({ "profile": profile, "runs": runs });
    created.push("summary.json".into());
    write(dir, "summary.json", pretty(&summary).as_bytes())?;
    let results = crate::output::results::results_csv(&runs).map_err(|e| MergeError::Write {
        path: out.join("results.csv"),
        source: std::io::Error::other(e),
    })?;
    created.push("results.csv".into());
    write(dir, "results.csv", &results)?;
    let response: Vec<crate::output::summary::ResponseRow> =
        serde_json::from_value(Value::Array(runs.clone())).unwrap_or_default();
    if response
        .iter()
        .any(crate::output::summary::ResponseRow::has_response)
    {
        let csv = crate::output::summary::frequency_response_csv(&response);
        created.push("frequency_response.csv".into());
        write(dir, "frequency_response.csv", csv.as_bytes())?;
    }
    dir.release_ballast();
    created.push("manifest.json".into());
    write(dir, "manifest.json", pretty(&manifest(shards)).as_bytes())?;
    Ok(runs)
}
