//! A run's CSV log as the campaign chooses it: which rows (`CsvRows`), plain or gzip
//! (`CsvOptions`), and what the recorder reports back after the run (`RecorderReport`).

use crate::analysis::metrics::RunMetrics;
use crate::rt::record::{CycleRecord, Phase};

/// Which rows reach the CSV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvRows {
    Full,
    /// Every N-th cycle, the last row and (at most `MAX_LIMIT_ROWS` per run) each row where
    /// the limit outside its bound changes.
    Every(u32),
    /// No CSV at all (the summary and manifest still have every metric).
    None,
}

/// A `--csv` value that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}`: --csv takes `full`, `every:N` (N from 1 to 1000000) or `none`")]
pub struct BadCsvRows(pub String);

impl std::str::FromStr for CsvRows {
    type Err = BadCsvRows;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || BadCsvRows(s.to_string());
        match s {
            "full" => Ok(CsvRows::Full),
            "none" => Ok(CsvRows::None),
            _ => {
                let n: u32 = s
                    .strip_prefix("every:")
                    .ok_or_else(bad)?
                    .parse()
                    .map_err(|_| bad())?;
                if (1..=1_000_000).contains(&n) {
                    Ok(CsvRows::Every(n))
                } else {
                    Err(bad())
                }
            }
        }
    }
}

impl std::fmt::Display for CsvRows {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CsvRows::Full => write!(f, "full"),
            CsvRows::Every(n) => write!(f, "every:{n}"),
            CsvRows::None => write!(f, "none"),
        }
    }
}

/// How a campaign writes its CSVs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct CsvOptions {
    pub rows: CsvRows,
    /// gzip (`.csv.gz`, read as it is by pandas, `zcat`, `gzip -dc`).
    pub gzip: bool,
}

impl Default for CsvOptions {
    fn default() -> Self {
        Self {
            rows: CsvRows::Full,
            gzip: false,
        }
    }
}

/// The run's CAN log name (`run --candump`): its CSV's stem with `.candump.log`.
pub fn candump_name(spec: &crate::plan::profile::RunSpec) -> String {
    format!("{}.candump.log", stem(spec))
}

/// A run's log name without its extension: `run-<index>-<name>`.
pub fn stem(r: &crate::plan::profile::RunSpec) -> String {
    format!("run-{:03}-{}", r.index, r.name)
}

impl CsvOptions {
    /// The CSV's file name for a run, none when no CSV is written.
    pub fn file_name(&self, stem: &str) -> Option<String> {
        match (self.rows, self.gzip) {
            (CsvRows::None, _) => None,
            (_, false) => Some(format!("{stem}.csv")),
            (_, true) => Some(format!("{stem}.csv.gz")),
        }
    }
}

/// Rows kept by `every:N` where the limit outside its bound changes, at most, per run (so the
/// size `check` promises is a bound even when a limit flickers every cycle).
pub const MAX_LIMIT_ROWS: u64 = 100;

/// Which rows of one run are written.
#[derive(Debug, Clone, Copy, Default)]
pub struct RowFilter {
    last_limit: Option<bench_config::LimitId>,
    limit_rows: u64,
}

impl RowFilter {
    /// Whether row `r` is written: every row of `full`; of `every:N` every N-th cycle, the last
    /// row and each row where the limit outside its bound changes (the first
    /// `MAX_LIMIT_ROWS` of those).
    pub fn keeps(&mut self, csv: &CsvOptions, r: &CycleRecord) -> bool {
        match csv.rows {
            CsvRows::Full => true,
            CsvRows::None => false,
            CsvRows::Every(n) => {
                let changed = r.limit_tripped != self.last_limit;
                self.last_limit = r.limit_tripped;
                let limit_row = changed && self.limit_rows < MAX_LIMIT_ROWS;
                self.limit_rows += limit_row as u64;
                r.cycle.is_multiple_of(n as u64) || r.phase == Phase::Done || limit_row
            }
        }
    }
}

/// The longest CSV row the writer can produce: every number as long as the writer can write
/// one (`-1.7976931348623157e308`, `csvrow::WIDEST_NUMBER` characters), every name its longest.
pub fn max_row_bytes() -> u64 {
    let f = -f64::MAX;
    let r = CycleRecord {
        cycle: u64::MAX,
        missing_frames: u32::MAX,
        missed_periods: u32::MAX,
        phase: Phase::Disturbance,
        window: false,
        limit_tripped: bench_config::LimitId::ALL
            .iter()
            .copied()
            .max_by_key(|l| serde_json::to_string(l).map_or(0, |s| s.len())),
        ..CycleRecord::filled(f)
    };
    row_bytes(&r, false)
}

