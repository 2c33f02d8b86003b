//! Force-error metrics over the evaluation window and the paper's enhancement ratio.

use crate::analysis::response::{self, Broadband, Method, Segments};
use crate::rt::record::CycleRecord;
use crate::rt::reference::Trajectory;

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
    /// A sine run's dynamic compliance at its excitation frequency (lock-in over the window).
    pub compliance: Option<Compliance>,
    /// A limit cycle in the window (`analysis::oscillation`): the run is not valid.
    pub oscillation: Option<crate::analysis::oscillation::Oscillation>,
    /// The `oscillation_rms_n` limit's value now, as the supervisor sees it (the screen's
    /// limits panel; none where the watch is off or not known, as in a replay).
    #[serde(skip)]
    pub oscillation_rms_n: Option<f64>,
}

/// Z_sf = ΔF / X_L at one frequency, by lock-in (a one-bin DFT over the window): the force
/// error against the disturbance position in the paper's axis, X_L = −x_D.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Compliance {
    pub frequency_hz: f64,
    pub magnitude_n_per_mm: f64,
    pub phase_deg: f64,
    /// The share of the force error's AC power at the excitation frequency (1: all of it;
    /// low: noise, harmonics or a limit cycle dominate, the estimate is weak).
    pub harmonic_fraction: f64,
    /// The linearised bench's Z_sf at this frequency in this mode (`host::model`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<crate::analysis::response::ModelPoint>,
}

/// The running sums of a lock-in at angular frequency `omega`: error and X_L against
/// cos/sin, the error's mean and power.
#[derive(Debug, Clone, Copy, Default)]
pub struct LockIn {
    omega_rad_s: f64,
    e_cos: f64,
    e_sin: f64,
    x_cos: f64,
    x_sin: f64,
    e_sum: f64,
    e_sq: f64,
    n: u64,
}

impl LockIn {
    pub fn new(frequency_hz: f64) -> Self {
        Self {
            omega_rad_s: std::f64::consts::TAU * frequency_hz,
            ..Default::default()
        }
    }

    /// One sample at time `t_s`: force error and X_L.
    pub fn add(&mut self, t_s: f64, error_n: f64, x_l_m: f64) {
        // libm: the same bits on every CPU (glibc's sin picks FMA variants at run time)
        let (sin, cos) = libm::sincos(self.omega_rad_s * t_s);
        self.e_cos += error_n * cos;
        self.e_sin += error_n * sin;
        self.x_cos += x_l_m * cos;
        self.x_sin += x_l_m * sin;
        self.e_sum += error_n;
        self.e_sq += error_n * error_n;
        self.n += 1;
    }

    /// The estimate; none without samples or without excitation.
    pub fn finish(&self) -> Option<Compliance> {
        let x2 = self.x_cos * self.x_cos + self.x_sin * self.x_sin;
        if self.n == 0 || x2 <= 0.0 || !x2.is_finite() {
            return None;
        }
        // E/X with E = e_cos − i e_sin (the same for X): the ratio of the two phasors
        let (er, ei) = (self.e_cos, -self.e_sin);
        let (xr, xi) = (self.x_cos, -self.x_sin);
        let zr = (er * xr + ei * xi) / x2;
        let zi = (ei * xr - er * xi) / x2;
        let n = self.n as f64;
        let mean = self.e_sum / n;
        let ac_power = self.e_sq / n - mean * mean;
        let line_power = 2.0 * (er * er + ei * ei) / (n * n);
        Some(Compliance {
            frequency_hz: self.omega_rad_s / std::f64::consts::TAU,
            magnitude_n_per_mm: (zr * zr + zi * zi).sqrt() * 1e-3,
            phase_deg: libm::atan2(zi, zr).to_degrees(),
            harmonic_fraction: if ac_power > 0.0 {
                (line_power / ac_power).min(1.0)
            } else {
                0.0
            },
            model: None,
        })
    }
}

