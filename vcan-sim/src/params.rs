//! Plant parameters, loaded from `bench-profiles/plant.toml`. SI units throughout; every
//! field name carries its unit. Each side of the bench (the tested cylinder and the
//! disturbance cylinder) has its own valve, cylinder and friction; a `[disturbance]` left out
//! is a copy of `[tested]`. One supply, one coupling. Overrides (robustness campaigns) are
//! applied by name, per side or to both.

use std::path::Path;

use bench_config::located::{self, Checker, ConfigErrors, FieldError, FieldPath};
use serde::{Deserialize, Serialize};

/// Servo valve (spool dynamics and flow).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ValveParams {
    /// Natural frequency ω of the spool (Table 1).
    pub omega_rad_s: f64,
    /// Damping ratio ζ of the spool.
    pub zeta: f64,
    /// Spool displacement per volt K_sv.
    pub k_sv_m_per_v: f64,
    /// The input the spool tends to at full opening (the asymptote of its input limit).
    pub u_sat_v: f64,
    /// Where the input limit begins, as a fraction of `u_sat_v`: 1 is a hard clamp at
    /// `u_sat_v`; below 1 the spool input is linear up to `knee·u_sat_v` and then bends
    /// smoothly (tanh) toward `u_sat_v`, as a spool whose flow saturates gradually does.
    #[serde(default = "hard_knee")]
    pub saturation_knee: f64,
    /// Orifice flow coefficient K_d (m²/s per √Pa): Q = K_d·x_v·√Δp per metering edge.
    pub k_d: f64,
    /// Smoothing of the square root near zero pressure drop (δp in φ).
    pub dp_smooth_pa: f64,
    /// Laminar null leakage of each metering edge, keeps the mean pressure well posed.
    pub null_leak_m3_s_pa: f64,
}

fn hard_knee() -> f64 {
    1.0
}

impl ValveParams {
    /// The spool input the valve follows for a command `u_v`: linear up to the knee, then a
    /// smooth bend that never passes `u_sat_v` (a hard clamp when the knee is 1). Odd,
    /// continuous with its slope, monotonic.
    pub fn limited_input_v(&self, u_v: f64) -> f64 {
        let knee_v = self.saturation_knee * self.u_sat_v;
        let a = u_v.abs();
        if a <= knee_v {
            return u_v;
        }
        let room_v = self.u_sat_v - knee_v;
        // never past the asymptote, not even by the rounding of knee + room × tanh ≈ 1
        let bent = if room_v > 0.0 {
            (knee_v + room_v * libm::tanh((a - knee_v) / room_v)).min(self.u_sat_v)
        } else {
            self.u_sat_v
        };
        bent.copysign(u_v)
    }
}

/// One cylinder with the mass that moves with its rod.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CylinderParams {
    /// Piston area A_p (double rod: both chambers).
    pub a_p_m2: f64,
    /// Full stroke L.
    pub stroke_m: f64,
    /// Mid-stroke position L0 (the rods start there).
    pub l0_m: f64,
    /// Dead volume of chamber 1 (manifold channels), V1 = V_g1 + A_p·(L0 + x).
    pub v_g1_m3: f64,
    /// Dead volume of chamber 2, V2 = V_g2 + A_p·(L0 − x).
    pub v_g2_m3: f64,
    /// Internal leakage across the piston C_ip.
    pub c_ip_m3_s_pa: f64,
    /// External leakage of each chamber C_ep (0 in the paper's Eq. 2).
    pub c_ep_m3_s_pa: f64,
    /// Piston, rod, half the sensor and the oil that moves with them.
    pub mass_kg: f64,
    /// Stiffness of the end stops beyond the stroke half.
    pub end_stop_n_m: f64,
    /// Damping of the end stops while moving into them.
    pub end_stop_damping_n_s_m: f64,
}

/// Friction of a piston: Stribeck + Coulomb (smoothed by tanh) + viscous.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrictionParams {
    /// Coulomb (sliding) friction force F_c.
    pub coulomb_n: f64,
    /// Static (breakaway) friction force F_s of the Stribeck curve.
    pub static_n: f64,
    /// Stribeck velocity v_s: how fast static friction falls to Coulomb.
    pub stribeck_m_s: f64,
    /// Viscous friction B_v.
    pub viscous_n_s_m: f64,
    /// Velocity v_ε of the tanh that smooths the sign of the velocity (it bounds the
    /// integrator's step).
    pub smoothing_m_s: f64,
}

