//! Beyond the paper, bench-only: disturbance-command feed-forward. Both loops run in this
//! controller, so the disturbance valve's command is known in the same cycle it is sent. The
//! two valves and cylinders are alike, so mirroring that command onto the tested valve moves
//! the tested rod with the disturbance rod and the sensor sees almost nothing:
//! U_ff = −g·u_D·K̂_q,D / K̂_q,T with both flow gains from the measured load pressures
//! (c = 2, the flow-consistent form). The load-simulator literature calls this eliminating
//! the "extra force" with the motion system's command; it needs both axes on one controller.

use bench_config::{CrossFfConfig, PlantConstants};

/// Stateless but for its constants.
#[derive(Debug, Clone)]
pub struct CrossFf {
    gain: f64,
    k: PlantConstants,
}

impl CrossFf {
    /// The compensator.
    pub fn new(c: &CrossFfConfig, k: &PlantConstants) -> Self {
        Self {
            gain: c.gain,
            k: *k,
        }
    }

    /// U_ff for the disturbance command `u_d_v`.
    pub fn step(&self, u_d_v: f64, p_l_d_pa: f64, p_l_t_pa: f64, p_s_pa: f64) -> f64 {
        let sigma_d = if u_d_v >= 0.0 { 1.0 } else { -1.0 };
        let kq_d = super::flow_gain(&self.k, p_s_pa, p_l_d_pa, sigma_d, 2.0);
        let kq_t = super::flow_gain(&self.k, p_s_pa, p_l_t_pa, -sigma_d, 2.0);
        -self.gain * u_d_v * kq_d / kq_t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirrors_the_command_and_corrects_for_unequal_loads() {
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let c = CrossFf::new(&CrossFfConfig { gain: 1.0 }, &k);
        assert!((c.step(0.1, 0.0, 0.0, 1e7) + 0.1).abs() < 1e-15);
        // the sensor compressed: both chambers 1 loaded; the disturbance rod extends against
        // a smaller pressure drop than the tested rod retracts with -> a smaller tested command
        let u = c.step(0.1, 3e6, 3e6, 1e7);
        assert!(
            (u + 0.1 * ((9.5e6 - 3e6) / (9.5e6 + 3e6f64)).sqrt()).abs() < 1e-12,
            "{u}"
        );
    }
}