pub use crate::plan::disturbance::MAX_BROADBAND_CYCLES;

/// Chirp windows are cut into this many Hann segments with 50 % overlap.
pub const CHIRP_SEGMENTS: usize = 8;

/// What a run's disturbance excites, and so how its frequency response is estimated.
#[derive(Debug, Clone, PartialEq)]
pub enum Excitation {
    /// A step, ramp or table: no frequency response.
    None,
    /// One line, by lock-in.
    Sine { frequency_hz: f64 },
    /// H1 over `CHIRP_SEGMENTS` Hann segments, at log-spaced frequencies of the band the
    /// segments' centres sweep.
    Chirp {
        f0_hz: f64,
        f1_hz: f64,
        segment_cycles: usize,
        fs_hz: f64,
    },
    /// H1 at the lines, one rectangular segment per period.
    Multisine {
        lines_hz: Vec<f64>,
        period_cycles: usize,
        fs_hz: f64,
    },
}

impl Excitation {
    /// The excitation of trajectory `t` whose evaluation window has `window_cycles` cycles.
    pub fn of(t: &Trajectory, window_cycles: u64, fs_hz: f64) -> Self {
        match *t {
            Trajectory::Sine { f_hz, .. } => Excitation::Sine { frequency_hz: f_hz },
            Trajectory::Chirp { f0_hz, f1_hz, .. } => Excitation::Chirp {
                f0_hz,
                f1_hz,
                segment_cycles: (window_cycles.min(MAX_BROADBAND_CYCLES) as usize * 2)
                    / (CHIRP_SEGMENTS + 1),
                fs_hz,
            },
            Trajectory::Multisine {
                ref lines,
                period_s,
                ..
            } => Excitation::Multisine {
                lines_hz: lines.iter().map(|l| l.0).collect(),
                period_cycles: (period_s * fs_hz).round() as usize,
                fs_hz,
            },
            _ => Excitation::None,
        }
    }

    /// The lock-in frequency (a sine).
    pub fn frequency_hz(&self) -> Option<f64> {
        match *self {
            Excitation::Sine { frequency_hz } => Some(frequency_hz),
            _ => None,
        }
    }

    fn broadband(&self) -> bool {
        matches!(
            self,
            Excitation::Chirp { .. } | Excitation::Multisine { .. }
        )
    }
}

/// The window's X_L and force error of a broadband run, kept for its H1 estimate (in the
/// recorder thread, never in the cycle).
#[derive(Debug, Clone)]
pub struct BroadbandRecorder {
    excitation: Excitation,
    x_l_m: Vec<f64>,
    error_n: Vec<f64>,
}

impl BroadbandRecorder {
    pub fn new(excitation: Excitation) -> Self {
        Self {
            excitation,
            x_l_m: Vec::new(),
            error_n: Vec::new(),
        }
    }

    /// Keeps a window cycle (up to `MAX_BROADBAND_CYCLES`).
    pub fn add(&mut self, r: &CycleRecord) {
        if r.window
            && self.excitation.broadband()
            && (self.x_l_m.len() as u64) < MAX_BROADBAND_CYCLES
        {
            self.x_l_m.push(-r.x_d_m);
            self.error_n.push(r.force_error_n);
        }
    }

    /// The estimate; none for a run that is not broadband or too short for one segment.
    pub fn finish(&self) -> Option<Broadband> {
        let (x, y) = (&self.x_l_m, &self.error_n);
        match self.excitation {
            Excitation::Chirp {
                f0_hz,
                f1_hz,
                segment_cycles,
                fs_hz,
            } => {
                let seg = Segments {
                    len: segment_cycles,
                    hop: segment_cycles / 2,
                    hann: true,
                };
                let (lo, hi) = chirp_band(f0_hz, f1_hz);
                response::h1(
                    x,
                    y,
                    fs_hz,
                    seg,
                    &response::log_grid(lo, hi, 20),
                    Method::Chirp,
                )
            }
            Excitation::Multisine {
                ref lines_hz,
                period_cycles,
                fs_hz,
            } => {
                let seg = Segments {
                    len: period_cycles,
                    hop: period_cycles,
                    hann: false,
                };
                response::h1(x, y, fs_hz, seg, lines_hz, Method::Multisine)
            }
            _ => None,
        }
    }
}

