//! Helpers shared by the integration tests: run the real binary on a temporary profile, read
//! its outputs (CSV columns by their header names).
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

/// A path inside the repository.
pub fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// Writes `profile` and runs it (lock-step on the emulator) into a fresh output directory.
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

/// The shipped plant.toml with every sensor's noise σ four times the shipped (load cell 8 N,
/// positions 8 µm, speed 0.4 mm/s, pressures 20 kPa), written to a temp file.
pub fn plant_with_four_times_the_noise(name: &str) -> PathBuf {
    let mut plant = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    for (from, to) in [
        ("force_sigma_n = 2.0 ", "force_sigma_n = 8.0 "),
        ("position_sigma_m = 2.0e-6 ", "position_sigma_m = 8.0e-6 "),
        ("speed_sigma_m_s = 1.0e-4 ", "speed_sigma_m_s = 4.0e-4 "),
        ("pressure_sigma_pa = 5.0e3 ", "pressure_sigma_pa = 2.0e4 "),
    ] {
        assert!(plant.contains(from), "plant.toml has no `{from}`");
        plant = plant.replace(from, to);
    }
    let p = tmp(&format!("{name}-plant.toml"));
    std::fs::write(&p, plant).unwrap();
    p
}

/// The shipped bench.toml with `from` replaced by `to`, written to a temp file.
pub fn bench_with(name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo("bench-profiles/bench.toml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "bench.toml has no `{from}`");
        text = text.replace(from, to);
    }
    let p = tmp(&format!("{name}-bench.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// A JSON file.
pub fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The CSV files of an output directory, sorted.
pub fn csvs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("run-"))
        })
        .collect();
    v.sort();
    v
}

/// A run's CSV: its header and rows.
pub struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    /// Reads `p`; every line must be whole (as many fields as the header).
    pub fn read(p: &Path) -> Self {
        let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        Self::parse(p, &text)
    }

    /// Reads a CSV its writer was killed over (SIGKILL): the last line may be cut (a write
    /// stopped between pages), every other one must be whole.
    pub fn read_killed(p: &Path) -> Self {
        let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let whole = match text.rfind('\n') {
            Some(i) => &text[..=i],
            None => "",
        };
        Self::parse(p, whole)
    }

    fn parse(p: &Path, text: &str) -> Self {
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .unwrap_or("")
            .split(',')
            .map(str::to_string)
            .collect();
        let rows: Vec<Vec<String>> = lines
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        for (i, r) in rows.iter().enumerate() {
            assert_eq!(
                r.len(),
                header.len(),
                "{}: row {} is torn: {r:?}",
                p.display(),
                i + 1
            );
        }
        assert!(
            text.is_empty() || text.ends_with('\n'),
            "{}: the last line is torn",
            p.display()
        );
        Self { header, rows }
    }

    /// The index of column `name`.
    pub fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column `{name}` in {:?}", self.header))
    }

    /// Every value of column `name`.
    pub fn column(&self, name: &str) -> Vec<&str> {
        let c = self.col(name);
        self.rows.iter().map(|r| r[c].as_str()).collect()
    }

    /// Column `name` as numbers.
    pub fn numbers(&self, name: &str) -> Vec<f64> {
        self.column(name)
            .iter()
            .map(|v| v.parse().unwrap())
            .collect()
    }

    /// The row of cycle `k`.
    pub fn at(&self, k: u64) -> &Vec<String> {
        let c = self.col("cycle");
        self.rows
            .iter()
            .find(|r| r[c] == k.to_string())
            .unwrap_or_else(|| panic!("no cycle {k}"))
    }

    /// `name` in row `r`.
    pub fn get<'a>(&self, r: &'a [String], name: &str) -> &'a str {
        &r[self.col(name)]
    }
}

/// The file names in a campaign folder ending in `suffix` (`""`: all), sorted; temp and lock
/// files (starting with `.`) and the two tables (results, frequency response) left out.
pub fn file_names(dir: &Path, suffix: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| {
            !n.starts_with('.')
                && n.ends_with(suffix)
                && n != "frequency_response.csv"
                && n != "results.csv"
        })
        .collect();
    v.sort();
    v
}

/// A summary.json without what is measured on the host's clock (compute times).
pub fn summary_untimed(mut s: serde_json::Value) -> serde_json::Value {
    for e in s["runs"].as_array_mut().unwrap() {
        e["loop"]["compute_us"] = serde_json::Value::Null;
    }
    s
}
