//! Is the force loop oscillating? A limit cycle (K × 2 made Gcf2 + Gcf3 ring at 72 Hz with
//! 300–410 N rms, and the run was scored) shows as force-error power far above the
//! disturbance's frequencies. The error goes through a second-order Butterworth high-pass
//! at `corner_hz` (five times the disturbance's highest frequency, at least 20 Hz); its rms
//! over the settle phase (loop closed, nothing moving) is the noise floor; the evaluation
//! window is cut into blocks of `BLOCK_S`, and the run oscillates when `PERSIST_BLOCKS`
//! blocks in a row exceed `FLOOR_FACTOR` times the floor (counted at most `MAX_FLOOR_N`) and
//! `MIN_RMS_N` (a step's transient rings for tens of milliseconds, a limit cycle for ever).
//! Pure: fed one sample at a time. Tuned on the nominal grid (nothing flagged) and K × 2
//! (the limit cycles flagged); the thresholds are not from the paper.

use serde::{Deserialize, Serialize};

pub use crate::rt::oscillation::{
    BLOCK_S, HighPass, MIN_CORNER_HZ, PERSIST_BLOCKS, corner_hz, highest_hz,
};

/// A block is loud when its high-passed rms exceeds this many times the settle floor...
pub const FLOOR_FACTOR: f64 = 5.0;
/// ... and this many newtons (the shipped load cell's noise is 2 N rms).
pub const MIN_RMS_N: f64 = 20.0;
/// The settle floor counted at most (a floor above it is the loop ringing at rest, not noise).
pub const MAX_FLOOR_N: f64 = 20.0;

/// What the detector found in a run that oscillated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Oscillation {
    /// The loudest block's high-passed rms, N.
    pub rms_n: f64,
    /// The settle phase's, N.
    pub floor_n: f64,
    pub corner_hz: f64,
    /// Seconds into the window where the loud blocks began.
    pub from_s: f64,
}

/// The detector's state over one run.
#[derive(Debug, Clone, Copy)]
pub struct Detector {
    hp: HighPass,
    corner_hz: f64,
    block_cycles: u64,
    floor_sum: f64,
    floor_n: u64,
    block_sum: f64,
    block_n: u64,
    window_n: u64,
    run: u32,
    run_start: u64,
    loudest: f64,
    found: Option<Oscillation>,
    ts: f64,
}

impl Detector {
    /// A detector for a run whose disturbance reaches `highest_hz` (0 for steps and ramps),
    /// at loop rate `rate_hz`; none when the corner would not sit well below the Nyquist
    /// frequency (a sweep that high leaves no band above it to watch).
    pub fn new(highest_hz: f64, rate_hz: f64) -> Option<Self> {
        let corner_hz = corner_hz(highest_hz, rate_hz)?;
        Some(Self {
            hp: HighPass::new(corner_hz, rate_hz),
            corner_hz,
            block_cycles: (BLOCK_S * rate_hz).round().max(1.0) as u64,
            floor_sum: 0.0,
            floor_n: 0,
            block_sum: 0.0,
            block_n: 0,
            window_n: 0,
            run: 0,
            run_start: 0,
            loudest: 0.0,
            found: None,
            ts: 1.0 / rate_hz,
        })
    }

    /// One cycle's force error, and whether it is of the settle phase or of the window.
    pub fn add(&mut self, error_n: f64, settle: bool, window: bool) {
        let y = self
            .hp
            .step(if error_n.is_finite() { error_n } else { 0.0 });
        if settle {
            self.floor_sum += y * y;
            self.floor_n += 1;
        }
        if !window {
            return;
        }
        self.block_sum += y * y;
        self.block_n += 1;
        self.window_n += 1;
        if self.block_n == self.block_cycles {
            self.end_block();
        }
    }

    fn end_block(&mut self) {
        let rms = (self.block_sum / self.block_n as f64).sqrt();
        let floor = self.floor_n();
        // a loop that rings already at rest must not raise its own threshold out of reach
        let threshold = (FLOOR_FACTOR * floor.min(MAX_FLOOR_N)).max(MIN_RMS_N);
        (self.block_sum, self.block_n) = (0.0, 0);
        if rms > threshold {
            if self.run == 0 {
                self.run_start = self.window_n - self.block_cycles;
                self.loudest = 0.0;
            }
            self.run += 1;
            self.loudest = self.loudest.max(rms);
            if self.run >= PERSIST_BLOCKS && self.found.is_none_or(|f| rms > f.rms_n) {
                self.found = Some(Oscillation {
                    rms_n: self.loudest,
                    floor_n: floor,
                    corner_hz: self.corner_hz,
                    from_s: self.run_start as f64 * self.ts,
                });
            }
        } else {
            self.run = 0;
        }
    }

    /// The settle phase's high-passed rms so far (0 before any settle cycle).
    pub fn floor_n(&self) -> f64 {
        if self.floor_n == 0 {
            0.0
        } else {
            (self.floor_sum / self.floor_n as f64).sqrt()
        }
    }

