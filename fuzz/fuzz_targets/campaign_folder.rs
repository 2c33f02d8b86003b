//! Hostile campaign folders for `report`, `compare` and `merge` (issue #21). Two shards of a
//! small campaign are played once (in-process emulator, lock-step, plain CSVs: merge refuses
//! shards of different CSV options, and a gzip cut is tests/files.rs's);
//! each case copies them, damages them as a hostile user or a full disk would (JSON values
//! replaced by huge, negative, wrong-typed or path-like ones, files cut or replaced by bytes,
//! links to a victim file or folder, FIFOs, sparse files beyond the caps, CSV fields made
//! absurd, files removed) and runs one of the three. It must not panic or hang (libFuzzer's
//! -timeout), a refused merge must leave no folder, an accepted one valid JSON, and the victim
//! file and folder the links point at must be untouched.
#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use bench_config::BenchConfig;
use hivc_bench::campaign::play::{self as campaign, Options};
use hivc_bench::output::outdir::{OutDir, Reuse};
use hivc_bench::output::runlog::{CsvOptions, CsvRows};
use hivc_bench::plan::profile::{self, Shard};
use libfuzzer_sys::arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;
use serde_json::Value;

const PROFILE: &str = r#"name = "fuzz-folder"
seed = 2
[defaults]
settle_s = 0.05
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [4.0, 8.0]
cycles = 1
mode = ["none", "gcf1"]
"#;

const VICTIM_TEXT: &str = "the victim's own words\n";

/// The two shards, played once per process.
fn template() -> &'static PathBuf {
    static T: OnceLock<PathBuf> = OnceLock::new();
    T.get_or_init(|| {
        let root = std::env::temp_dir().join(format!("hivc-fuzz-folder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let cfg = BenchConfig::shipped();
        for (i, gzip) in [(1, false), (2, false)] {
            let plan = profile::parse(PROFILE, Path::new("fuzz.toml"), &cfg)
                .expect("the profile")
                .shard(Shard { index: i, count: 2 }, &cfg)
                .expect("a shard");
            let out = root.join(format!("shard-{i}"));
            let mut dir = OutDir::open(&out, Reuse::Refuse).expect("a fresh folder");
            let opts = Options {
                csv: CsvOptions {
                    rows: CsvRows::Full,
                    gzip,
                },
                config_hash: "fuzz".into(),
                ..Options::new(vcan_sim::PlantParams::default(), true)
            };
            campaign::run_campaign(&plan, &cfg, &opts, &mut dir, &mut |_, _| {})
                .expect("the shard runs");
            drop(dir);
            hivc_bench::report::make::write(&out).expect("its report");
        }
        root
    })
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("case folder");
    for e in std::fs::read_dir(from).expect("template").flatten() {
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            copy_tree(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).expect("copy");
        }
    }
}

/// Every file of the case's shards, relative to the case folder.
fn files(case: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for s in ["shard-1", "shard-2"] {
        let d = case.join(s);
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            if !n.starts_with('.') {
                v.push(PathBuf::from(s).join(n));
            }
        }
        v.push(PathBuf::from(s).join("inputs/profile.toml"));
    }
    v.sort();
    v
}

/// A value a hostile edit puts into a JSON document.
fn wild_json(u: &mut Unstructured) -> Result<Value> {
    Ok(match u.int_in_range(0..=13u8)? {
        0 => serde_json::json!(1e308),
        1 => serde_json::json!(-1e308),
        2 => serde_json::json!(-1),
        3 => serde_json::json!(u64::MAX),
        4 => serde_json::json!(0),
        5 => Value::Null,
        6 => Value::String("../victim.txt".into()),
        7 => Value::String("/etc/passwd".into()),
        8 => Value::String("running".into()),
        9 => serde_json::json!([]),
        10 => serde_json::json!({}),
        11 => Value::String("x".repeat(u.int_in_range(0..=100_000usize)?)),
        12 => serde_json::json!(u.arbitrary::<f64>()?),
        _ => serde_json::json!(u.arbitrary::<i64>()?),
    })
}

/// Replaces one node of `v` (found by a random walk) with a wild value.
fn edit_json(v: &mut Value, u: &mut Unstructured) -> Result<()> {
    let mut node = v;
    loop {
        let n = match node {
            Value::Array(a) => a.len(),
            Value::Object(o) => o.len(),
            _ => 0,
        };
        if n == 0 || u.ratio(1, 4)? {
            *node = wild_json(u)?;
            return Ok(());
        }
        let k = u.choose_index(n)?;
        node = match node {
            Value::Array(a) => &mut a[k],
            Value::Object(o) => o.values_mut().nth(k).expect("k < len"),
            _ => unreachable!(),
        };
    }
}

const WILD_FIELDS: [&str; 9] = [
    "1e308", "-1e308", "NaN", "inf", "-inf", "1e-308", "abc", "", "99999999999999999999999",
];

