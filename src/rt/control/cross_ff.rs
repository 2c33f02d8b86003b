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

    /// U_ff for the disturbance command `u_d_v`. Both valves hold their pistons' leaks open
    /// under a preload (`q_hold_d_m3_s`, `q_hold_t_m3_s`): the disturbance valve's flow less
    /// its holding flow is what moves its rod; mirrored, plus the tested valve's own holding
    /// flow, it is one flow, inverted once through the edges it opens (in volts, each part
    /// through its own direction's gain, a 2 kN preload cost 8-50 points on sines).
    pub fn step(
        &self,
        u_d_v: f64,
        q_hold_d_m3_s: f64,
        q_hold_t_m3_s: f64,
        p_l_d_pa: f64,
        p_l_t_pa: f64,
        p_s_pa: f64,
    ) -> f64 {
        let sigma_d = if u_d_v >= 0.0 { 1.0 } else { -1.0 };
        let kq_d = super::flow_gain(&self.k, p_s_pa, p_l_d_pa, sigma_d, 2.0);
        let q_motion_d = u_d_v * kq_d - q_hold_d_m3_s;
        let q_t = -self.gain * q_motion_d + q_hold_t_m3_s;
        let sigma_t = if q_t >= 0.0 { 1.0 } else { -1.0 };
        q_t / super::flow_gain(&self.k, p_s_pa, p_l_t_pa, sigma_t, 2.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At a 2 kN preload both valves hold their leaks open (C_ip·p_L, Table 1). A small
    /// disturbance command past its holding flow moves its rod; the tested valve must let the
    /// same flow less, and while its holding flow is larger, its spool stays on the holding
    /// side: one flow through that side's edges. The expectation is the orifice law written
    /// out with Table 1's constants.
    #[test]
    fn under_a_preload_the_mirrored_flow_and_the_holding_flow_are_one_flow() {
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let c = CrossFf::new(&CrossFfConfig { gain: 1.0 }, &k);
        let (a_p, k_sv, k_d, c_ip, p_s, p_0) = (3.368e-4, 4.5e-4, 1.248e-4, 2.38e-13, 1e7, 5e5);
        let p_l = 2000.0 / a_p;
        let orifice = |p_l: f64, sigma: f64| k_sv * k_d * ((p_s - p_0 - sigma * p_l) / 2.0).sqrt();
        // the disturbance cylinder pulls (its load pressure is −p_L): its valve holds at
        // −0.0189 V; at −0.015 V it lets less than its leak and its rod moves out a little
        let (q_hold_d, q_hold_t) = (-c_ip * p_l, c_ip * p_l);
        let u_d = -0.015;
        let q_motion_d = u_d * orifice(-p_l, -1.0) - q_hold_d;
        assert!(q_motion_d > 0.0);
        let q_t = -q_motion_d + q_hold_t;
        assert!(q_t > 0.0, "the holding flow still dominates: {q_t}");
        let want = q_t / orifice(p_l, 1.0);
        let got = c.step(u_d, q_hold_d, q_hold_t, -p_l, p_l, p_s);
        assert!((got / want - 1.0).abs() < 1e-9, "{got} V vs {want} V");
        // with half the tested leak fed forward (`leakage_ff = 0.5`) a smaller disturbance
        // opening leaves the tested spool on the other side from the mirror of the
        // disturbance spool: its own edges decide
        let (u_d, q_hold_t) = (-0.005, 0.5 * c_ip * p_l);
        let q_t = -(u_d * orifice(-p_l, -1.0) - q_hold_d) + q_hold_t;
        assert!(q_t < 0.0, "{q_t}");
        let want = q_t / orifice(p_l, -1.0);
        let got = c.step(u_d, q_hold_d, q_hold_t, -p_l, p_l, p_s);
        assert!((got / want - 1.0).abs() < 1e-9, "{got} V vs {want} V");
    }

    #[test]
    fn mirrors_the_command_and_corrects_for_unequal_loads() {
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let c = CrossFf::new(&CrossFfConfig { gain: 1.0 }, &k);
        assert!((c.step(0.1, 0.0, 0.0, 0.0, 0.0, 1e7) + 0.1).abs() < 1e-15);
        // the sensor compressed: both chambers 1 loaded; the disturbance rod extends against
        // a smaller pressure drop than the tested rod retracts with -> a smaller tested command
        let u = c.step(0.1, 0.0, 0.0, 3e6, 3e6, 1e7);
        assert!(
            (u + 0.1 * ((9.5e6 - 3e6) / (9.5e6 + 3e6f64)).sqrt()).abs() < 1e-12,
            "{u}"
        );
    }
}
