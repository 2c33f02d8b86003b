//! The force error's noise, estimated online, so that an adaptive law can leave it alone.
//! White noise of σ moves a signal by √2·σ rms from one tick to the next, and its mean
//! absolute step is √2·σ·√(2/π) = 2σ/√π; a slow signal (the sines' errors) adds little to
//! the steps. The mean absolute step is averaged exponentially over the ticks whose step is
//! not far above it (an impact is not noise).

/// σ of white noise from the mean absolute difference of successive samples: √π / 2.
const SIGMA_PER_MEAN_ABS_STEP: f64 = 0.886_226_925_452_758;

/// A step this many times the mean absolute step is not learned from (about 4.4 σ).
const OUTLIER_STEPS: f64 = 5.0;

/// The estimate's state.
#[derive(Debug, Clone)]
pub struct NoiseFloor {
    alpha: f64,
    prev: Option<f64>,
    mean_abs_step: f64,
    ticks: u32,
}

/// Ticks learned from before outliers are left out (the first steps set the scale).
const WARM_UP_TICKS: u32 = 50;

impl NoiseFloor {
    /// An estimate averaging over `window_s` at the period `ts`.
    pub fn new(window_s: f64, ts: f64) -> Self {
        Self {
            alpha: 1.0 - (-ts / window_s.max(ts)).exp(),
            prev: None,
            mean_abs_step: 0.0,
            ticks: 0,
        }
    }

    /// One sample.
    pub fn update(&mut self, x: f64) {
        let Some(p) = self.prev.replace(x) else {
            return;
        };
        let step = (x - p).abs();
        if !step.is_finite() {
            return;
        }
        if self.ticks >= WARM_UP_TICKS && step > OUTLIER_STEPS * self.mean_abs_step {
            return;
        }
        self.ticks = self.ticks.saturating_add(1);
        self.mean_abs_step += self.alpha * (step - self.mean_abs_step);
    }

    /// The noise's standard deviation.
    pub fn sigma(&self) -> f64 {
        SIGMA_PER_MEAN_ABS_STEP * self.mean_abs_step
    }
}

/// `e` less a dead zone of `dz` on each side (0 inside it): what an adaptive law may learn
/// from.
pub fn beyond(e: f64, dz: f64) -> f64 {
    if e > dz {
        e - dz
    } else if e < -dz {
        e + dz
    } else {
        0.0
    }
}

/// Unit Gaussian samples for the controller's tests: Box–Muller on a xorshift64*, seeded,
/// independent of the emulator's generator (a test's noise must not be the code's own).
#[cfg(test)]
pub(crate) fn gaussian(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        let mut uniform = || {
            seed ^= seed >> 12;
            seed ^= seed << 25;
            seed ^= seed >> 27;
            ((seed.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (u1, u2) = (uniform(), uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gaussian noise of σ (`gaussian`): the estimate is σ within 5 %, with a slow sine under it too, and a
    /// step of 100 σ does not move it.
    #[test]
    fn the_estimate_is_the_noise_sigma_and_ignores_slow_signals_and_impacts() {
        let mut gauss = gaussian(0x9e37_79b9_7f4a_7c15);
        for (sigma, sine) in [(2.0, 0.0), (8.0, 0.0), (2.0, 40.0)] {
            let mut n = NoiseFloor::new(0.5, 1e-3);
            for k in 0..20_000 {
                let t = k as f64 * 1e-3;
                n.update(sigma * gauss() + sine * (std::f64::consts::TAU * 0.5 * t).sin());
            }
            assert!(
                (n.sigma() / sigma - 1.0).abs() < 0.05,
                "σ {sigma}, sine {sine}: {}",
                n.sigma()
            );
            let before = n.sigma();
            n.update(1000.0);
            n.update(1000.0 + sigma * gauss());
            assert!(
                (n.sigma() / before - 1.0).abs() < 0.01,
                "an impact was learned"
            );
        }
        assert_eq!(beyond(5.0, 2.0), 3.0);
        assert_eq!(beyond(-5.0, 2.0), -3.0);
        assert_eq!(beyond(1.0, 2.0), 0.0);
        assert_eq!(beyond(1.0, 0.0), 1.0);
    }
}