/// The bytes of the header line.
pub fn header_bytes() -> u64 {
    row_bytes(&CycleRecord::filled(0.0), true) - row_bytes(&CycleRecord::filled(0.0), false)
}

fn row_bytes(r: &CycleRecord, header: bool) -> u64 {
    super::csvrow::row_bytes(r, header)
}

impl CsvOptions {
    /// At most this many rows in all: every cycle of every run at its longest for `full`;
    /// for `every:N`, every N-th of those, each run's first and last row and at most
    /// `MAX_LIMIT_ROWS` rows where the limit outside its bound changes.
    pub fn max_rows(&self, budget: &crate::plan::budget::Budget) -> u64 {
        let runs = budget.runs as u64;
        match self.rows {
            CsvRows::Full => budget.worst_cycles,
            CsvRows::None => 0,
            CsvRows::Every(n) => (budget.worst_cycles / n as u64)
                .saturating_add(runs.saturating_mul(2 + MAX_LIMIT_ROWS))
                .min(budget.worst_cycles),
        }
    }

    /// An upper bound of the CSVs' bytes: `max_rows` of the longest row the writer can
    /// produce, a header per run; gzip's stored blocks, sync flushes and trailer added (a
    /// compressed log is never counted smaller than its rows could make it).
    pub fn max_bytes(&self, budget: &crate::plan::budget::Budget) -> u64 {
        let rows = self.max_rows(budget);
        if rows == 0 {
            return 0;
        }
        let runs = budget.runs as u64;
        let plain = rows
            .saturating_mul(max_row_bytes())
            .saturating_add(runs.saturating_mul(header_bytes()));
        if self.gzip {
            plain.saturating_add(plain / 1000).saturating_add(runs * 64)
        } else {
            plain
        }
    }

    /// Planned CSV bytes from the plain full size: divided by N for `every:N`, 0 for none;
    /// gzip counted at a half (measured: 2.7 times smaller at the fast level used), so the
    /// disk check stays on the safe side.
    pub fn planned_bytes(&self, full_bytes: u64) -> u64 {
        let rows = match self.rows {
            CsvRows::Full => full_bytes,
            CsvRows::Every(n) => full_bytes / n as u64,
            CsvRows::None => 0,
        };
        if self.gzip { rows / 2 } else { rows }
    }
}

/// What the recorder did.
#[derive(Debug, Clone, Default)]
pub struct RecorderReport {
    pub metrics: RunMetrics,
    /// A chirp's or multisine's H1 estimate.
    pub broadband: Option<crate::analysis::response::Broadband>,
    pub rows: u64,
    /// Why it stopped writing, if it did.
    pub error: Option<String>,
    /// The run's CAN log (`run --candump`), if one was asked for.
    pub candump: Option<CandumpLog>,
}

/// A run's CAN log in candump's log format (`candump -L`), beside its CSV.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CandumpLog {
    /// The file in the campaign's folder.
    pub file: String,
    /// Frames written (sent and received, boot included).
    pub frames: u64,
    /// Frames the ring had no room for (real time only: the loop never waits; the log then
    /// has gaps, said here and on the terminal).
    pub dropped: u64,
    /// Why the log could not be written whole, if it could not (the run's results stand).
    pub error: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// No row is wider than `max_row_bytes`, whatever its numbers: the widest floats Rust can
    /// print shortest-round-trip (17 digits, a sign and a three-digit exponent) and the
    /// extremes of every integer and name.
    #[test]
    fn no_row_is_wider_than_the_bound() {
        let bound = max_row_bytes();
        let floats = [
            -2.225_073_858_507_201e-308,
            -1.234_567_890_123_456_7e-300,
            -f64::MAX,
            f64::MIN_POSITIVE,
            -5e-324,
            f64::NAN,
            f64::NEG_INFINITY,
            -0.000_123_456_789_012_345_67,
            -123_456_789_012_345_680.0,
        ];
        for (k, f) in floats.into_iter().enumerate() {
            for l in bench_config::LimitId::ALL {
                let r = CycleRecord {
                    cycle: u64::MAX - k as u64,
                    missing_frames: u32::MAX,
                    missed_periods: u32::MAX,
                    window: k % 2 == 0,
                    phase: Phase::Disturbance,
                    limit_tripped: Some(*l),
                    ..CycleRecord::filled(f)
                };
                let n = row_bytes(&r, false);
                assert!(n <= bound, "{f:e} {l:?}: {n} > {bound}");
            }
        }
        assert!(bound >= 27 * 20, "{bound}");
    }
}
