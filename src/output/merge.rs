//! `hivc-bench merge OUT SHARD_DIR...`: the shards of one campaign (`run --shard I/N`, each
//! on its own machine or scheduler slot) joined into one campaign folder: the CSVs copied,
//! one summary and one manifest in profile order, the tables printed. The shards must be of
//! the same profile, configuration and seed, each index from 1 to N exactly once, and none
//! still running. Since a shard holds whole conditions (every mode with its `none` run), the
//! shards' scores are the campaign's and the merge only joins them.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::output::outdir::{OutDir, OutError, Reuse};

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
    #[error("shards missing: {missing:?} of {count}")]
    Missing { missing: Vec<u64>, count: u64 },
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
    index: u64,
    count: u64,
    manifest: Value,
    summary: Value,
}

fn read_json(path: PathBuf) -> Result<Value, MergeError> {
    let text = bench_config::fsio::read_text_inside(&path, bench_config::fsio::Kind::Summary)
        .map_err(|e| MergeError::File(Box::new(e)))?;
    serde_json::from_str(&text).map_err(|source| MergeError::Json { path, source })
}

fn read_shard(dir: &Path) -> Result<ShardDir, MergeError> {
    let manifest = read_json(dir.join("manifest.json"))?;
    let summary = read_json(dir.join("summary.json"))?;
    let shard = &manifest["shard"];
    let (Some(index), Some(count)) = (shard["index"].as_u64(), shard["count"].as_u64()) else {
        return Err(MergeError::NotAShard { dir: dir.into() });
    };
    if manifest["outcome"] == "running" {
        return Err(MergeError::Running { dir: dir.into() });
    }
    Ok(ShardDir {
        dir: dir.into(),
        index,
        count,
        manifest,
        summary,
    })
}

/// The shards, checked to be the whole of one campaign, in shard order.
fn check(mut shards: Vec<ShardDir>) -> Result<Vec<ShardDir>, MergeError> {
    let Some(first) = shards.first() else {
        return Err(MergeError::Empty);
    };
    let (count, base) = (first.count, first.manifest.clone());
    for s in &shards {
        for what in ["profile", "config_sha256", "seed", "bus", "clock"] {
            if s.manifest[what] != base[what] {
                return Err(MergeError::Mismatch {
                    dir: s.dir.clone(),
                    what,
                    ours: base[what].to_string(),
                    theirs: s.manifest[what].to_string(),
                });
            }
        }
        if s.count != count {
            return Err(MergeError::Mismatch {
                dir: s.dir.clone(),
                what: "shard count",
                ours: count.to_string(),
                theirs: s.count.to_string(),
            });
        }
    }
    shards.sort_by_key(|s| s.index);
    for w in shards.windows(2) {
        if w[0].index == w[1].index {
            return Err(MergeError::Twice {
                index: w[0].index,
                count,
                first: w[0].dir.clone(),
                second: w[1].dir.clone(),
            });
        }
    }
    let missing: Vec<u64> = (1..=count)
        .filter(|i| !shards.iter().any(|s| s.index == *i))
        .collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing { missing, count });
    }
    Ok(shards)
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
                    "shard": { "index": s.index, "count": s.count },
                    "host": s.manifest["host"],
                    "outcome": s.manifest["outcome"],
                })
            })
            .collect(),
    );
    m
}

/// Copies a shard's CSV into the merged folder (created new, never through a symlink).
fn copy_csv(from: &Path, out: &OutDir, name: &str) -> Result<(), MergeError> {
    if !crate::output::outdir::stays_inside(name) {
        return Err(MergeError::Read {
            path: from.join(name),
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "a file name in the shard's summary or manifest leaves its folder",
            ),
        });
    }
    let path = out.path().join(name);
    let err = |source| MergeError::Write {
        path: path.clone(),
        source,
    };
    // a shard's log must be its own: a link to a file elsewhere is refused
    let mut src =
        bench_config::fsio::open_inside(&from.join(name), bench_config::fsio::Kind::RunLog)
            .map_err(|e| MergeError::File(Box::new(e)))?;
    let mut dst = out.create(name).map_err(err)?;
    std::io::copy(&mut src, &mut dst).map_err(err)?;
    dst.sync_all().map_err(err)
}

/// Merges `dirs` into `out`; the merged summary's runs.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Vec<Value>, MergeError> {
    let shards = check(
        dirs.iter()
            .map(|d| read_shard(d))
            .collect::<Result<_, _>>()?,
    )?;
    let runs = joined(&shards, |s| &s.summary["runs"]);
    let mut dir = OutDir::open(out, Reuse::Refuse)?;
    for s in &shards {
        for r in s.summary["runs"].as_array().into_iter().flatten() {
            if let Some(name) = r["csv"].as_str() {
                copy_csv(&s.dir, &dir, name)?;
            }
        }
    }
    // the inputs are the same for every shard (one config digest): the first shard's copies
    let inputs = shards[0].manifest["inputs"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    if !inputs.is_empty() {
        let inputs = bench_config::fsio::subdir(dir.path(), "inputs")
            .map_err(|e| MergeError::File(Box::new(e)))?;
        bench_config::fsio::subdir(&inputs, "trajectories")
            .map_err(|e| MergeError::File(Box::new(e)))?;
    }
    for i in &inputs {
        if let Some(copy) = i["copy"].as_str() {
            copy_csv(&shards[0].dir, &dir, copy)?;
        }
    }
    let write = |dir: &mut OutDir, name: &str, v: &Value| {
        let text = serde_json::to_string_pretty(v).unwrap_or_default() + "\n";
        dir.write_atomic(name, text.as_bytes())
            .map_err(|source| MergeError::Write {
                path: out.join(name),
                source,
            })
    };
    let profile = shards[0].summary["profile"].clone();
    write(
        &mut dir,
        "summary.json",
        &json!({ "profile": profile, "runs": runs }),
    )?;
    let response: Vec<crate::output::summary::ResponseRow> =
        serde_json::from_value(Value::Array(runs.clone())).unwrap_or_default();
    if response
        .iter()
        .any(crate::output::summary::ResponseRow::has_response)
    {
        let csv = crate::output::summary::frequency_response_csv(&response);
        dir.write_atomic("frequency_response.csv", csv.as_bytes())
            .map_err(|source| MergeError::Write {
                path: out.join("frequency_response.csv"),
                source,
            })?;
    }
    dir.release_ballast();
    write(&mut dir, "manifest.json", &manifest(&shards))?;
    Ok(runs)
}
