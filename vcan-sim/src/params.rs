//! Plant parameters, loaded from `bench-profiles/plant.toml`. SI units throughout; every
//! field name carries its unit. Overrides (robustness campaigns) are applied by name.

use serde::{Deserialize, Serialize};

/// Servo valve (spool dynamics and flow).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveParams {
    pub omega_rad_s: f64,
    pub zeta: f64,
    pub k_sv_m_per_v: f64,
    pub u_sat_v: f64,
    pub k_d: f64,
    /// Smoothing of the square root near zero pressure drop (δp in φ).
    pub dp_smooth_pa: f64,
    /// Laminar null leakage of each metering edge, keeps the mean pressure well posed.
    pub null_leak_m3_s_pa: f64,
}

/// One cylinder (both are identical on the bench, masses may differ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderParams {
    pub a_p_m2: f64,
    pub stroke_m: f64,
    pub l0_m: f64,
    pub v_g1_m3: f64,
    pub v_g2_m3: f64,
    pub c_ip_m3_s_pa: f64,
    pub c_ep_m3_s_pa: f64,
    pub mass_t_kg: f64,
    pub mass_d_kg: f64,
    pub end_stop_n_m: f64,
    pub end_stop_damping_n_s_m: f64,
}

/// Friction of each piston: Stribeck + Coulomb (smoothed by tanh) + viscous.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionParams {
    pub coulomb_n: f64,
    pub static_n: f64,
    pub stribeck_m_s: f64,
    pub viscous_n_s_m: f64,
    pub smoothing_m_s: f64,
}

/// Hydraulic supply and fluid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidParams {
    pub p_s_pa: f64,
    pub p_0_pa: f64,
    pub beta_e_pa: f64,
    pub p_floor_pa: f64,
    pub oil_temp_c: f64,
}

/// The force sensor between the rods, a stiff spring-damper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingParams {
    pub k_n_m: f64,
    pub b_n_s_m: f64,
}

/// Sensor models: seeded Gaussian noise (σ) and an optional first-order anti-alias lag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    pub force_sigma_n: f64,
    pub position_sigma_m: f64,
    pub speed_sigma_m_s: f64,
    pub pressure_sigma_pa: f64,
    pub anti_alias_tau_s: f64,
}

/// The fixed-step integrator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorParams {
    /// Largest RK4 step; each control period is cut into ceil(period / max_step) equal steps.
    pub max_step_s: f64,
}

/// Every plant parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    pub valve: ValveParams,
    pub cylinder: CylinderParams,
    pub friction: FrictionParams,
    pub fluid: FluidParams,
    pub coupling: CouplingParams,
    pub sensors: SensorParams,
    pub integrator: IntegratorParams,
    /// The paper's 6-state mode: the disturbance rod follows its command kinematically.
    #[serde(default)]
    pub paper_mode: bool,
}

/// The shipped `bench-profiles/plant.toml`.
pub const DEFAULT_PLANT_TOML: &str = include_str!("../../bench-profiles/plant.toml");

impl Default for PlantParams {
    fn default() -> Self {
        toml::from_str(DEFAULT_PLANT_TOML).expect("bench-profiles/plant.toml parses")
    }
}

/// A plant parameter that a profile may scale per run (robustness campaigns).
pub const OVERRIDABLE: &[&str] = &[
    "fluid.beta_e_pa",
    "fluid.p_s_pa",
    "coupling.k_n_m",
    "coupling.b_n_s_m",
    "cylinder.v_g1_m3",
    "cylinder.v_g2_m3",
    "valve.k_d",
    "cylinder.c_ip_m3_s_pa",
    "friction.coulomb_n",
];

impl PlantParams {
    /// RK4 steps per control period of `period_s`.
    pub fn substeps(&self, period_s: f64) -> u32 {
        (period_s / self.integrator.max_step_s - 1e-9)
            .ceil()
            .max(1.0) as u32
    }

