//! Sensor models sampled at SYNC: seeded Gaussian noise and an optional first-order
//! anti-alias lag. Quantization to the CAN signal's resolution happens in the codec.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::params::PlantParams;
use crate::plant::{self, D, P1, P2, State, T, V, X, XV};

/// What every sensor reads at one instant (before noise).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Readings {
    pub force_n: f64,
    pub pos_t_m: f64,
    pub pos_d_m: f64,
    pub speed_t_m_s: f64,
    pub speed_d_m_s: f64,
    pub p_a_t_pa: f64,
    pub p_b_t_pa: f64,
    pub p_a_d_pa: f64,
    pub p_b_d_pa: f64,
    pub spool_t_v: f64,
    pub spool_d_v: f64,
    pub p_supply_pa: f64,
}

impl Readings {
    /// The true values of the plant state.
    pub fn of_state(s: &State, p: &PlantParams, ps: f64) -> Self {
        Self {
            force_n: plant::coupling_force_n(s, p),
            pos_t_m: s[T + X],
            pos_d_m: s[D + X],
            speed_t_m_s: s[T + V],
            speed_d_m_s: s[D + V],
            p_a_t_pa: s[T + P1],
            p_b_t_pa: s[T + P2],
            p_a_d_pa: s[D + P1],
            p_b_d_pa: s[D + P2],
            spool_t_v: s[T + XV] / p.tested.valve.k_sv_m_per_v,
            spool_d_v: s[D + XV] / p.disturbance.valve.k_sv_m_per_v,
            p_supply_pa: ps,
        }
    }

    fn fields_mut(&mut self) -> [&mut f64; 12] {
        [
            &mut self.force_n,
            &mut self.pos_t_m,
            &mut self.pos_d_m,
            &mut self.speed_t_m_s,
            &mut self.speed_d_m_s,
            &mut self.p_a_t_pa,
            &mut self.p_b_t_pa,
            &mut self.p_a_d_pa,
            &mut self.p_b_d_pa,
            &mut self.spool_t_v,
            &mut self.spool_d_v,
            &mut self.p_supply_pa,
        ]
    }
}

/// Noise and lag state of the sensor set. Deterministic for a seed.
pub struct SensorModel {
    rng: ChaCha8Rng,
    lagged: Option<Readings>,
}

impl SensorModel {
    /// A model with its own seeded random stream.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            lagged: None,
        }
    }

    /// Updates the anti-alias lag with the true values after a substep of `h_s`.
    pub fn track(&mut self, truth: &Readings, h_s: f64, tau_s: f64) {
        if tau_s <= 0.0 {
            return;
        }
        let a = 1.0 - libm::exp(-h_s / tau_s);
        let lag = self.lagged.get_or_insert(*truth);
        let mut t = *truth;
        for (y, x) in lag.fields_mut().into_iter().zip(t.fields_mut()) {
            *y += a * (*x - *y);
        }
    }

    /// The sampled readings: lagged (if enabled) plus seeded Gaussian noise. `scale` multiplies
    /// every σ (a noise-burst fault uses it).
    pub fn sample(&mut self, truth: &Readings, p: &PlantParams, scale: f64) -> Readings {
        let mut r = if p.sensors.anti_alias_tau_s > 0.0 {
            self.lagged.unwrap_or(*truth)
        } else {
            *truth
        };
        let s = &p.sensors;
        let sig = [
            s.force_sigma_n,
            s.position_sigma_m,
            s.position_sigma_m,
            s.speed_sigma_m_s,
            s.speed_sigma_m_s,
            s.pressure_sigma_pa,
            s.pressure_sigma_pa,
            s.pressure_sigma_pa,
            s.pressure_sigma_pa,
            0.0,
            0.0,
            s.pressure_sigma_pa,
        ];
        for (v, sigma) in r.fields_mut().into_iter().zip(sig) {
            // Draw for every channel, even when σ = 0, so the stream does not depend on σ.
            let n: f64 = Normal::new(0.0, 1.0)
                .expect("unit normal")
                .sample(&mut self.rng);
            *v += n * sigma * scale;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_noise_and_the_noise_has_its_sigma() {
        let p = PlantParams::default();
        let truth = Readings::default();
        let mut a = SensorModel::new(7);
        let mut b = SensorModel::new(7);
        let mut sum2 = 0.0;
        for _ in 0..20000 {
            let ra = a.sample(&truth, &p, 1.0);
            let rb = b.sample(&truth, &p, 1.0);
            assert_eq!(ra, rb);
            sum2 += ra.force_n * ra.force_n;
        }
        let rms = (sum2 / 20000.0f64).sqrt();
        assert!(
            (rms - p.sensors.force_sigma_n).abs() < 0.05 * p.sensors.force_sigma_n,
            "{rms}"
        );
        let mut c = SensorModel::new(8);
        assert_ne!(
            c.sample(&truth, &p, 1.0),
            SensorModel::new(7).sample(&truth, &p, 1.0)
        );
    }

    #[test]
    fn the_lag_follows_a_step_with_its_time_constant() {
        let p = PlantParams {
            sensors: crate::params::SensorParams {
                anti_alias_tau_s: 1e-3,
                force_sigma_n: 0.0,
                force_zero_offset_n: 0.0,
                position_sigma_m: 0.0,
                speed_sigma_m_s: 0.0,
                pressure_sigma_pa: 0.0,
            },
            ..PlantParams::default()
        };
        let mut m = SensorModel::new(1);
        m.track(&Readings::default(), 5e-5, 1e-3);
        let step = Readings {
            force_n: 100.0,
            ..Readings::default()
        };
        for _ in 0..20 {
            m.track(&step, 5e-5, 1e-3);
        }
        let r = m.sample(&step, &p, 1.0);
        assert!(
            (r.force_n - 100.0 * (1.0 - (-1.0f64).exp())).abs() < 0.5,
            "{}",
            r.force_n
        );
    }
}