/// The band a chirp from `f0_hz` to `f1_hz` is reported in: the one its segments' centres
/// sweep (a linear sweep over the window; the ends get too little excitation in a Hann
/// segment).
pub fn chirp_band(f0_hz: f64, f1_hz: f64) -> (f64, f64) {
    let edge = (f1_hz - f0_hz) / (CHIRP_SEGMENTS + 1) as f64;
    (
        (f0_hz + edge).min(f1_hz - edge),
        (f1_hz - edge).max(f0_hz + edge),
    )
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
    /// A sine run's lock-in at its frequency.
    lock_in: Option<LockIn>,
}

impl Default for Accumulator {
    fn default() -> Self {
        Self {
            sum: 0.0,
            peak: 0.0,
            n: 0,
            raw: [0.0; SMOOTH_CYCLES],
            smooth: [0.0; TAIL_CYCLES],
            lock_in: None,
        }
    }
}

impl Accumulator {
    /// Sums that also estimate the compliance at `frequency_hz` (a sine run).
    pub fn for_frequency(frequency_hz: Option<f64>) -> Self {
        Self {
            lock_in: frequency_hz.map(LockIn::new),
            ..Self::default()
        }
    }

    /// Adds a cycle (only window cycles count).
    pub fn add(&mut self, r: &CycleRecord) {
        if r.window {
            if let Some(l) = &mut self.lock_in {
                l.add(r.time_s, r.force_error_n, -r.x_d_m);
            }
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
            compliance: self.lock_in.and_then(|l| l.finish()),
            oscillation: None,
            oscillation_rms_n: None,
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

    /// A known linear system: X_L a sine, the error G·X_L shifted by φ plus noise and a
    /// harmonic; the lock-in recovers |G| within 0.5 dB and φ within 3°.
    #[test]
    fn the_lock_in_recovers_a_known_gain_and_phase() {
        // a deterministic pseudo-random ±5 N (an LCG), no crate needed for a test
        let mut seed: u64 = 3;
        let mut noise = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10.0
        };
        let cases: [(f64, f64, f64); 3] =
            [(0.5, 55.0, 80.0), (1.0, 110.0, -30.0), (2.0, 210.0, 170.0)];
        for (f_hz, g_n_per_mm, phi_deg) in cases {
            let mut l = LockIn::new(f_hz);
            let (w, a_m) = (std::f64::consts::TAU * f_hz, 2e-3);
            // four whole periods at 1 kHz
            let n = (4.0 / f_hz * 1000.0) as usize;
            for k in 0..n {
                let t = 0.3 + k as f64 * 1e-3;
                let x = a_m * (w * t).sin();
                let e = g_n_per_mm * 1e3 * a_m * (w * t + phi_deg.to_radians()).sin()
                    + 10.0 * (3.0 * w * t).sin()
                    + noise();
                l.add(t, e, x);
            }
            let c = l.finish().unwrap();
            let db = 20.0 * (c.magnitude_n_per_mm / g_n_per_mm).log10();
            let mut dphi = c.phase_deg - phi_deg;
            dphi = (dphi + 540.0) % 360.0 - 180.0;
            assert!(db.abs() < 0.5, "{f_hz} Hz: {db} dB");
            assert!(dphi.abs() < 3.0, "{f_hz} Hz: {dphi}°");
            assert!(
                c.harmonic_fraction > 0.9 && c.harmonic_fraction <= 1.0,
                "{c:?}"
            );
        }
        assert_eq!(LockIn::new(1.0).finish(), None);
    }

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