    /// A mutable reference to a parameter by its dotted name.
    pub fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "fluid.beta_e_pa" => &mut self.fluid.beta_e_pa,
            "fluid.p_s_pa" => &mut self.fluid.p_s_pa,
            "coupling.k_n_m" => &mut self.coupling.k_n_m,
            "coupling.b_n_s_m" => &mut self.coupling.b_n_s_m,
            "cylinder.v_g1_m3" => &mut self.cylinder.v_g1_m3,
            "cylinder.v_g2_m3" => &mut self.cylinder.v_g2_m3,
            "valve.k_d" => &mut self.valve.k_d,
            "cylinder.c_ip_m3_s_pa" => &mut self.cylinder.c_ip_m3_s_pa,
            "friction.coulomb_n" => &mut self.friction.coulomb_n,
            _ => return None,
        })
    }

    /// Applies `name *= factor`; unknown names are an error naming the allowed ones.
    pub fn scale(&mut self, name: &str, factor: f64) -> Result<(), String> {
        let f = self.field_mut(name).ok_or_else(|| {
            format!(
                "unknown plant parameter `{name}` (allowed: {})",
                OVERRIDABLE.join(", ")
            )
        })?;
        *f *= factor;
        Ok(())
    }

    /// Plausibility of the values (positive where they must be).
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("valve.omega_rad_s", self.valve.omega_rad_s),
            ("valve.k_sv_m_per_v", self.valve.k_sv_m_per_v),
            ("valve.u_sat_v", self.valve.u_sat_v),
            ("valve.k_d", self.valve.k_d),
            ("cylinder.a_p_m2", self.cylinder.a_p_m2),
            ("cylinder.l0_m", self.cylinder.l0_m),
            ("cylinder.v_g1_m3", self.cylinder.v_g1_m3),
            ("cylinder.v_g2_m3", self.cylinder.v_g2_m3),
            ("cylinder.mass_t_kg", self.cylinder.mass_t_kg),
            ("cylinder.mass_d_kg", self.cylinder.mass_d_kg),
            ("fluid.beta_e_pa", self.fluid.beta_e_pa),
            ("fluid.p_s_pa", self.fluid.p_s_pa),
            ("coupling.k_n_m", self.coupling.k_n_m),
            ("friction.smoothing_m_s", self.friction.smoothing_m_s),
            ("friction.stribeck_m_s", self.friction.stribeck_m_s),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be positive, got {v}"));
            }
        }
        if self.fluid.p_0_pa >= self.fluid.p_s_pa {
            return Err("fluid.p_0_pa must be below fluid.p_s_pa".into());
        }
        if !(self.integrator.max_step_s > 0.0 && self.integrator.max_step_s <= 1e-3) {
            return Err(format!(
                "integrator.max_step_s {} must be in (0, 1 ms]; with the default friction smoothing RK4 is stable only up to ~92 us",
                self.integrator.max_step_s
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_plant_toml_has_table_1_values() {
        let p = PlantParams::default();
        p.validate().unwrap();
        assert_eq!(p.valve.omega_rad_s, 628.0);
        assert_eq!(p.valve.zeta, 0.77);
        assert_eq!(p.valve.k_sv_m_per_v, 4.5e-4);
        assert_eq!(p.cylinder.a_p_m2, 3.368e-4);
        assert_eq!(p.fluid.p_s_pa, 1e7);
        assert_eq!(p.fluid.beta_e_pa, 8e8);
        assert_eq!(p.valve.k_d, 1.248e-4);
    }

    #[test]
    fn overrides_scale_by_name_and_refuse_unknown_names() {
        let mut p = PlantParams::default();
        p.scale("fluid.beta_e_pa", 1.2).unwrap();
        assert!((p.fluid.beta_e_pa - 9.6e8).abs() < 1.0);
        let e = p.scale("fluid.viscosity", 1.2).unwrap_err();
        assert!(e.starts_with("unknown plant parameter `fluid.viscosity`"));
    }
}
