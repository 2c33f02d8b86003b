//! Gcf2 (paper Eq. 14): voltage compensation at the valve input proportional to the PI(D)
//! output, U_cf2 = K_ad·U_PID / D with D = 2(p_s − p_0 − σ₂·p̂_L), σ₂ = sgn(U_PID).
//! K_ad adapts by a gradient (MIT-rule) step on ½U_e² with leakage and projection:
//! K_ad ← Proj[0, K_max]{K_ad + T_s(γ·U_e·U_PID/D − σ_a(K_ad − K_ad0))} (docs/model.md §6).

use bench_config::{Gcf2Config, PlantConstants};

/// Gcf2's state.
#[derive(Debug, Clone)]
pub struct Gcf2 {
    cfg: Gcf2Config,
    k: PlantConstants,
    k_adapt_pa: f64,
}

impl Gcf2 {
    /// A compensator at its initial coefficient.
    pub fn new(cfg: &Gcf2Config, k: &PlantConstants) -> Self {
        Self {
            cfg: cfg.clone(),
            k: *k,
            k_adapt_pa: cfg.k_adapt_initial_pa,
        }
    }

    /// The adaptive coefficient K_ad (Pa).
    pub fn k_adapt_pa(&self) -> f64 {
        self.k_adapt_pa
    }

    /// One tick; adapts only when `adapt` (the mode is on and the loop closed).
    pub fn step(
        &mut self,
        u_pid: f64,
        u_e: f64,
        p_l_pa: f64,
        p_s_pa: f64,
        ts: f64,
        adapt: bool,
    ) -> f64 {
        let sigma = if u_pid >= 0.0 { 1.0 } else { -1.0 };
        let d = 2.0 * super::drop_pa(&self.k, p_s_pa, p_l_pa, sigma);
        if adapt {
            let c = &self.cfg;
            let grad = c.gamma * u_e * u_pid / d;
            self.k_adapt_pa +=
                ts * (grad - c.leakage_per_s * (self.k_adapt_pa - c.k_adapt_initial_pa));
            self.k_adapt_pa = self.k_adapt_pa.min(c.k_adapt_max_pa).max(0.0);
            if !self.k_adapt_pa.is_finite() {
                self.k_adapt_pa = c.k_adapt_initial_pa;
            }
        }
        self.k_adapt_pa * u_pid / d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn make() -> Gcf2 {
        let c = Gcf2Config {
            dead_zone_sigmas: 0.0,
            gamma: 3e15,
            leakage_per_s: 0.5,
            k_adapt_initial_pa: 0.0,
            k_adapt_max_pa: 1e6,
        };
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        Gcf2::new(&c, &k)
    }

    #[test]
    fn the_coefficient_grows_with_a_persistent_error_and_stays_bounded() {
        let mut g = make();
        for _ in 0..100_000 {
            g.step(0.05, 0.2, 0.0, 1e7, 1e-3, true);
        }
        assert_eq!(g.k_adapt_pa(), 1e6);
        let u = g.step(0.05, 0.2, 0.0, 1e7, 1e-3, true);
        // Eq. 14: K_ad·U_PID / (2(p_s − p_0))
        assert!((u - 1e6 * 0.05 / (2.0 * 9.5e6)).abs() < 1e-12);
    }

    #[test]
    fn without_error_the_leakage_brings_it_back_and_it_never_goes_negative() {
        let mut g = make();
        for _ in 0..2000 {
            g.step(0.05, 0.2, 0.0, 1e7, 1e-3, true);
        }
        let high = g.k_adapt_pa();
        for _ in 0..5000 {
            g.step(0.0, 0.0, 0.0, 1e7, 1e-3, true);
        }
        assert!(g.k_adapt_pa() < 0.1 * high);
        for _ in 0..5000 {
            g.step(0.05, -0.2, 0.0, 1e7, 1e-3, true);
        }
        assert_eq!(g.k_adapt_pa(), 0.0);
    }

    #[test]
    fn the_load_pressure_raises_the_compensation_in_the_flow_direction() {
        let mut g = make();
        g.k_adapt_pa = 5e5;
        let free = g.step(0.05, 0.0, 0.0, 1e7, 1e-3, false);
        let loaded = g.step(0.05, 0.0, 4e6, 1e7, 1e-3, false);
        assert!(loaded > free);
        assert!((loaded / free - 9.5 / 5.5).abs() < 1e-9);
    }
}

#[cfg(test)]
mod frequency_response {
    use super::*;

    /// Eq. 14 with K_ad held is a pure gain on U_PID: K_ad / (2(p_s − p_0 − σ₂·p̂_L)), the same
    /// magnitude and zero phase at every frequency.
    #[test]
    fn with_the_coefficient_held_it_is_the_static_gain_of_eq_14() {
        let c = Gcf2Config {
            dead_zone_sigmas: 0.0,
            gamma: 0.0,
            leakage_per_s: 0.0,
            k_adapt_initial_pa: 4e5,
            k_adapt_max_pa: 1e6,
        };
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let ts = 1e-3;
        for f in [0.5, 5.0, 50.0] {
            let mut g = Gcf2::new(&c, &k);
            let (mag, ph) = crate::rt::control::sine_response(f, ts, 0.01, |x| {
                g.step(x, 0.0, 0.0, 1e7, ts, false)
            });
            let want = 4e5 / (2.0 * 9.5e6);
            assert!((mag / want - 1.0).abs() < 0.01, "{f} Hz: {mag} vs {want}");
            assert!(ph.abs() < 0.01, "{f} Hz: phase {ph}");
        }
    }
}