/// One side of the bench: its valve, its cylinder, its friction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SideParams {
    /// The servo valve.
    pub valve: ValveParams,
    /// The cylinder and its moving mass.
    pub cylinder: CylinderParams,
    /// The piston's friction.
    pub friction: FrictionParams,
}

/// Hydraulic supply and fluid (one supply for both sides).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FluidParams {
    /// Supply pressure p_s.
    pub p_s_pa: f64,
    /// Return pressure p_0.
    pub p_0_pa: f64,
    /// Effective bulk modulus β_e of the oil.
    pub beta_e_pa: f64,
    /// Lowest chamber pressure (cavitation floor; pressures are clipped to it).
    pub p_floor_pa: f64,
    /// Oil temperature, reported by the emulated supply unit.
    pub oil_temp_c: f64,
}

/// The force sensor between the rods, a stiff spring-damper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CouplingParams {
    /// Stiffness K of the load cell, rods and frame in series.
    pub k_n_m: f64,
    /// Damping B_p of the coupling.
    pub b_n_s_m: f64,
}

/// Sensor models: seeded Gaussian noise (σ) and an optional first-order anti-alias lag.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Load cell noise (σ of a seeded Gaussian).
    pub force_sigma_n: f64,
    /// The load cell's zero error (what `hivc-bench tare` measures and removes); 0 = ideal.
    #[serde(default)]
    pub force_zero_offset_n: f64,
    /// Position sensor noise (σ).
    pub position_sigma_m: f64,
    /// Speed channel noise (σ).
    pub speed_sigma_m_s: f64,
    /// Pressure sensor noise (σ).
    pub pressure_sigma_pa: f64,
    /// Time constant of each sensor's first-order anti-alias lag (0: none).
    pub anti_alias_tau_s: f64,
}

/// The fixed-step integrator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct IntegratorParams {
    /// Largest RK4 step (accuracy); each control period is cut into equal steps no longer than
    /// this nor than the plant's own stability limit (docs/model.md §4).
    pub max_step_s: f64,
}

/// plant.toml as written: `[disturbance]` may be left out.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawPlant {
    /// The tested side (force loop).
    tested: SideParams,
    /// The disturbance side (position loop); a copy of `tested` when left out.
    #[serde(default)]
    disturbance: Option<SideParams>,
    /// Supply and oil, one for both sides.
    fluid: FluidParams,
    /// The force sensor between the rods.
    coupling: CouplingParams,
    /// Sensor noise, zero error and lag.
    sensors: SensorParams,
    /// The fixed-step RK4 integrator.
    integrator: IntegratorParams,
    /// The paper's 6-state model: the disturbance rod follows its reference kinematically (no
    /// disturbance cylinder dynamics).
    #[serde(default)]
    paper_mode: bool,
}

/// The JSON schema of plant.toml (the configuration reference).
pub fn plant_schema() -> schemars::Schema {
    schemars::schema_for!(RawPlant)
}

/// Every plant parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "RawPlant")]
pub struct PlantParams {
    pub tested: SideParams,
    /// The disturbance side (a copy of the tested side unless plant.toml has its own).
    pub disturbance: SideParams,
    pub fluid: FluidParams,
    pub coupling: CouplingParams,
    pub sensors: SensorParams,
    pub integrator: IntegratorParams,
    /// The paper's 6-state mode: the disturbance rod follows its command kinematically.
    pub paper_mode: bool,
}

impl From<RawPlant> for PlantParams {
    fn from(r: RawPlant) -> Self {
        Self {
            tested: r.tested,
            disturbance: r.disturbance.unwrap_or(r.tested),
            fluid: r.fluid,
            coupling: r.coupling,
            sensors: r.sensors,
            integrator: r.integrator,
            paper_mode: r.paper_mode,
        }
    }
}

/// The shipped `bench-profiles/plant.toml`.
pub const DEFAULT_PLANT_TOML: &str = include_str!("../../bench-profiles/plant.toml");

