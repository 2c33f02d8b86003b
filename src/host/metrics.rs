//! Force-error metrics over the evaluation window and the paper's enhancement ratio.

use crate::rt::record::CycleRecord;

/// Mean and peak |force error| of one run's window.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RunMetrics {
    pub mean_abs_error_n: f64,
    pub peak_abs_error_n: f64,
    /// Window cycles that reached the recorder.
    pub samples: u64,
}

/// Running sums (also the TUI's running values).
#[derive(Debug, Clone, Copy, Default)]
pub struct Accumulator {
    sum: f64,
    peak: f64,
    n: u64,
}

impl Accumulator {
    /// Adds a cycle (only window cycles count).
    pub fn add(&mut self, r: &CycleRecord) {
        if r.window {
            let e = r.force_error_n.abs();
            self.sum += e;
            self.peak = self.peak.max(e);
            self.n += 1;
        }
    }

    /// The metrics so far.
    pub fn finish(&self) -> RunMetrics {
        RunMetrics {
            mean_abs_error_n: if self.n > 0 {
                self.sum / self.n as f64
            } else {
                0.0
            },
            peak_abs_error_n: self.peak,
            samples: self.n,
        }
    }
}

/// (E_none − E_mode) / E_none in percent, the paper's "eliminated error / error before";
/// none when the baseline has no error to eliminate or a value is not a number.
pub fn enhancement_pct(e_none: f64, e_mode: f64) -> Option<f64> {
    let r = 100.0 * (e_none - e_mode) / e_none;
    (e_none > 0.0 && r.is_finite()).then_some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ratio_is_the_share_of_error_removed() {
        assert_eq!(enhancement_pct(100.0, 25.0), Some(75.0));
        assert_eq!(enhancement_pct(100.0, 120.0), Some(-20.0));
        assert_eq!(enhancement_pct(0.0, 1.0), None);
        assert_eq!(enhancement_pct(f64::NAN, 1.0), None);
    }
}
