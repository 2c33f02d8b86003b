//! The plant parameters the identification can fit, each a factor on the prior plant's value
//! (or an offset) and the plant fields it moves. The rest of the plant (areas, stroke,
//! volumes, masses, the Stribeck shape) is taken from the prior as it is: geometry is
//! measured with a calliper, not fitted.

use vcan_sim::PlantParams;

/// How a parameter moves the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// Every field in `fields` times e^θ.
    Factor,
    /// The force sensor's zero offset: the prior's plus θ · `OFFSET_SCALE_N`.
    OffsetN,
}

/// θ's unit for an offset (N per unit of θ): keeps the fit's variables of one size.
pub const OFFSET_SCALE_N: f64 = 10.0;

/// Largest factor either way a fit may move a parameter: a plant further off than this from
/// the prior is a different rig (say so with a better prior), not a fit.
pub const MAX_FACTOR: f64 = 4.0;

/// The log factor a θ stands for: θ itself near the prior, bending smoothly toward
/// ±ln `MAX_FACTOR` (a hard clamp would leave the optimiser a flat cost, no way back).
pub fn log_factor(theta: f64) -> f64 {
    let l = MAX_FACTOR.ln();
    l * libm::tanh(theta / l)
}

/// d log_factor / dθ: carries θ's standard deviation to the factor's.
pub fn log_factor_slope(theta: f64) -> f64 {
    let t = libm::tanh(theta / MAX_FACTOR.ln());
    1.0 - t * t
}

/// One fittable parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Its name in reports and in `plant.toml` (the first of `fields`).
    pub name: &'static str,
    /// What it is, in words.
    pub what: &'static str,
    pub form: Form,
    /// The plant fields it sets (dotted, as `PlantParams::scale` names them).
    pub fields: &'static [&'static str],
}

const fn factor(
    name: &'static str,
    what: &'static str,
    fields: &'static [&'static str],
) -> Candidate {
    Candidate {
        name,
        what,
        form: Form::Factor,
        fields,
    }
}

/// Every parameter `identify` tries, tested side first.
pub const CANDIDATES: [Candidate; 15] = [
    factor(
        "tested.valve.k_sv_m_per_v",
        "tested valve's flow gain (K_sv; K_d kept: only their product shows)",
        &["tested.valve.k_sv_m_per_v"],
    ),
    factor(
        "tested.valve.u_sat_v",
        "tested valve's input limit (its knee scales with it)",
        &["tested.valve.u_sat_v"],
    ),
    factor(
        "tested.valve.omega_rad_s",
        "tested valve's bandwidth",
        &["tested.valve.omega_rad_s"],
    ),
    factor(
        "tested.cylinder.c_ip_m3_s_pa",
        "tested cylinder's internal leakage",
        &["tested.cylinder.c_ip_m3_s_pa"],
    ),
    factor(
        "tested.friction.coulomb_n",
        "tested rod's Coulomb friction (its static peak in proportion)",
        &["tested.friction.coulomb_n", "tested.friction.static_n"],
    ),
    factor(
        "tested.friction.viscous_n_s_m",
        "tested rod's viscous friction",
        &["tested.friction.viscous_n_s_m"],
    ),
    factor(
        "disturbance.valve.k_sv_m_per_v",
        "disturbance valve's flow gain (K_sv; K_d kept)",
        &["disturbance.valve.k_sv_m_per_v"],
    ),
    factor(
        "disturbance.valve.u_sat_v",
        "disturbance valve's input limit (its knee scales with it)",
        &["disturbance.valve.u_sat_v"],
    ),
    factor(
        "disturbance.valve.omega_rad_s",
        "disturbance valve's bandwidth",
        &["disturbance.valve.omega_rad_s"],
    ),
    factor(
        "disturbance.cylinder.c_ip_m3_s_pa",
        "disturbance cylinder's internal leakage",
        &["disturbance.cylinder.c_ip_m3_s_pa"],
    ),
    factor(
        "disturbance.friction.coulomb_n",
        "disturbance rod's Coulomb friction (its static peak in proportion)",
        &[
            "disturbance.friction.coulomb_n",
            "disturbance.friction.static_n",
        ],
    ),
    factor(
        "disturbance.friction.viscous_n_s_m",
        "disturbance rod's viscous friction",
        &["disturbance.friction.viscous_n_s_m"],
    ),
    factor(
        "fluid.beta_e_pa",
        "bulk modulus (over the prior's oil volumes: only β/V shows)",
        &["fluid.beta_e_pa"],
    ),
    factor(
        "coupling.k_n_m",
        "coupling stiffness (load cell, rods, frame)",
        &["coupling.k_n_m"],
    ),
    Candidate {
        name: "sensors.force_zero_offset_n",
        what: "load cell's zero offset (in the log's force, after the bench's tare)",
        form: Form::OffsetN,
        fields: &["sensors.force_zero_offset_n"],
    },
];