impl Default for PlantParams {
    fn default() -> Self {
        toml::from_str(DEFAULT_PLANT_TOML).expect("bench-profiles/plant.toml parses")
    }
}

/// A plant override that cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    #[error(
        "unknown plant parameter `{name}` (allowed: {}; and per side {}, each also as `tested.<name>` or `disturbance.<name>`)",
        BENCH_FIELDS.join(", "),
        SIDE_FIELDS.join(", ")
    )]
    Unknown { name: String },
    #[error("{name} x{factor} makes the plant invalid: {errors}")]
    Invalid {
        name: String,
        factor: f64,
        errors: String,
    },
}

/// The per-side parameters a profile may scale, as `SECTION.FIELD` after a side prefix.
const SIDE_FIELDS: &[&str] = &[
    "cylinder.a_p_m2",
    "cylinder.v_g1_m3",
    "cylinder.v_g2_m3",
    "cylinder.c_ip_m3_s_pa",
    "cylinder.mass_kg",
    "valve.k_sv_m_per_v",
    "valve.k_d",
    "valve.omega_rad_s",
    "valve.zeta",
    "valve.u_sat_v",
    "friction.coulomb_n",
    "friction.static_n",
    "friction.viscous_n_s_m",
];

/// The bench-wide parameters a profile may scale.
const BENCH_FIELDS: &[&str] = &[
    "fluid.beta_e_pa",
    "fluid.p_s_pa",
    "coupling.k_n_m",
    "coupling.b_n_s_m",
    NOISE_FIELD,
];

/// Every sensor's noise σ at once (load cell, positions, speed, pressures): a noise level.
pub const NOISE_FIELD: &str = "sensors.noise";

impl SideParams {
    fn field_mut(&mut self, name: &str) -> Option<&mut f64> {
        let (v, c, f) = (&mut self.valve, &mut self.cylinder, &mut self.friction);
        Some(match name {
            "cylinder.a_p_m2" => &mut c.a_p_m2,
            "cylinder.v_g1_m3" => &mut c.v_g1_m3,
            "cylinder.v_g2_m3" => &mut c.v_g2_m3,
            "cylinder.c_ip_m3_s_pa" => &mut c.c_ip_m3_s_pa,
            "cylinder.mass_kg" => &mut c.mass_kg,
            "valve.k_sv_m_per_v" => &mut v.k_sv_m_per_v,
            "valve.k_d" => &mut v.k_d,
            "valve.omega_rad_s" => &mut v.omega_rad_s,
            "valve.zeta" => &mut v.zeta,
            "valve.u_sat_v" => &mut v.u_sat_v,
            "friction.coulomb_n" => &mut f.coulomb_n,
            "friction.static_n" => &mut f.static_n,
            "friction.viscous_n_s_m" => &mut f.viscous_n_s_m,
            _ => return None,
        })
    }

    /// Validates one side; errors are placed under `path` (`tested` or `disturbance`).
    fn check(&self, path: &FieldPath, c: &mut Checker) {
        let (v, cy, f) = (&self.valve, &self.cylinder, &self.friction);
        let p = |s: &str| path.join(s);
        c.positive(p("valve.omega_rad_s"), v.omega_rad_s, 1e5);
        c.positive(p("valve.zeta"), v.zeta, 10.0);
        c.positive(p("valve.k_sv_m_per_v"), v.k_sv_m_per_v, 1.0);
        c.positive(p("valve.u_sat_v"), v.u_sat_v, 10.0);
        c.range(p("valve.saturation_knee"), v.saturation_knee, 0.1, 1.0);
        c.positive(p("valve.k_d"), v.k_d, 1.0);
        c.positive(p("valve.dp_smooth_pa"), v.dp_smooth_pa, 1e7);
        c.range(p("valve.null_leak_m3_s_pa"), v.null_leak_m3_s_pa, 0.0, 1e-9);
        c.positive(p("cylinder.a_p_m2"), cy.a_p_m2, 1.0);
        c.positive(p("cylinder.stroke_m"), cy.stroke_m, 10.0);
        c.positive(p("cylinder.l0_m"), cy.l0_m, cy.stroke_m.max(0.0));
        c.positive(p("cylinder.v_g1_m3"), cy.v_g1_m3, 1.0);
        c.positive(p("cylinder.v_g2_m3"), cy.v_g2_m3, 1.0);
        c.range(p("cylinder.c_ip_m3_s_pa"), cy.c_ip_m3_s_pa, 0.0, 1e-9);
        c.range(p("cylinder.c_ep_m3_s_pa"), cy.c_ep_m3_s_pa, 0.0, 1e-9);
        c.positive(p("cylinder.mass_kg"), cy.mass_kg, 1e4);
        c.positive(p("cylinder.end_stop_n_m"), cy.end_stop_n_m, 1e12);
        c.range(
            p("cylinder.end_stop_damping_n_s_m"),
            cy.end_stop_damping_n_s_m,
            0.0,
            1e9,
        );
        c.range(p("friction.coulomb_n"), f.coulomb_n, 0.0, 1e5);
        c.range(p("friction.static_n"), f.static_n, 0.0, 1e5);
        // at least 1 µm/s: the integrator multiplies by their reciprocals
        c.range(p("friction.stribeck_m_s"), f.stribeck_m_s, 1e-6, 10.0);
        c.range(p("friction.viscous_n_s_m"), f.viscous_n_s_m, 0.0, 1e7);
        c.range(p("friction.smoothing_m_s"), f.smoothing_m_s, 1e-6, 10.0);
    }
}

