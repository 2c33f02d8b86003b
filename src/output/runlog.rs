//! A run's CSV log as the campaign chooses it: which rows (`CsvRows`), plain or gzip
//! (`CsvOptions`), and what the recorder reports back after the run (`RecorderReport`).

use crate::analysis::metrics::RunMetrics;
use crate::rt::record::{CycleRecord, Phase};

/// Which rows reach the CSV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvRows {
    Full,
    /// Every N-th cycle, the last row and every row where a limit was outside its bound.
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

impl CsvOptions {
    /// The CSV's file name for a run, none when no CSV is written.
    pub fn file_name(&self, stem: &str) -> Option<String> {
        match (self.rows, self.gzip) {
            (CsvRows::None, _) => None,
            (_, false) => Some(format!("{stem}.csv")),
            (_, true) => Some(format!("{stem}.csv.gz")),
        }
    }

    /// Whether row `r` is written.
    pub fn keeps(&self, r: &CycleRecord) -> bool {
        match self.rows {
            CsvRows::Full => true,
            CsvRows::None => false,
            CsvRows::Every(n) => {
                r.cycle.is_multiple_of(n as u64)
                    || r.phase == Phase::Done
                    || r.limit_tripped.is_some()
            }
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
}