    /// The oscillation found, if the window had one.
    pub fn found(&self) -> Option<Oscillation> {
        self.found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: f64 = 1000.0;

    /// A repeatable normal-ish noise (sum of 12 uniforms from an LCG), sigma 1.
    fn noise(seed: &mut u64) -> f64 {
        (0..12)
            .map(|_| {
                *seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (*seed >> 11) as f64 / (1u64 << 53) as f64
            })
            .sum::<f64>()
            - 6.0
    }

    fn rms_through(f_hz: f64, corner_hz: f64) -> f64 {
        let mut hp = HighPass::new(corner_hz, RATE);
        let n = 20_000;
        let mut s = 0.0;
        for k in 0..n {
            let y = hp.step((2.0 * std::f64::consts::PI * f_hz * k as f64 / RATE).sin());
            if k >= n / 2 {
                s += y * y;
            }
        }
        (s / (n / 2) as f64).sqrt() * std::f64::consts::SQRT_2
    }

    /// The filter's gain is the analogue Butterworth's, |H| = (f/fc)² / √(1 + (f/fc)⁴), to
    /// within the bilinear transform's warping at these ratios.
    #[test]
    fn the_high_pass_is_a_second_order_butterworth() {
        for (f, fc) in [
            (5.0, 20.0),
            (20.0, 20.0),
            (80.0, 20.0),
            (2.0, 40.0),
            (72.0, 40.0),
        ] {
            let r: f64 = f / fc;
            let want = r * r / (1.0 + r.powi(4)).sqrt();
            let got = rms_through(f, fc);
            assert!(
                (got / want - 1.0).abs() < 0.08,
                "{f} Hz at {fc}: {got} vs {want}"
            );
        }
    }

    fn play(d: &mut Detector, seed: &mut u64, sigma: f64, secs: f64, x: impl Fn(f64) -> f64) {
        let settle = (0.5 * RATE) as u64;
        for k in 0..settle {
            d.add(sigma * noise(seed), true, false);
            let _ = k;
        }
        for k in 0..(secs * RATE) as u64 {
            let t = k as f64 / RATE;
            d.add(sigma * noise(seed) + x(t), false, true);
        }
    }

    #[test]
    fn a_limit_cycle_is_found_and_noise_or_a_step_ring_is_not() {
        let two_pi = 2.0 * std::f64::consts::PI;
        let mut seed = 9;
        // the K x 2 limit cycle: 72 Hz, 300 N rms, on 2 N of sensor noise, at a 1 Hz sine
        let mut d = Detector::new(1.0, RATE).unwrap();
        play(&mut d, &mut seed, 2.0, 2.0, |t| {
            300.0 * std::f64::consts::SQRT_2 * (two_pi * 72.0 * t).sin()
                + 500.0 * (two_pi * t).sin()
        });
        let o = d.found().expect("the limit cycle");
        assert!((o.rms_n - 300.0).abs() < 30.0, "{o:?}");
        assert!(o.floor_n > 1.5 && o.floor_n < 2.5, "{o:?}");
        // one that starts later in the window
        let mut d = Detector::new(0.5, RATE).unwrap();
        play(&mut d, &mut seed, 2.0, 3.0, |t| {
            if t > 1.2 {
                80.0 * (two_pi * 55.0 * t).sin()
            } else {
                0.0
            }
        });
        assert!((d.found().unwrap().from_s - 1.2).abs() < 0.06);
        // noise alone (1x and 4x) and a slow sine's error: nothing
        for sigma in [2.0, 8.0] {
            let mut d = Detector::new(2.0, RATE).unwrap();
            play(&mut d, &mut seed, sigma, 4.0, |t| {
                400.0 * (two_pi * 2.0 * t).sin()
            });
            assert_eq!(d.found(), None, "sigma {sigma}");
        }
        // a step's transient: 600 N ringing at 40 Hz, decaying in 30 ms, every 0.5 s
        let mut d = Detector::new(0.0, RATE).unwrap();
        play(&mut d, &mut seed, 2.0, 3.0, |t| {
            let s = t % 0.5;
            600.0 * (-s / 0.03).exp() * (two_pi * 40.0 * s).sin()
        });
        assert_eq!(d.found(), None);
        // a ring that does not decay is one
        let mut d = Detector::new(0.0, RATE).unwrap();
        play(&mut d, &mut seed, 2.0, 3.0, |t| {
            60.0 * (two_pi * 40.0 * t).sin()
        });
        assert!(d.found().is_some());
        // a loop ringing from the settle on is found too (its floor does not hide it)
        let mut d = Detector::new(1.0, RATE).unwrap();
        for k in 0..500 {
            d.add(300.0 * (two_pi * 72.0 * k as f64 / RATE).sin(), true, false);
        }
        for k in 500..2500 {
            d.add(300.0 * (two_pi * 72.0 * k as f64 / RATE).sin(), false, true);
        }
        assert!(
            d.found().is_some_and(|o| o.floor_n > 200.0),
            "{:?}",
            d.found()
        );
        // a sweep to 100 Hz leaves no band to watch at 1 kHz
        assert!(Detector::new(100.0, RATE).is_none());
    }
}