/// The field `name` of `p` (a dotted plant key this module uses).
pub fn value(p: &PlantParams, name: &str) -> f64 {
    let (side, rest) = match name.split_once('.') {
        Some(("tested", r)) => (Some(&p.tested), r),
        Some(("disturbance", r)) => (Some(&p.disturbance), r),
        _ => (None, name),
    };
    match (side, rest) {
        (Some(s), "valve.k_sv_m_per_v") => s.valve.k_sv_m_per_v,
        (Some(s), "valve.u_sat_v") => s.valve.u_sat_v,
        (Some(s), "valve.omega_rad_s") => s.valve.omega_rad_s,
        (Some(s), "cylinder.c_ip_m3_s_pa") => s.cylinder.c_ip_m3_s_pa,
        (Some(s), "friction.coulomb_n") => s.friction.coulomb_n,
        (Some(s), "friction.static_n") => s.friction.static_n,
        (Some(s), "friction.viscous_n_s_m") => s.friction.viscous_n_s_m,
        (None, "fluid.beta_e_pa") => p.fluid.beta_e_pa,
        (None, "coupling.k_n_m") => p.coupling.k_n_m,
        (None, "sensors.force_zero_offset_n") => p.sensors.force_zero_offset_n,
        _ => f64::NAN,
    }
}

/// The plant at θ: `prior` with each of `active`'s candidates moved by its θ (a factor
/// e^log_factor(θ), within `MAX_FACTOR` either way). None when that plant is not valid.
pub fn plant_at(prior: &PlantParams, active: &[usize], theta: &[f64]) -> Option<PlantParams> {
    let mut p = *prior;
    for (&c, &th) in active.iter().zip(theta) {
        let cand = &CANDIDATES[c];
        match cand.form {
            Form::Factor => {
                let f = log_factor(th).exp();
                for field in cand.fields {
                    scale_field(&mut p, field, f);
                }
            }
            Form::OffsetN => {
                p.sensors.force_zero_offset_n =
                    prior.sensors.force_zero_offset_n + th * OFFSET_SCALE_N;
            }
        }
    }
    p.validate().ok().map(|()| p)
}

/// `name *= factor` without `PlantParams::scale`'s validation (once per plant is enough).
fn scale_field(p: &mut PlantParams, name: &str, factor: f64) {
    let (side, rest) = match name.split_once('.') {
        Some(("tested", r)) => (Some(&mut p.tested), r),
        Some(("disturbance", r)) => (Some(&mut p.disturbance), r),
        _ => (None, name),
    };
    let field = match (side, rest) {
        (Some(s), "valve.k_sv_m_per_v") => &mut s.valve.k_sv_m_per_v,
        (Some(s), "valve.u_sat_v") => &mut s.valve.u_sat_v,
        (Some(s), "valve.omega_rad_s") => &mut s.valve.omega_rad_s,
        (Some(s), "cylinder.c_ip_m3_s_pa") => &mut s.cylinder.c_ip_m3_s_pa,
        (Some(s), "friction.coulomb_n") => &mut s.friction.coulomb_n,
        (Some(s), "friction.static_n") => &mut s.friction.static_n,
        (Some(s), "friction.viscous_n_s_m") => &mut s.friction.viscous_n_s_m,
        (None, "fluid.beta_e_pa") => &mut p.fluid.beta_e_pa,
        (None, "coupling.k_n_m") => &mut p.coupling.k_n_m,
        _ => return,
    };
    *field *= factor;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_candidate_field_is_a_plant_field_that_moves() {
        let prior = PlantParams::default();
        for (c, cand) in CANDIDATES.iter().enumerate() {
            let moved = plant_at(&prior, &[c], &[0.1]).unwrap();
            for f in cand.fields {
                let (a, b) = (value(&prior, f), value(&moved, f));
                assert!(a.is_finite() && b.is_finite(), "{f}");
                match cand.form {
                    Form::Factor => assert!(
                        (b / a - log_factor(0.1).exp()).abs() < 1e-12,
                        "{f}: {a} -> {b}"
                    ),
                    Form::OffsetN => assert_eq!(b - a, 1.0),
                }
            }
            // the same move as the plant's own override mechanism (independent path)
            if cand.form == Form::Factor {
                let mut by_scale = prior;
                for f in cand.fields {
                    by_scale.scale(f, log_factor(0.1).exp()).unwrap();
                }
                assert_eq!(by_scale, moved, "{}", cand.name);
            }
        }
    }

    #[test]
    fn a_factor_is_clamped_and_an_invalid_plant_is_none() {
        let prior = PlantParams::default();
        let far = plant_at(&prior, &[13], &[30.0]).unwrap();
        assert!((far.coupling.k_n_m / prior.coupling.k_n_m - MAX_FACTOR).abs() < 1e-9);
        let near = plant_at(&prior, &[13], &[0.01]).unwrap();
        assert!((near.coupling.k_n_m / prior.coupling.k_n_m - 0.01f64.exp()).abs() < 1e-6);
        assert!(log_factor_slope(5.0) > 0.0, "never flat");
        let mut bad = prior;
        bad.fluid.beta_e_pa = f64::NAN;
        assert!(plant_at(&bad, &[0], &[0.0]).is_none());
    }
}