/// One damage to the case.
fn damage(case: &Path, u: &mut Unstructured) -> Result<()> {
    let all = files(case);
    if all.is_empty() {
        return Ok(());
    }
    let rel = &all[u.choose_index(all.len())?];
    let p = case.join(rel);
    let replace = |p: &Path| {
        let _ = std::fs::remove_file(p);
    };
    // the harness itself reads and cuts only plain files (an earlier damage may have left a
    // FIFO, a link or a sparse giant there)
    let plain = std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_file() && m.len() < 4 << 20);
    match u.int_in_range(0..=9u8)? {
        0 | 1 if plain => {
            let Ok(text) = std::fs::read_to_string(&p) else { return Ok(()) };
            let Ok(mut v) = serde_json::from_str::<Value>(&text) else { return Ok(()) };
            edit_json(&mut v, u)?;
            let _ = std::fs::write(&p, v.to_string());
        }
        2 if plain => {
            let len = std::fs::metadata(&p).map_or(0, |m| m.len());
            let cut = u.int_in_range(0..=len)?;
            let _ = std::fs::OpenOptions::new().write(true).open(&p).and_then(|f| f.set_len(cut));
        }
        3 => {
            let bytes: Vec<u8> = u.arbitrary()?;
            replace(&p);
            let _ = std::fs::write(&p, bytes);
        }
        4 => {
            replace(&p);
            let target = match u.int_in_range(0..=2u8)? {
                0 => case.join("victim.txt"),
                1 => case.join("no-such-file"),
                _ => case.join(&all[u.choose_index(all.len())?]),
            };
            let _ = std::os::unix::fs::symlink(target, &p);
        }
        5 => {
            replace(&p);
            let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).expect("path");
            // SAFETY: a valid NUL-terminated path.
            unsafe { libc::mkfifo(c.as_ptr(), 0o644) };
        }
        6 => {
            replace(&p);
            let big = [10 << 20, 65 << 20, 5 << 30][u.choose_index(3)?];
            let _ = std::fs::File::create(&p).and_then(|f| f.set_len(big));
        }
        7 if plain => {
            // a field of a plain CSV line made absurd
            let Ok(text) = std::fs::read_to_string(&p) else { return Ok(()) };
            let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
            if lines.len() > 1 {
                let i = 1 + u.choose_index(lines.len() - 1)?;
                let mut f: Vec<String> = lines[i].split(',').map(str::to_string).collect();
                let j = u.choose_index(f.len())?;
                f[j] = WILD_FIELDS[u.choose_index(WILD_FIELDS.len())?].into();
                lines[i] = f.join(",");
                let _ = std::fs::write(&p, lines.join("\n") + "\n");
            }
        }
        0..=2 | 7 => {}
        8 => replace(&p),
        _ => {
            // the plots folder a link to the victim folder, or a file
            let plots = case.join(rel.iter().next().expect("shard")).join("plots");
            let _ = std::fs::remove_dir_all(&plots);
            if u.arbitrary::<bool>()? {
                let _ = std::os::unix::fs::symlink(case.join("victim-dir"), &plots);
            } else {
                let _ = std::fs::write(&plots, "not a folder");
            }
        }
    }
    Ok(())
}

static CASE: AtomicU64 = AtomicU64::new(0);

fuzz_target!(|data: &[u8]| {
    let t = template();
    let case = t.join(format!("case-{}", CASE.fetch_add(1, Ordering::Relaxed)));
    let _ = std::fs::remove_dir_all(&case);
    copy_tree(&t.join("shard-1"), &case.join("shard-1"));
    copy_tree(&t.join("shard-2"), &case.join("shard-2"));
    std::fs::write(case.join("victim.txt"), VICTIM_TEXT).expect("victim");
    std::fs::create_dir_all(case.join("victim-dir")).expect("victim folder");
    let mut u = Unstructured::new(data);
    let action = u.int_in_range(0..=3u8).unwrap_or(0);
    for _ in 0..u.int_in_range(1..=4u8).unwrap_or(1) {
        if damage(&case, &mut u).is_err() {
            break;
        }
    }
    let (s1, s2, out) = (case.join("shard-1"), case.join("shard-2"), case.join("out"));
    match action {
        0 => {
            if hivc_bench::report::make::write(&s1).is_ok() {
                assert!(s1.join("report.md").is_file(), "a report that says ok is there");
            }
        }
        1 => {
            let _ = hivc_bench::report::compare::write(&s1, &s2, &out);
        }
        _ => {
            let dirs = if action == 2 { vec![s1, s2] } else { vec![s2.clone(), s1, s2] };
            match hivc_bench::output::merge::merge(&dirs, &out) {
                Ok(_) => {
                    for f in ["manifest.json", "summary.json"] {
                        let text = std::fs::read_to_string(out.join(f)).expect("merged file");
                        serde_json::from_str::<Value>(&text).expect("valid JSON");
                    }
                }
                Err(e) => assert!(!out.exists(), "a refused merge leaves no folder: {e}"),
            }
        }
    }
    assert_eq!(
        std::fs::read_to_string(case.join("victim.txt")).expect("victim"),
        VICTIM_TEXT,
        "nothing written through a link"
    );
    assert_eq!(
        std::fs::read_dir(case.join("victim-dir")).expect("victim folder").count(),
        0,
        "nothing written into a linked folder"
    );
    let _ = std::fs::remove_dir_all(&case);
});
