//! What a campaign's bookkeeping costs per run as the campaign grows, for 1 000 to 100 000
//! runs (made-up finished runs: six modes per condition, as Table 2): scoring each run as it
//! finishes (`Scorer::add`), scoring the whole campaign again (`score`) and serialising
//! summary.json, the rewrite done at the end, on signals and at most every second during a
//! campaign. The reference, measured in the same run, is the old scheme at 1 000 runs: every
//! run re-scored the whole campaign and rewrote summary.json, so its cost grew with the square
//! of the runs (the reference re-scores with today's one-pass `score`; the old scoring was itself
//! quadratic, so the old scheme was slower still). Run: `cargo bench --bench bookkeeping` (HIVC_BENCH_SMOKE=1: 1 000 runs only).

use std::hint::black_box;
use std::time::Instant;

use hivc_bench::output::summary::{Finished, Scorer, fixtures, score};
use hivc_bench::rt::control::Mode;
use hivc_bench::rt::cycle::Outcome;

fn campaign(n: usize) -> Vec<Finished> {
    (0..n)
        .map(|i| {
            let mut f = fixtures::finished(
                i,
                Mode::ALL[i % Mode::ALL.len()],
                Outcome::Completed,
                10.0,
                1000,
            );
            f.spec.condition = i / 6;
            f
        })
        .collect()
}

fn summary_json(runs: &[Finished]) -> usize {
    let entries = score(runs);
    let v = serde_json::json!({ "profile": "bench", "runs": entries });
    serde_json::to_string_pretty(&v).map_or(0, |s| s.len())
}

fn main() {
    let smoke = std::env::var_os("HIVC_BENCH_SMOKE").is_some();
    let sizes: &[usize] = if smoke {
        &[1_000]
    } else {
        &[1_000, 10_000, 100_000]
    };
    // the old scheme at 1 000 runs: score all + rewrite after every run
    let old_n = if smoke { 200 } else { 1_000 };
    let runs = campaign(old_n);
    let start = Instant::now();
    for k in 1..=old_n {
        black_box(summary_json(&runs[..k]));
    }
    let old_per_run_us = start.elapsed().as_secs_f64() / old_n as f64 * 1e6;
    println!(
        "reference (old: whole campaign re-scored and summary.json rewritten after every run), {old_n} runs: {old_per_run_us:.0} us per run"
    );
    for &n in sizes {
        let runs = campaign(n);
        let start = Instant::now();
        let mut scorer = Scorer::default();
        for f in &runs {
            black_box(scorer.add(f));
        }
        let add_us = start.elapsed().as_secs_f64() / n as f64 * 1e6;
        let start = Instant::now();
        let bytes = summary_json(&runs);
        let rewrite_s = start.elapsed().as_secs_f64();
        println!(
            "{n} runs: {add_us:.2} us per run as it finishes (the old scheme: {:.0}x that at {old_n} runs); one rewrite of summary.json {rewrite_s:.3} s ({:.1} MB, {:.2} us per run)",
            old_per_run_us / add_us,
            bytes as f64 / 1e6,
            rewrite_s / n as f64 * 1e6
        );
    }
}
