//! Wall time of the Table 2 + Table 3 campaign (lock-step, in-process emulator) with one job
//! and with one job per core, measured side by side: trials alternate (1 job, N jobs, 1 job,
//! …) so that the host's load hits both alike, and the median ratio is reported. Goal on a
//! 2-core machine: ≤ 0.55. Run: `cargo bench --bench campaign_jobs` (it runs the binary cargo
//! built for the bench; the outputs go to a temporary folder and are removed;
//! HIVC_BENCH_SMOKE=1: one trial of smoke.toml).

use std::process::Command;
use std::time::Instant;

fn campaign_s(bin: &str, tables: &[&str], jobs: usize, out: &std::path::Path) -> f64 {
    let _ = std::fs::remove_dir_all(out);
    let start = Instant::now();
    for table in tables {
        let st = Command::new(bin)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["run", &format!("bench-profiles/{table}.toml"), "--out"])
            .arg(out.join(table))
            .args(["--lockstep", "--jobs", &jobs.to_string()])
            .output()
            .expect("run hivc-bench");
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
    }
    let s = start.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(out);
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let bin = env!("CARGO_BIN_EXE_hivc-bench");
    // HIVC_JOBS overrides the parallel side (default: one job per core, as `run` does)
    let cores = std::env::var("HIVC_JOBS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let out = std::env::temp_dir().join(format!("hivc-bench-jobs-{}", std::process::id()));
    let smoke = std::env::var_os("HIVC_BENCH_SMOKE").is_some();
    let tables: &[&str] = if smoke {
        &["smoke"]
    } else {
        &["paper-table2", "paper-table3"]
    };
    let trials = if smoke { 1 } else { 5 };
    let (mut one, mut all, mut ratios) = (vec![], vec![], vec![]);
    for t in 0..trials {
        let a = campaign_s(bin, tables, 1, &out);
        let b = campaign_s(bin, tables, cores, &out);
        println!(
            "trial {t}: 1 job {a:.2} s, {cores} jobs {b:.2} s, ratio {:.2}",
            b / a
        );
        one.push(a);
        all.push(b);
        ratios.push(b / a);
    }
    let (lo, hi) = ratios
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), &r| (l.min(r), h.max(r)));
    println!(
        "{}: 1 job median {:.2} s, {cores} jobs median {:.2} s; ratio median {:.2} (spread {lo:.2}..{hi:.2})",
        tables.join(" + "),
        median(one),
        median(all),
        median(ratios)
    );
}
