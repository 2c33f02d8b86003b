//! Force-error metrics over the evaluation window and the paper's enhancement ratio.

use crate::rt::record::CycleRecord;

/// Mean and peak |force error| of one run's window.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct RunMetrics {
    pub mean_abs_error_n: f64,
    pub peak_abs_error_n: f64,
    /// Window cycles that reached the recorder.
    pub samples: u64,
    /// Peak-to-peak of the force error over the window's last `TAIL_CYCLES` cycles, after a
    /// `SMOOTH_CYCLES` moving average: a limit cycle shows, the load cell's noise (2 N rms
    /// gives ~13 N raw peak-to-peak over 100 samples) mostly does not.
    pub tail_pp_n: f64,
}

/// The tail of the window whose peak-to-peak is reported (100 ms at 1 kHz).
pub const TAIL_CYCLES: usize = 100;
/// The moving average before the tail's peak-to-peak (5 ms at 1 kHz: a 38 Hz limit cycle
/// keeps 94 % of its amplitude, white noise is divided by √5).
pub const SMOOTH_CYCLES: usize = 5;

/// Running sums (also the TUI's running values).
#[derive(Debug, Clone, Copy)]
pub struct Accumulator {
    sum: f64,
    peak: f64,
    n: u64,
    /// The last `SMOOTH_CYCLES` errors and the last `TAIL_CYCLES` averages, as rings.
    raw: [f64; SMOOTH_CYCLES],
    smooth: [f64; TAIL_CYCLES],
}

impl Default for Accumulator {
    fn default() -> Self {
        Self {
            sum: 0.0,
            peak: 0.0,
            n: 0,
            raw: [0.0; SMOOTH_CYCLES],
            smooth: [0.0; TAIL_CYCLES],
        }
    }
}

impl Accumulator {
    /// Adds a cycle (only window cycles count).
    pub fn add(&mut self, r: &CycleRecord) {
        if r.window {
            let e = r.force_error_n.abs();
            self.sum += e;
            self.peak = self.peak.max(e);
            let n = self.n as usize;
            self.raw[n % SMOOTH_CYCLES] = r.force_error_n;
            if n + 1 >= SMOOTH_CYCLES {
                let k = n + 1 - SMOOTH_CYCLES;
                self.smooth[k % TAIL_CYCLES] = self.raw.iter().sum::<f64>() / SMOOTH_CYCLES as f64;
            }
            self.n += 1;
        }
    }

    /// Peak-to-peak of the smoothed tail (0 before a whole average exists).
    fn tail_pp_n(&self) -> f64 {
        let have = (self.n as usize + 1).saturating_sub(SMOOTH_CYCLES);
        let tail = &self.smooth[..have.min(TAIL_CYCLES)];
        let hi = tail.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = tail.iter().copied().fold(f64::INFINITY, f64::min);
        if tail.is_empty() { 0.0 } else { hi - lo }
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
            tail_pp_n: self.tail_pp_n(),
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

    fn record(force_error_n: f64) -> CycleRecord {
        CycleRecord {
            cycle: 0,
            time_s: 0.0,
            phase: crate::rt::record::Phase::Disturbance,
            window: true,
            force_ref_n: 0.0,
            force_n: -force_error_n,
            force_error_n,
            x_d_ref_m: 0.0,
            x_d_m: 0.0,
            x_t_m: 0.0,
            p_a_t_pa: 5e6,
            p_b_t_pa: 5e6,
            p_a_d_pa: 5e6,
            p_b_d_pa: 5e6,
            p_s_pa: 1e7,
            u_t_v: 0.0,
            u_d_v: 0.0,
            u_pid_v: 0.0,
            u_cf1_v: 0.0,
            u_cf2_v: 0.0,
            u_ff_v: 0.0,
            kp_gain: 0.25,
            k_adapt_pa: 0.0,
            lateness_us: 0.0,
            limit_tripped: None,
            missing_frames: 0,
            missed_periods: 0,
        }
    }

    /// The tail's peak-to-peak sees an oscillation in the last 100 cycles and nothing
    /// before them; the average takes most of white noise out.
    #[test]
    fn tail_peak_to_peak_is_of_the_last_cycles_smoothed() {
        let mut a = Accumulator::default();
        for k in 0..1000 {
            // a 50 N swing early on, then a 4-cycle alternation of ±1 N (averages out)
            let e = if k < 500 {
                50.0 * (k as f64 * 0.2).sin()
            } else {
                [1.0, -1.0, 1.0, -1.0][k % 4]
            };
            a.add(&record(e));
        }
        let m = a.finish();
        assert!(m.tail_pp_n < 0.5, "{}", m.tail_pp_n);
        let mut b = Accumulator::default();
        for k in 0..1000 {
            // a 38 Hz limit cycle of ±100 N at 1 kHz
            b.add(&record(
                100.0 * (std::f64::consts::TAU * 38.0 * k as f64 * 1e-3).sin(),
            ));
        }
        let pp = b.finish().tail_pp_n;
        assert!(pp > 180.0 && pp < 200.0, "{pp}");
        assert_eq!(Accumulator::default().finish().tail_pp_n, 0.0);
    }

    #[test]
    fn ratio_is_the_share_of_error_removed() {
        assert_eq!(enhancement_pct(100.0, 25.0), Some(75.0));
        assert_eq!(enhancement_pct(100.0, 120.0), Some(-20.0));
        assert_eq!(enhancement_pct(0.0, 1.0), None);
        assert_eq!(enhancement_pct(f64::NAN, 1.0), None);
    }
}
