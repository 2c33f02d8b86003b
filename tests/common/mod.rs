//! Helpers shared by the integration tests: run the real binary on a temporary profile.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh path under the temp dir for this test process.
pub fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("hivc-it-{}-{name}", std::process::id()))
}

/// `hivc-bench ARGS` from the repository root.
pub fn hivc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run hivc-bench")
}

/// Writes `profile` and runs it in lock-step into a fresh output directory.
pub fn run_profile(name: &str, profile: &str, extra: &[&str]) -> (Output, PathBuf) {
    let out = tmp(name);
    let _ = std::fs::remove_dir_all(&out);
    let prof = out.with_extension("toml");
    std::fs::write(&prof, profile).unwrap();
    let mut args = vec![
        "run",
        prof.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    (hivc(&args), out)
}

/// A JSON file.
pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap()
}

/// The CSV files of an output directory, sorted.
pub fn csvs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    v.sort();
    v
}

/// The rows of a run's CSV, split on commas (header dropped).
pub fn rows(csv: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// Column indices of the CSV.
pub const COL_CYCLE: usize = 0;
pub const COL_PHASE: usize = 2;
pub const COL_X_D_REF: usize = 7;
pub const COL_U_T: usize = 15;
pub const COL_U_D: usize = 16;
pub const COL_LIMIT: usize = 24;