impl PlantParams {
    /// RK4 steps per control period of `period_s`: the step is the smaller of
    /// `integrator.max_step_s` (accuracy) and the plant's own stability limit
    /// (`stable_step_s`, physics), so a stiffer plant takes more steps instead of diverging.
    pub fn substeps(&self, period_s: f64) -> u32 {
        self.substeps_unclamped(period_s)
            .clamp(1.0, f64::from(MAX_SUBSTEPS)) as u32
    }

    fn substeps_unclamped(&self, period_s: f64) -> f64 {
        let step_s = self.integrator.max_step_s.min(self.stable_step_s());
        (period_s / step_s - 1e-9).ceil()
    }

    /// The largest RK4 step this plant's stiffest motions allow, with margin. RK4 is stable
    /// for real eigenvalues down to −2.785/h and imaginary ones up to 2.83/h; the bounds used
    /// are 2.5 and 2.0. The stiffest real eigenvalue is the friction's slope at rest (the tanh
    /// smoothing: max(F_s, F_c)/v_ε + viscous, plus the Stribeck bump's slope when F_s < F_c)
    /// with both rods' share of the coupling damping, over the piston mass (3.2e4 1/s on the
    /// shipped plant, a bound on the −3.0e4 1/s eigenvalue); the fastest oscillations are the
    /// coupling mode √((k_h + 2K)/m) at mid stroke and the spool's ω (docs/model.md §4).
    /// End-stop contact (its damping adds to the friction's slope) is not in the bound: the
    /// position limits stop a run before a rod reaches its stop.
    pub fn stable_step_s(&self) -> f64 {
        let side = |s: &SideParams| {
            let f = &s.friction;
            let rest_n_s_m = f.static_n.max(f.coulomb_n) / f.smoothing_m_s
                + (f.coulomb_n - f.static_n).max(0.0) * STRIBECK_MAX_SLOPE / f.stribeck_m_s
                + f.viscous_n_s_m
                + 2.0 * self.coupling.b_n_s_m;
            let real_step_s = RK4_REAL_BOUND * s.cylinder.mass_kg / rest_n_s_m;
            let omega = (self.mid_stroke_stiffness_n_m(s) / s.cylinder.mass_kg).sqrt();
            // the spool: a damped second-order lag whose eigenvalues have modulus ω
            let fastest = omega.max(s.valve.omega_rad_s);
            real_step_s.min(RK4_IMAG_BOUND / fastest)
        };
        let tested = side(&self.tested);
        if self.paper_mode {
            tested
        } else {
            tested.min(side(&self.disturbance))
        }
    }

    /// Hydraulic plus twice the coupling stiffness of one side at mid stroke.
    fn mid_stroke_stiffness_n_m(&self, s: &SideParams) -> f64 {
        let cy = &s.cylinder;
        let v1 = cy.v_g1_m3 + cy.a_p_m2 * cy.l0_m;
        let v2 = cy.v_g2_m3 + cy.a_p_m2 * cy.l0_m;
        self.fluid.beta_e_pa * cy.a_p_m2 * cy.a_p_m2 * (1.0 / v1 + 1.0 / v2)
            + 2.0 * self.coupling.k_n_m
    }

