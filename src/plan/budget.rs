//! What a campaign will cost before it starts: bench time, cycles and CSV size, and the caps
//! of the bench config that refuse a campaign which would run for ever or fill the disk.

use bench_config::BenchConfig;
use bench_config::located::FieldError;
use serde::Serialize;

use crate::rt::sequencer::Timing;

/// Bytes of one CSV row, on average (fixed decimals per column, `output::csvrow`; measured:
/// 216 on Table 2, 2026-12-21). The free-disk check adds a quarter to it.
pub const CSV_ROW_BYTES: u64 = 230;

/// The planned cost of a campaign.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Budget {
    pub runs: usize,
    /// Bench time of all runs without holds and with a prompt start-up.
    pub bench_s: f64,
    /// The same with every start-up and enable timeout and the longest allowed hold.
    pub worst_bench_s: f64,
    /// The longest single run, worst case.
    pub longest_run_s: f64,
    pub cycles: u64,
    /// The cycles of every run at its longest (every timeout and the longest hold).
    pub worst_cycles: u64,
    /// The full CSVs' expected size (nominal cycles of `CSV_ROW_BYTES`).
    pub csv_bytes: u64,
}

/// The budget of runs with these timings on `bench`.
pub fn of<'a>(bench: &BenchConfig, runs: impl ExactSizeIterator<Item = &'a Timing>) -> Budget {
    let mut b = Budget {
        runs: runs.len(),
        ..Default::default()
    };
    let ts = bench.period_s();
    for t in runs {
        let nominal = t.nominal_cycles();
        let worst = t.worst_cycles();
        b.cycles = b.cycles.saturating_add(nominal);
        b.worst_cycles = b.worst_cycles.saturating_add(worst);
        b.bench_s += nominal as f64 * ts;
        b.worst_bench_s += worst as f64 * ts;
        b.longest_run_s = b.longest_run_s.max(worst as f64 * ts);
    }
    b.csv_bytes = b.cycles.saturating_mul(CSV_ROW_BYTES);
    b
}

impl Budget {
    /// The caps of the bench config the budget breaks, as errors at the document root.
    pub fn check(&self, bench: &BenchConfig) -> Vec<FieldError> {
        let cap = bench.caps().max_run_s;
        let mut e = Vec::new();
        if self.longest_run_s > cap {
            e.push(FieldError::new(
                "",
                format!(
                    "a run lasts up to {} of bench time, more than caps.max_run_s = {} of the bench",
                    human_s(self.longest_run_s),
                    human_s(cap)
                ),
            ));
        }
        e
    }

    /// One line for `check` and `run`.
    pub fn describe(&self, rate_hz: f64) -> String {
        format!(
            "{} runs, bench time {} ({} cycles at {rate_hz} Hz; at most {} with every timeout and hold)",
            self.runs,
            human_s(self.bench_s),
            self.cycles,
            human_s(self.worst_bench_s),
        )
    }
}

/// `93 s`, `12 min 5 s`, `3 h 20 min`.
pub fn human_s(s: f64) -> String {
    if !s.is_finite() {
        return format!("{s} s");
    }
    if s >= 1e7 {
        return format!("{s:.3e} s");
    }
    let t = s.round() as u64;
    match t {
        0..60 => format!("{s:.1} s"),
        60..3600 => format!("{} min {} s", t / 60, t % 60),
        _ => format!("{} h {} min", t / 3600, t % 3600 / 60),
    }
}

/// `512 kB`, `1.2 GB` (decimal units).
pub fn human_bytes(b: u64) -> String {
    let f = b as f64;
    match b {
        0..1_000_000 => format!("{:.0} kB", f / 1e3),
        1_000_000..1_000_000_000 => format!("{:.1} MB", f / 1e6),
        _ => format!("{:.2} GB", f / 1e9),
    }
}
