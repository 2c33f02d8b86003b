//! Gcf3: the parameter self-tuning PID that adjusts the forward-path gain on line. The paper
//! only cites it (refs 18–21, "adaptive interaction"); we implement the gradient law of the
//! docs/model.md §6, with the plant derivative replaced by its sign:
//! K_p ← Proj{K_p + T_s(γ_p·e² − σ(K_p − K_p0))}, K_i with e·Σe·T_s, K_d with e·Δe/T_s,
//! each bounded to [K0, β·K0] so it cannot run away (the loop's gain margin is small).

use bench_config::Gcf3Config;

/// Gcf3's state: the three gains and the error memory.
#[derive(Debug, Clone)]
pub struct Gcf3 {
    cfg: Gcf3Config,
    nominal: [f64; 3],
    gains: [f64; 3],
    sum_e: f64,
    prev_e: f64,
}

impl Gcf3 {
    /// A tuner starting at the nominal gains [kp, ki, kd].
    pub fn new(cfg: &Gcf3Config, nominal: [f64; 3]) -> Self {
        Self {
            cfg: cfg.clone(),
            nominal,
            gains: nominal,
            sum_e: 0.0,
            prev_e: 0.0,
        }
    }

    /// The nominal gains.
    pub fn nominal(&self) -> [f64; 3] {
        self.nominal
    }

    /// One tick on the voltage error `e`; returns the gains to use.
    pub fn step(&mut self, e: f64, ts: f64) -> [f64; 3] {
        // the error memory is bounded: a long saturation cannot overflow it
        self.sum_e = (self.sum_e + e * ts).clamp(-1e6, 1e6);
        let de = (e - self.prev_e) / ts;
        self.prev_e = e;
        let grads = [e * e, e * self.sum_e, e * de];
        let gammas = [self.cfg.gamma_p, self.cfg.gamma_i, self.cfg.gamma_d];
        for i in 0..3 {
            let k0 = self.nominal[i];
            let g = self.gains[i]
                + ts * (gammas[i] * grads[i] * k0.signum().abs()
                    - self.cfg.leakage_per_s * (self.gains[i] - k0));
            // [K0, β·K0] with β ≥ 1 (validated); min/max so a bad bound cannot panic
            let g = g.min(self.cfg.max_gain_ratio * k0).max(k0);
            self.gains[i] = if g.is_finite() { g } else { k0 };
        }
        self.gains
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> Gcf3Config {
        Gcf3Config {
            gamma_p: 2000.0,
            gamma_i: 0.0,
            gamma_d: 0.5,
            leakage_per_s: 0.5,
            max_gain_ratio: 1.25,
            dead_zone_sigmas: 0.0,
        }
    }

    #[test]
    fn gains_rise_with_error_and_never_leave_their_bounds() {
        let mut t = Gcf3::new(&cfg(), [0.25, 0.0, 3e-4]);
        for k in 0..50_000 {
            let e = if k % 2 == 0 { 0.3 } else { -0.3 };
            let g = t.step(e, 1e-3);
            assert!(g[0] >= 0.25 && g[0] <= 0.25 * 1.25 + 1e-15);
            assert!(g[2] >= 3e-4 && g[2] <= 3e-4 * 1.25 + 1e-18);
            assert_eq!(g[1], 0.0, "a zero nominal gain stays zero");
        }
        assert!((t.step(0.3, 1e-3)[0] - 0.3125).abs() < 1e-12);
    }

    #[test]
    fn without_error_the_gains_return_to_nominal() {
        let mut t = Gcf3::new(&cfg(), [0.25, 0.0, 3e-4]);
        for _ in 0..1000 {
            t.step(0.3, 1e-3);
        }
        for _ in 0..20_000 {
            t.step(0.0, 1e-3);
        }
        assert!((t.step(0.0, 1e-3)[0] - 0.25).abs() < 1e-4);
    }
}
