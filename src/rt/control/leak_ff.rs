//! The force loop's leakage feed-forward: a valve-controlled cylinder holding a load leaks
//! oil across its piston (Q = C_ip·p_L), and with P control only a force error can open the
//! valve to replace it (about 93 N at 2 kN on the emulator). This term opens it from the
//! set-point instead: no integrator that charges during an impact, and exactly 0 at a 0 N
//! set-point (on the paper's cells it acts only in the start-up ramp from the rest force).

use super::flow_gain;
use bench_config::PlantConstants;

/// Both metering edges carry the flow: ps − p1 = p2 − p0 = (ps − p0 − p_L)/2 (c = 2).
const FLOW_CONSTANT: f64 = 2.0;

/// The term never asks for more than this (V): Table 1's leakage needs 0.053 V at the stall
/// load; every volt the model gets wrong is 1/(kp·K_F) ≈ 5 kN of static error, so a leakage
/// set far too high must not drive the rod across the bench.
pub const MAX_LEAKAGE_FF_V: f64 = 0.1;

/// The valve command (V) that supplies `gain` × the leakage C_ip·p_L at the load pressure
/// p_L = F_r / A_p of the set-point `force_ref_n`, through the flow gain at that load and the
/// measured supply `p_s_pa` (p_L clipped to ±0.9 of the pressure drop, as the flow gain).
pub fn leakage_ff_v(k: &PlantConstants, gain: f64, force_ref_n: f64, p_s_pa: f64) -> f64 {
    leakage_ff(k, gain, force_ref_n, p_s_pa).0
}

/// The flow (m³/s) that `leakage_ff_v` opens the valve for: the same bound in volts, so
/// a feed-forward that adds it to other flows before inverting the orifice law asks no more.
pub fn leakage_flow_m3_s(k: &PlantConstants, gain: f64, force_ref_n: f64, p_s_pa: f64) -> f64 {
    let (u, k_q) = leakage_ff(k, gain, force_ref_n, p_s_pa);
    u * k_q
}

/// The command and the flow gain it was computed with.
fn leakage_ff(k: &PlantConstants, gain: f64, force_ref_n: f64, p_s_pa: f64) -> (f64, f64) {
    if gain == 0.0 || force_ref_n == 0.0 {
        return (0.0, 0.0);
    }
    let dp = (p_s_pa - k.p_0_pa).max(0.1 * (k.p_s_pa - k.p_0_pa));
    let p_l = (force_ref_n / k.a_p_m2).max(-0.9 * dp).min(0.9 * dp);
    let k_q = flow_gain(k, p_s_pa, p_l, p_l.signum(), FLOW_CONSTANT);
    let u = (gain * k.c_ip_m3_s_pa * p_l / k_q).clamp(-MAX_LEAKAGE_FF_V, MAX_LEAKAGE_FF_V);
    (u, k_q)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The expectation is Table 1 and the orifice law, written out here: at 2 kN,
    /// p_L = 2000 / 3.368e-4 Pa, the leak 2.38e-13·p_L m³/s, the flow per volt
    /// 4.5e-4 · 1.248e-4 · √((1e7 − 5e5 − p_L) / 2).
    #[test]
    fn the_command_replaces_table_1s_leakage_at_the_set_points_load() {
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let p_l = 2000.0 / 3.368e-4;
        let want = 2.38e-13 * p_l / (4.5e-4 * 1.248e-4 * ((1e7 - 5e5 - p_l) / 2.0f64).sqrt());
        let got = leakage_ff_v(&k, 1.0, 2000.0, 1e7);
        assert!((got - want).abs() < 1e-12 * want.abs(), "{got} vs {want}");
        // a pulling load opens the valve the other way, through the other edges' drop
        let pull = leakage_ff_v(&k, 1.0, -2000.0, 1e7);
        assert!((pull + want).abs() < 1e-12 * want.abs(), "{pull}");
        assert_eq!(leakage_ff_v(&k, 0.5, 2000.0, 1e7), 0.5 * got);
        // exactly nothing at a 0 N set-point or with the term off
        assert_eq!(leakage_ff_v(&k, 1.0, 0.0, 1e7).to_bits(), 0.0f64.to_bits());
        assert_eq!(
            leakage_ff_v(&k, 0.0, 2000.0, 1e7).to_bits(),
            0.0f64.to_bits()
        );
        // a set-point beyond the stall force or a pump that is off stays finite and bounded
        for (f, p_s) in [(1e7, 1e7), (-1e7, 1e7), (2000.0, 0.0), (2000.0, -1e6)] {
            let u = leakage_ff_v(&k, 1.0, f, p_s);
            assert!(
                u.is_finite() && u.abs() <= MAX_LEAKAGE_FF_V,
                "{f} {p_s}: {u}"
            );
        }
        let leaky = PlantConstants {
            c_ip_m3_s_pa: 1e-11,
            ..k
        };
        assert_eq!(leakage_ff_v(&leaky, 2.0, 3000.0, 1e7), MAX_LEAKAGE_FF_V);
    }
}