    /// A bench-wide parameter by its dotted name.
    fn bench_field_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "fluid.beta_e_pa" => &mut self.fluid.beta_e_pa,
            "fluid.p_s_pa" => &mut self.fluid.p_s_pa,
            "coupling.k_n_m" => &mut self.coupling.k_n_m,
            "coupling.b_n_s_m" => &mut self.coupling.b_n_s_m,
            _ => return None,
        })
    }

    /// Applies `name *= factor` (`tested.cylinder.a_p_m2`, `disturbance.valve.k_sv_m_per_v`,
    /// `valve.k_d` for both sides, `fluid.p_s_pa`, …); unknown names are an error naming the
    /// allowed ones, and the scaled plant must still be valid.
    pub fn scale(&mut self, name: &str, factor: f64) -> Result<(), OverrideError> {
        let unknown = || OverrideError::Unknown {
            name: name.to_string(),
        };
        if name == NOISE_FIELD {
            let sn = &mut self.sensors;
            for sigma in [
                &mut sn.force_sigma_n,
                &mut sn.position_sigma_m,
                &mut sn.speed_sigma_m_s,
                &mut sn.pressure_sigma_pa,
            ] {
                *sigma *= factor;
            }
        } else if let Some(f) = self.bench_field_mut(name) {
            *f *= factor;
        } else if let Some(rest) = name.strip_prefix("tested.") {
            *self.tested.field_mut(rest).ok_or_else(unknown)? *= factor;
        } else if let Some(rest) = name.strip_prefix("disturbance.") {
            *self.disturbance.field_mut(rest).ok_or_else(unknown)? *= factor;
        } else {
            *self.tested.field_mut(name).ok_or_else(unknown)? *= factor;
            *self.disturbance.field_mut(name).ok_or_else(unknown)? *= factor;
        }
        self.validate().map_err(|e| OverrideError::Invalid {
            name: name.to_string(),
            factor,
            errors: e
                .iter()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join("; "),
        })
    }

    /// Validates every value: finite and inside a physically plausible range, cross-field
    /// rules (return below supply, mid-stroke inside the stroke). Errors name their field.
    pub fn validate(&self) -> Result<(), Vec<FieldError>> {
        self.validate_sides(self.disturbance != self.tested)
    }

    /// `validate`, the disturbance side checked when `disturbance_side` (a side the file
    /// left out is the tested one's copy: its errors would only repeat the tested side's; a
    /// side the file writes is checked even when it equals the tested one).
    fn validate_sides(&self, disturbance_side: bool) -> Result<(), Vec<FieldError>> {
        let mut c = Checker::default();
        self.tested.check(&"tested".into(), &mut c);
        if disturbance_side {
            self.disturbance.check(&"disturbance".into(), &mut c);
        }
        let fl = &self.fluid;
        c.positive("fluid.p_s_pa", fl.p_s_pa, 1e9);
        c.range("fluid.p_0_pa", fl.p_0_pa, 0.0, 1e9);
        c.rule("fluid.p_0_pa", fl.p_0_pa < fl.p_s_pa, || {
            format!(
                "{} Pa must be below fluid.p_s_pa ({} Pa)",
                fl.p_0_pa, fl.p_s_pa
            )
        });
        c.positive("fluid.beta_e_pa", fl.beta_e_pa, 1e11);
        c.range("fluid.p_floor_pa", fl.p_floor_pa, 0.0, fl.p_0_pa.max(0.0));
        c.range("fluid.oil_temp_c", fl.oil_temp_c, -50.0, 200.0);
        c.positive("coupling.k_n_m", self.coupling.k_n_m, 1e12);
        c.range("coupling.b_n_s_m", self.coupling.b_n_s_m, 0.0, 1e9);
        let sn = &self.sensors;
        c.range("sensors.force_sigma_n", sn.force_sigma_n, 0.0, 1e4);
        c.range(
            "sensors.force_zero_offset_n",
            sn.force_zero_offset_n,
            -1e4,
            1e4,
        );
        c.range("sensors.position_sigma_m", sn.position_sigma_m, 0.0, 1e-2);
        c.range("sensors.speed_sigma_m_s", sn.speed_sigma_m_s, 0.0, 10.0);
        c.range("sensors.pressure_sigma_pa", sn.pressure_sigma_pa, 0.0, 1e7);
        c.range("sensors.anti_alias_tau_s", sn.anti_alias_tau_s, 0.0, 1.0);
        // The accuracy bound; the stability bound is the plant's own (`stable_step_s`).
        c.range(
            "integrator.max_step_s",
            self.integrator.max_step_s,
            1e-7,
            1e-3,
        );
        c.finish(())
    }

    /// `validate`, and the integrator against the loop period: at most `MAX_SUBSTEPS` RK4
    /// steps per period, so that one cycle's plant step is bounded.
    pub fn validate_for_period(&self, period_s: f64) -> Result<(), Vec<FieldError>> {
        self.validate_for_period_sides(period_s, self.disturbance != self.tested)
    }

    fn validate_for_period_sides(
        &self,
        period_s: f64,
        disturbance_side: bool,
    ) -> Result<(), Vec<FieldError>> {
        self.validate_sides(disturbance_side)?;
        let n = self.substeps_unclamped(period_s);
        if n > f64::from(MAX_SUBSTEPS) {
            let stable_s = self.stable_step_s();
            let why = if stable_s < self.integrator.max_step_s {
                format!(
                    "this plant's stiffest motion (friction smoothing over the piston mass, or the coupling mode) allows RK4 steps of at most {stable_s:.3e} s"
                )
            } else {
                format!("integrator.max_step_s is {} s", self.integrator.max_step_s)
            };
            return Err(vec![FieldError::new(
                "integrator.max_step_s",
                format!(
                    "{why}: {n:.0} steps per {period_s} s loop period; at most {MAX_SUBSTEPS} are allowed"
                ),
            )]);
        }
        Ok(())
    }

    /// Parses and validates `text` (read from `file`) for a loop of `period_s`.
    pub fn parse(text: &str, file: &Path, period_s: f64) -> Result<Self, ConfigErrors> {
        let written =
            toml::de::DeTable::parse(text).is_ok_and(|t| t.get_ref().contains_key("disturbance"));
        located::from_toml_checked(file, text, Some(DEFAULT_PLANT_TOML), |p: PlantParams| {
            let both = written || p.disturbance != p.tested;
            p.validate_for_period_sides(period_s, both).map(|()| p)
        })
    }

    /// Reads, parses and validates `file` for a loop of `period_s`.
    pub fn load(file: &Path, period_s: f64) -> Result<Self, ConfigErrors> {
        let text = located::read_text(file)?;
        Self::parse(&text, file, period_s)
    }
}

