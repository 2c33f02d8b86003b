//! A lock-step campaign on one core, measured side by side in the same run (trials alternate
//! so that the host's load hits each alike; medians reported):
//! - Table 2 + Table 3 with `--jobs 1` and full CSVs: bench seconds per wall second (goal
//!   ≥ 120× real time);
//! - the same with `--csv none`: the logs' share of the campaign, (full − none) / full less
//!   what the report's time-series figures (drawn only from logs) add, measured by `report` on
//!   both folders (goal ≤ 10 %); the share with those figures beside it;
//! - the README's main job as a user types it (`run bench-profiles/paper-table2.toml`: two
//!   jobs, full CSVs, the report; goal < 5 s wall);
//! - `report` on Table 2's folder (goal ≤ 0.5 s).
//!
//! Run: `cargo bench --bench campaign_speed` (HIVC_BENCH_SMOKE=1: one trial of smoke.toml).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn run(bin: &str, args: &[&str]) -> f64 {
    let start = Instant::now();
    let o = Command::new(bin)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run hivc-bench");
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    start.elapsed().as_secs_f64()
}

fn bench_s(dir: &Path) -> f64 {
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let m: serde_json::Value = serde_json::from_str(&text).expect("manifest json");
    m["budget"]["bench_s"].as_f64().unwrap_or(0.0)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One trial of every table with full CSVs and with none (`--jobs 1`), and `report` on each
/// folder: [full s, none s, report full s, report none s] and the bench seconds played.
fn one_job_trial(bin: &str, tables: &[&str], out: &Path) -> ([f64; 4], f64) {
    let mut sums = [0.0f64; 4];
    let mut bench_total_s = 0.0;
    for table in tables {
        let profile = format!("bench-profiles/{table}.toml");
        for (k, csv) in ["full", "none"].iter().enumerate() {
            let dir = out.join(format!("{table}-{csv}"));
            let _ = std::fs::remove_dir_all(&dir);
            let d = dir.to_str().unwrap_or_default();
            let args = [
                "run",
                &profile,
                "--lockstep",
                "--jobs",
                "1",
                "--csv",
                csv,
                "--out",
                d,
            ];
            sums[k] += run(bin, &args);
            if k == 0 {
                bench_total_s += bench_s(&dir);
            }
            sums[2 + k] += run(bin, &["report", d]);
        }
    }
    (sums, bench_total_s)
}

fn main() {
    let bin = env!("CARGO_BIN_EXE_hivc-bench");
    let smoke = std::env::var_os("HIVC_BENCH_SMOKE").is_some();
    let tables: &[&str] = if smoke {
        &["smoke"]
    } else {
        &["paper-table2", "paper-table3"]
    };
    let trials = if smoke { 1 } else { 5 };
    let out = std::env::temp_dir().join(format!("hivc-bench-speed-{}", std::process::id()));
    let (mut full, mut none, mut main_job, mut report, mut factor) =
        (vec![], vec![], vec![], vec![], vec![]);
    let mut with_figures = vec![];
    for t in 0..trials {
        let (sums, bench_total_s) = one_job_trial(bin, tables, &out);
        let main_dir = out.join("main");
        let _ = std::fs::remove_dir_all(&main_dir);
        let main_s = run(
            bin,
            &[
                "run",
                &format!("bench-profiles/{}.toml", tables[0]),
                "--out",
                main_dir.to_str().unwrap_or_default(),
            ],
        );
        let figures_s = sums[2] - sums[3];
        println!(
            "trial {t}: full CSV {:.2} s ({:.0}x real time), no CSV {:.2} s, logs {:.1} % ({:.1} % with the report's time series), main job {main_s:.2} s, report {:.2} s",
            sums[0],
            bench_total_s / sums[0],
            sums[1],
            (sums[0] - sums[1] - figures_s) / sums[0] * 100.0,
            (sums[0] - sums[1]) / sums[0] * 100.0,
            sums[2]
        );
        factor.push(bench_total_s / sums[0]);
        full.push(sums[0]);
        none.push(sums[1] + figures_s);
        with_figures.push((sums[0] - sums[1]) / sums[0] * 100.0);
        report.push(sums[2] / tables.len() as f64);
        main_job.push(main_s);
        let _ = std::fs::remove_dir_all(&out);
    }
    let shares: Vec<f64> = full
        .iter()
        .zip(&none)
        .map(|(f, n)| (f - n) / f * 100.0)
        .collect();
    println!(
        "{}: one job with full CSVs {:.0}x real time (median), logs {:.1} % of the campaign ({:.1} % with the report's time series; medians of the per-trial shares), main job ({} as typed) {:.2} s, report {:.2} s per table",
        tables.join(" + "),
        median(factor),
        median(shares),
        median(with_figures),
        tables[0],
        median(main_job),
        median(report)
    );
}