/// Most RK4 steps in one control period.
pub const MAX_SUBSTEPS: u32 = 1000;
/// RK4's stability interval on the negative real axis is −2.785; the step keeps to −2.5.
const RK4_REAL_BOUND: f64 = 2.5;
/// RK4's stability interval on the imaginary axis is ±2.83; the step keeps to ±2.0.
const RK4_IMAG_BOUND: f64 = 2.0;
/// The largest slope of the Stribeck bump e^{−(v/v_s)²} times v_s: √(2/e).
const STRIBECK_MAX_SLOPE: f64 = 0.857_763_884_960_706_8;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_follows_the_stiffest_motion() {
        // friction slope at rest (60 N / 2 mm/s + 200 + 2 x 1000) over 1 kg: 3.22e4 1/s, so
        // 2.5 / 3.22e4 = 77.6 us, 13 steps per 1 ms; four times the mass: the 100 us cap
        let mut p = PlantParams::default();
        assert!((p.stable_step_s() - 2.5 / 32_200.0).abs() < 1e-9);
        assert_eq!(p.substeps(1e-3), 13);
        for side in [&mut p.tested, &mut p.disturbance] {
            side.cylinder.mass_kg = 4.0;
        }
        assert_eq!(p.substeps(1e-3), 10);
        // a friction sign smoothed over 1 um/s would need 24 000 steps: refused with why
        for side in [&mut p.tested, &mut p.disturbance] {
            side.friction.smoothing_m_s = 1e-6;
        }
        let e = p.validate_for_period(1e-3).unwrap_err();
        assert!(
            e[0].message.contains("stiffest motion"),
            "{:?}",
            e[0].message
        );
    }

    #[test]
    fn shipped_plant_toml_has_table_1_values_on_both_sides() {
        let p = PlantParams::default();
        p.validate().unwrap();
        for s in [p.tested, p.disturbance] {
            assert_eq!(s.valve.omega_rad_s, 628.0);
            assert_eq!(s.valve.zeta, 0.77);
            assert_eq!(s.valve.k_sv_m_per_v, 4.5e-4);
            assert_eq!(s.cylinder.a_p_m2, 3.368e-4);
            assert_eq!(s.valve.k_d, 1.248e-4);
        }
        assert_eq!(p.tested, p.disturbance, "the shipped sides are identical");
        assert_eq!(p.fluid.p_s_pa, 1e7);
        assert_eq!(p.fluid.beta_e_pa, 8e8);
    }

    proptest::proptest! {
        /// The soft input limit is odd, monotonic, linear below the knee and never passes
        /// the asymptote, for any knee the validation accepts.
        #[test]
        fn the_soft_input_limit_is_odd_monotonic_and_bounded(
            knee in 0.1f64..=1.0, u in -5.0f64..5.0, du in 0.0f64..0.5,
        ) {
            let mut v = PlantParams::default().tested.valve;
            v.saturation_knee = knee;
            let y = v.limited_input_v(u);
            proptest::prop_assert!(y.abs() <= v.u_sat_v);
            proptest::prop_assert_eq!(v.limited_input_v(-u), -y);
            proptest::prop_assert!(v.limited_input_v(u + du) >= y);
            if u.abs() <= knee * v.u_sat_v {
                proptest::prop_assert_eq!(y, u);
            }
        }
    }

    #[test]
    fn a_hard_knee_is_the_old_clamp() {
        let mut v = PlantParams::default().tested.valve;
        v.saturation_knee = 1.0;
        assert_eq!(v.limited_input_v(2.0), v.u_sat_v);
        assert_eq!(v.limited_input_v(-2.0), -v.u_sat_v);
        assert_eq!(v.limited_input_v(0.1), 0.1);
    }

    #[test]
    fn a_missing_disturbance_side_is_a_copy_of_the_tested_one() {
        let i = DEFAULT_PLANT_TOML
            .find("[disturbance.valve]")
            .expect("a disturbance side");
        let j = DEFAULT_PLANT_TOML.find("[fluid]").unwrap();
        let text = format!("{}{}", &DEFAULT_PLANT_TOML[..i], &DEFAULT_PLANT_TOML[j..]);
        let p: PlantParams = toml::from_str(&text).unwrap();
        assert_eq!(p.disturbance, p.tested);
    }

    #[test]
    fn overrides_scale_a_side_or_both_and_refuse_unknown_names() {
        let mut p = PlantParams::default();
        p.scale("fluid.beta_e_pa", 1.2).unwrap();
        assert!((p.fluid.beta_e_pa - 9.6e8).abs() < 1.0);
        p.scale("disturbance.cylinder.a_p_m2", 0.8).unwrap();
        assert!((p.disturbance.cylinder.a_p_m2 - 0.8 * 3.368e-4).abs() < 1e-12);
        assert_eq!(p.tested.cylinder.a_p_m2, 3.368e-4);
        p.scale("valve.k_d", 1.1).unwrap();
        assert!(p.tested.valve.k_d > 1.248e-4 && p.disturbance.valve.k_d > 1.248e-4);
        let e = p.scale("fluid.viscosity", 1.2).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("unknown plant parameter `fluid.viscosity`")
        );
        assert!(p.scale("tested.valve.color", 1.0).is_err());
        // a noise level scales the four sensors' σ of plant.toml together
        let mut n = PlantParams::default();
        n.scale("sensors.noise", 4.0).unwrap();
        let sn = n.sensors;
        assert_eq!(
            [
                sn.force_sigma_n,
                sn.position_sigma_m,
                sn.speed_sigma_m_s,
                sn.pressure_sigma_pa
            ],
            [8.0, 8.0e-6, 4.0e-4, 2.0e4]
        );
        assert!(n.scale("tested.sensors.noise", 2.0).is_err());
    }
}
