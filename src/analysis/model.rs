//! The linearised bench: Z_sf = e / X_L of the force loop, its natural part Z_sf¹ (paper
//! Eq. 2) and its closed-loop part Z_sf² (Eq. 5), 1/Z_sf = 1/Z_sf¹ + 1/Z_sf² (Eq. 7), with each
//! compensator. Pure: a function of the plant parameters, the bench configuration, the mode
//! and the frequency.
//!
//! - The plant is the emulator's own right-hand side (`vcan_sim::plant::rhs`, paper mode: X_L
//!   imposed), linearised by central differences at rest (centred rods and spool, equal
//!   chamber pressures, zero load). Coulomb and static friction are left out (their slope at
//!   rest is that of the tanh smoothing, not a physical damping); viscous friction stays. So
//!   the model is the small-signal bench without stick-slip: it differs from a measurement
//!   where the tested rod's friction matters (low amplitudes, velocity reversals).
//! - The controller is the discrete one at z = e^{jωTs}: the PID with its filtered derivative
//!   on the measurement, Gcf1's Butterworth and difference (from the filter's own poles and
//!   zeros), the command applied one cycle after its sample and held for a cycle (SYNC
//!   semantics: z⁻¹ and the zero-order hold).
//! - Gcf2 and Gcf3 adapt; the model holds them at their upper bounds (K_ad = K_max, gains
//!   β·K0): the most compliance they can remove. `cross_ff` and `own_motion_ff` have no model.

use nalgebra::{Complex, SMatrix, SVector};

use vcan_sim::PlantParams;
use vcan_sim::plant::{self, Inputs, State};

use crate::analysis::response::ModelPoint;
use crate::rt::control::Mode;
use bench_config::{BenchConfig, PlantConstants};

type Cx = Complex<f64>;

/// The tested side linearised: ds/dt = A s + B_u u + B_x x_D + B_v v_D, F = C s + K x_D + Bp v_D.
#[derive(Debug, Clone)]
pub struct Linear {
    a: SMatrix<f64, 6, 6>,
    b_u: SVector<f64, 6>,
    b_x: SVector<f64, 6>,
    b_v: SVector<f64, 6>,
    k_n_m: f64,
    b_n_s_m: f64,
}

/// Perturbation steps per state: position, velocity, pressures, spool, spool speed.
const STEPS: [f64; 6] = [1e-8, 1e-6, 1e2, 1e2, 1e-9, 1e-6];

const _: () = assert!(plant::T == 0, "state_jacobian starts at the tested block");

/// The inputs at rest: both valves centred, the nominal supply, the imposed rod still.
fn rest_inputs(p: &PlantParams) -> Inputs {
    Inputs {
        u_t_v: 0.0,
        u_d_v: 0.0,
        p_s_pa: p.fluid.p_s_pa,
        x_d_imposed_m: 0.0,
        v_d_imposed_m_s: 0.0,
    }
}

/// ∂f/∂s at (s0, i0) by central differences over the first N states (`STEPS` per state,
/// repeating per cylinder block; the tested block is the first).
fn state_jacobian<const N: usize>(
    f: &impl Fn(&State, &Inputs) -> SVector<f64, N>,
    s0: &State,
    i0: &Inputs,
) -> SMatrix<f64, N, N> {
    let mut a = SMatrix::<f64, N, N>::zeros();
    for j in 0..N {
        let h = STEPS[j % STEPS.len()];
        let (mut up, mut dn) = (*s0, *s0);
        up[j] += h;
        dn[j] -= h;
        a.set_column(j, &((f(&up, i0) - f(&dn, i0)) / (2.0 * h)));
    }
    a
}

/// ∂f/∂(an input) at (s0, i0) by a central difference of `h`, `g` moving that input.
fn input_derivative<const N: usize>(
    f: &impl Fn(&State, &Inputs) -> SVector<f64, N>,
    s0: &State,
    i0: &Inputs,
    g: &dyn Fn(&mut Inputs, f64),
    h: f64,
) -> SVector<f64, N> {
    let (mut up, mut dn) = (*i0, *i0);
    g(&mut up, h);
    g(&mut dn, -h);
    (f(s0, &up) - f(s0, &dn)) / (2.0 * h)
}

/// Linearises the tested side of `p` at rest.
pub fn linearise(p: &PlantParams) -> Linear {
    let mut p = *p;
    p.paper_mode = true;
    p.tested.friction.coulomb_n = 0.0;
    p.tested.friction.static_n = 0.0;
    let (s0, i0) = (plant::initial_state(&p), rest_inputs(&p));
    let tested = |s: &State, i: &Inputs| -> SVector<f64, 6> {
        plant::rhs(s, i, &p).fixed_rows::<6>(plant::T).into_owned()
    };
    let input = |g: &dyn Fn(&mut Inputs, f64), h: f64| input_derivative(&tested, &s0, &i0, g, h);
    Linear {
        a: state_jacobian(&tested, &s0, &i0),
        b_u: input(&|i, h| i.u_t_v += h, 1e-4),
        b_x: input(&|i, h| i.x_d_imposed_m += h, 1e-8),
        b_v: input(&|i, h| i.v_d_imposed_m_s += h, 1e-6),
        k_n_m: p.coupling.k_n_m,
        b_n_s_m: p.coupling.b_n_s_m,
    }
}

impl Linear {
    /// (F/u_T, F/X_L) at s = jω: the valve path and the natural path (X_L = −x_D).
    pub fn paths(&self, omega_rad_s: f64) -> Option<(Cx, Cx)> {
        let jw = Cx::new(0.0, omega_rad_s);
        let m = SMatrix::<Cx, 6, 6>::identity() * jw - self.a.map(Cx::from);
        let lu = m.lu();
        let c = |s: &SVector<Cx, 6>| s[plant::X] * self.k_n_m + s[plant::V] * self.b_n_s_m;
        let su = lu.solve(&self.b_u.map(Cx::from))?;
        let sx = lu.solve(&(self.b_x.map(Cx::from) + self.b_v.map(Cx::from) * jw))?;
        let f_u = c(&su);
        // x_D = −X_L, v_D = −jω X_L
        let f_x = -(c(&sx) + self.k_n_m + jw * self.b_n_s_m);
        Some((f_u, f_x))
    }
}

/// The whole bench linearised at rest for the loop's stability (both cylinders, the
/// disturbance rod held by its own position loop, not imposed): ds/dt = A s + B_t u_T +
/// B_d u_D over both sides' 12 states, the force F = k(x_T + x_D) + b(v_T + v_D).
#[derive(Debug, Clone)]
pub struct BenchLinear {
    a: SMatrix<f64, 12, 12>,
    b_t: SVector<f64, 12>,
    b_d: SVector<f64, 12>,
    k_n_m: f64,
    b_n_s_m: f64,
}

/// Linearises both sides of `p` at rest (friction without its Coulomb and static parts, as
/// `linearise`).
pub fn linearise_bench(p: &PlantParams) -> BenchLinear {
    let mut p = *p;
    p.paper_mode = false;
    for side in [&mut p.tested, &mut p.disturbance] {
        side.friction.coulomb_n = 0.0;
        side.friction.static_n = 0.0;
    }
    let (s0, i0) = (plant::initial_state(&p), rest_inputs(&p));
    let f = |s: &State, i: &Inputs| -> SVector<f64, 12> { plant::rhs(s, i, &p) };
    let input = |g: &dyn Fn(&mut Inputs, f64), h: f64| input_derivative(&f, &s0, &i0, g, h);
    BenchLinear {
        a: state_jacobian(&f, &s0, &i0),
        b_t: input(&|i, h| i.u_t_v += h, 1e-4),
        b_d: input(&|i, h| i.u_d_v += h, 1e-4),
        k_n_m: p.coupling.k_n_m,
        b_n_s_m: p.coupling.b_n_s_m,
    }
}

impl BenchLinear {
    /// (F/u_T, F/u_D, x_D/u_T, x_D/u_D) at s = jω.
    fn paths(&self, omega_rad_s: f64) -> Option<[Cx; 4]> {
        let jw = Cx::new(0.0, omega_rad_s);
        let m = SMatrix::<Cx, 12, 12>::identity() * jw - self.a.map(Cx::from);
        let lu = m.lu();
        let st = lu.solve(&self.b_t.map(Cx::from))?;
        let sd = lu.solve(&self.b_d.map(Cx::from))?;
        let force = |s: &SVector<Cx, 12>| {
            (s[plant::T + plant::X] + s[plant::D + plant::X]) * self.k_n_m
                + (s[plant::T + plant::V] + s[plant::D + plant::V]) * self.b_n_s_m
        };
        let x_d = |s: &SVector<Cx, 12>| s[plant::D + plant::X];
        Some([force(&st), force(&sd), x_d(&st), x_d(&sd)])
    }
}

/// e^{jφ} with libm's cos and sin (the same bits on every CPU, as the rest of the core).
fn unit(phi: f64) -> Cx {
    Cx::new(libm::cos(phi), libm::sin(phi))
}

/// Gcf1 at rest: the loop's Butterworth (its poles and zeros), the difference and the flow
/// gain at zero load.
#[derive(Debug, Clone)]
struct Feedforward {
    /// The Butterworth's zeros, poles and gain.
    zeros: Vec<Cx>,
    poles: Vec<Cx>,
    k: f64,
    /// The acceleration term's weight 2ζ/ω (0 without Eq. 9's second-order term).
    second_order_s: f64,
    /// A_p / (K_sv·K_q̂) at p̂_L = 0.
    v_per_m_s: f64,
}

/// The discrete controller of one mode, designed once per run: the PID on −F (V/N), times
/// Gcf3's and Gcf2's bounds when they adapt, and Gcf1 on the measured X_L (V/m).
#[derive(Debug, Clone)]
pub struct Controller {
    ts: f64,
    kp: f64,
    ki: f64,
    kd: f64,
    alpha: f64,
    /// K_F·β·(1 + K_ad/(2(p_s − p_0))): the sensor gain and the adaptive parts' bounds.
    gain: f64,
    ff: Option<Feedforward>,
}

impl Controller {
    /// `mode`'s controller on `bench`, the compensators using the constants `k`; none for a
    /// mode without a model (or a filter the design refuses).
    pub fn new(bench: &BenchConfig, k: &PlantConstants, mode: Mode) -> Option<Self> {
        let ts = bench.period_s();
        let fl = bench.force_loop();
        let (adapt, ff) = match mode {
            Mode::None => (false, false),
            Mode::Gcf1 => (false, true),
            Mode::Gcf2Gcf3 => (true, false),
            Mode::Compound => (true, true),
            _ => return None,
        };
        let (beta, k_ad) = if adapt {
            (bench.gcf3().max_gain_ratio, bench.gcf2().k_adapt_max_pa)
        } else {
            (1.0, 0.0)
        };
        let ff = if ff {
            let g = bench.gcf1();
            // the same design as the loop's filter (`gcf1::butterworth`), as poles and zeros
            let zpk = iir_filters::filter_design::butter(
                g.filter_order,
                iir_filters::filter_design::FilterType::LowPass(g.cutoff_hz),
                1.0 / ts,
            )
            .ok()?;
            let flow = crate::rt::control::flow_gain(k, k.p_s_pa, 0.0, 1.0, g.flow_constant);
            Some(Feedforward {
                zeros: zpk.z.iter().map(|c| Cx::new(c.re, c.im)).collect(),
                poles: zpk.p.iter().map(|c| Cx::new(c.re, c.im)).collect(),
                k: zpk.k,
                second_order_s: if g.second_order {
                    2.0 * k.zeta / k.omega_rad_s
                } else {
                    0.0
                },
                v_per_m_s: k.a_p_m2 / flow,
            })
        } else {
            None
        };
        Some(Self {
            ts,
            kp: fl.kp,
            ki: fl.ki,
            kd: fl.kd,
            alpha: ts / (fl.derivative_filter_s + ts),
            // Gcf2 at rest: U_cf2 = K_ad·U_PID / (2(p_s − p_0))
            gain: fl.k_f_v_per_n * beta * (1.0 + k_ad / (2.0 * (k.p_s_pa - k.p_0_pa))),
            ff,
        })
    }

    /// (PID on −F, Gcf1 on X_L) at z = e^{jωTs}.
    fn at(&self, omega_rad_s: f64) -> (Cx, Cx) {
        let one = Cx::new(1.0, 0.0);
        let z = unit(omega_rad_s * self.ts);
        let zi = z.inv();
        let diff = (one - zi) / self.ts;
        let deriv = diff * self.alpha / (one - zi * (1.0 - self.alpha));
        let integ = Cx::new(self.ts, 0.0) / (one - zi);
        let pid = (Cx::from(self.kp) + integ * self.ki + deriv * self.kd) * self.gain;
        let gff = self.ff.as_ref().map_or(Cx::new(0.0, 0.0), |f| {
            let bw = f.zeros.iter().fold(Cx::from(f.k), |acc, zz| acc * (z - zz))
                / f.poles.iter().fold(one, |acc, pp| acc * (z - pp));
            bw * (diff + diff * diff * f.second_order_s) * f.v_per_m_s
        });
        (pid, gff)
    }
}

/// |c| and arg c with libm.
fn polar(c: Cx) -> (f64, f64) {
    (libm::hypot(c.re, c.im), libm::atan2(c.im, c.re))
}

/// Z_sf of the linearised bench with controller `ctl` at `f_hz`.
pub fn compliance(lin: &Linear, ctl: &Controller, f_hz: f64) -> Option<ModelPoint> {
    let w = std::f64::consts::TAU * f_hz;
    let (f_u, f_x) = lin.paths(w)?;
    let (pid, gff) = ctl.at(w);
    // applied one cycle after the sample, held for one cycle
    let wt = w * ctl.ts;
    let delay = unit(-wt);
    let zoh = (Cx::new(1.0, 0.0) - delay) / Cx::new(0.0, wt);
    let hold = delay * zoh;
    let loop_gain = f_u * hold * pid;
    // F = f_x·X_L + f_u·hold·u, u = −pid·F + gff·X_L; the error e = −F (F_r = 0)
    let z = -(f_x + f_u * hold * gff) / (Cx::new(1.0, 0.0) + loop_gain);
    let z1 = -f_x;
    let z2 = (z.inv() - z1.inv()).inv();
    let ((mag, phase), (m1, _), (m2, _)) = (polar(z), polar(z1), polar(z2));
    let point = ModelPoint {
        magnitude_n_per_mm: mag * 1e-3,
        phase_deg: phase.to_degrees(),
        natural_n_per_mm: m1 * 1e-3,
        closed_loop_n_per_mm: m2 * 1e-3,
    };
    point.magnitude_n_per_mm.is_finite().then_some(point)
}

/// When a command acts, in loop periods after the sample it was computed from: 1 is CANopen's
/// synchronous semantics (the RPDO computed from SYNC k's samples acts from SYNC k+1); less
/// is a command sent in the same cycle right after the computation to a valve that applies it
/// at once (event-driven RPDOs), 0 the limit of no transport at all.
pub const SYNC_DELAY_PERIODS: f64 = 1.0;

/// The loop gain L(jω) of the force loop opened at the tested valve's command, at `f_hz`:
/// the whole bench `lin` with the disturbance rod held by its P position loop of
/// `kp_d_v_per_m` (both commands applied `delay_periods` after their sample and held for a
/// period), times the force PID `ctl` on −F.
pub fn loop_gain(
    lin: &BenchLinear,
    ctl: &Controller,
    kp_d_v_per_m: f64,
    delay_periods: f64,
    f_hz: f64,
) -> Option<Cx> {
    let w = std::f64::consts::TAU * f_hz;
    let [f_t, f_d, x_t, x_d] = lin.paths(w)?;
    let (pid, _) = ctl.at(w);
    let wt = w * ctl.ts;
    let period = unit(-wt);
    let hold = unit(-wt * delay_periods) * (Cx::new(1.0, 0.0) - period) / Cx::new(0.0, wt);
    // u_D = −kp_d·x_D (held): x_D = x_t·H·u_T / (1 + x_d·H·kp_d)
    let c_d = hold * kp_d_v_per_m;
    let f_per_u = hold * (f_t - f_d * c_d * x_t / (Cx::new(1.0, 0.0) + x_d * c_d));
    Some(f_per_u * pid)
}

/// The model's gain margin: where the phase of L, unwrapped from 1 Hz up, first crosses
/// −180°, the factor 1/|L| there and that frequency.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ModelMargin {
    pub gain_margin: f64,
    pub phase_crossover_hz: f64,
}

/// Frequencies the model's margin is searched over: 1 Hz up to 0.45 of the loop rate, in
/// 0.5 % steps.
pub fn model_margin(
    lin: &BenchLinear,
    ctl: &Controller,
    kp_d_v_per_m: f64,
    delay_periods: f64,
) -> Option<ModelMargin> {
    let top = 0.45 / ctl.ts;
    let mut f = 1.0;
    let mut prev: Option<(f64, f64, f64)> = None;
    while f < top {
        let l = loop_gain(lin, ctl, kp_d_v_per_m, delay_periods, f)?;
        let (mag, mut ph) = polar(l);
        ph = ph.to_degrees();
        if let Some((pf, pmag, pph)) = prev {
            while ph - pph > 180.0 {
                ph -= 360.0;
            }
            while ph - pph < -180.0 {
                ph += 360.0;
            }
            if pph > -180.0 && ph <= -180.0 {
                let t = (pph + 180.0) / (pph - ph);
                let lm = pmag.ln() + (mag.ln() - pmag.ln()) * t;
                let lf = pf.ln() + (f.ln() - pf.ln()) * t;
                return Some(ModelMargin {
                    gain_margin: (-lm).exp(),
                    phase_crossover_hz: lf.exp(),
                });
            }
        }
        prev = Some((f, mag, ph));
        f *= 1.005;
    }
    None
}

/// Attaches the model to a finished run's estimates: its plant (with the run's factors),
/// the bench, its compensators' constants and mode. Only a run about zero load (a constant
/// set-point of 0 N) has one: the linearisation is at rest.
pub fn attach(
    plant: &PlantParams,
    bench: &BenchConfig,
    k: &PlantConstants,
    mode: Mode,
    zero_load: bool,
    compliance_at: Option<&mut crate::analysis::metrics::Compliance>,
    broadband: Option<&mut crate::analysis::response::Broadband>,
) {
    if !zero_load {
        return;
    }
    let Some(ctl) = Controller::new(bench, k, mode) else {
        return;
    };
    let lin = linearise(plant);
    if let Some(c) = compliance_at {
        c.model = compliance(&lin, &ctl, c.frequency_hz);
    }
    if let Some(b) = broadband {
        for p in &mut b.points {
            p.model = compliance(&lin, &ctl, p.frequency_hz);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (Linear, BenchConfig, PlantParams) {
        let p = PlantParams::default();
        (linearise(&p), BenchConfig::shipped(), p)
    }

    /// Between the leakage corner and the hydraulic mode, the valve held still leaves the
    /// oil columns in series with the coupling: Z_sf¹ is that stiffness, phase 0. Far below
    /// the corner the internal leakage (C_ip) relieves the load pressure: Z_sf¹ → 0 ∝ f with
    /// phase +90° (the paper's Eq. 2 with C_ep = 0 has no constant term in its numerator).
    #[test]
    fn the_natural_compliance_is_the_series_stiffness_between_leakage_and_resonance() {
        let (lin, _, p) = setup();
        let cy = &p.tested.cylinder;
        let v = cy.v_g1_m3 + cy.a_p_m2 * cy.l0_m;
        let k_h = p.fluid.beta_e_pa * cy.a_p_m2 * cy.a_p_m2 * 2.0 / v;
        let k = p.coupling.k_n_m;
        let series = k * k_h / (k + k_h);
        let z1 = |f: f64| -lin.paths(std::f64::consts::TAU * f).unwrap().1;
        let mid = z1(50.0);
        assert!(
            (mid.norm() / series - 1.0).abs() < 0.02,
            "{} vs {series}",
            mid.norm()
        );
        // X_L up (the disturbance rod retracts) unloads the sensor: F falls, e = −F rises
        assert!(mid.arg().abs() < 0.2, "{}", mid.arg());
        let (lo, lo2) = (z1(0.01), z1(0.02));
        assert!((lo2.norm() / lo.norm() - 2.0).abs() < 0.02);
        assert!(
            (lo.arg().to_degrees() - 90.0).abs() < 2.0,
            "{}",
            lo.arg().to_degrees()
        );
    }

    fn margin_of(name: &str, factor: f64) -> ModelMargin {
        let bench = BenchConfig::shipped();
        let ctl = Controller::new(&bench, bench.plant_constants(), Mode::None).unwrap();
        let mut p = PlantParams::default();
        p.scale(name, factor).unwrap();
        let kp_d = bench.disturbance_loop().kp_v_per_m;
        model_margin(&linearise_bench(&p), &ctl, kp_d, SYNC_DELAY_PERIODS).unwrap()
    }

    /// The loop gain is linear in the valve's spool gain: the margin scales by exactly its
    /// inverse; it grows with the supply's drop as √(p_s − p_0) (the orifice law) shrinks
    /// it; a stiffer coupling lowers it. The crossover sits near 72 Hz, where the
    /// emulator's limit cycles ring.
    #[test]
    fn the_models_margin_follows_the_valve_gain_supply_and_stiffness() {
        let nominal = margin_of("coupling.k_n_m", 1.0);
        assert!(
            (70.0..75.0).contains(&nominal.phase_crossover_hz),
            "{nominal:?}"
        );
        for f in [0.8, 1.2] {
            let m = margin_of("tested.valve.k_sv_m_per_v", f);
            assert!(
                (m.gain_margin * f / nominal.gain_margin - 1.0).abs() < 1e-3,
                "{m:?}"
            );
        }
        let m = margin_of("fluid.p_s_pa", 1.2);
        let orifice = ((1.2e7f64 - 5e5) / (1e7 - 5e5)).sqrt();
        assert!(
            (m.gain_margin * orifice / nominal.gain_margin - 1.0).abs() < 0.01,
            "{m:?}"
        );
        let (soft, stiff) = (
            margin_of("coupling.k_n_m", 0.5),
            margin_of("coupling.k_n_m", 2.0),
        );
        assert!(soft.gain_margin > nominal.gain_margin && nominal.gain_margin > stiff.gain_margin);
    }

    /// The closed loop turns the stiffness into a velocity compliance at low frequency
    /// (P control of an integrating valve): |Z| ∝ f, phase +90°; Gcf1 lowers it.
    #[test]
    fn the_closed_loop_compliance_grows_with_frequency_and_gcf1_lowers_it() {
        let (lin, bench, _) = setup();
        let a = compliance(
            &lin,
            &Controller::new(&bench, bench.plant_constants(), Mode::None).unwrap(),
            0.25,
        )
        .unwrap();
        let b = compliance(
            &lin,
            &Controller::new(&bench, bench.plant_constants(), Mode::None).unwrap(),
            0.5,
        )
        .unwrap();
        assert!((b.magnitude_n_per_mm / a.magnitude_n_per_mm - 2.0).abs() < 0.05);
        assert!((b.phase_deg - 90.0).abs() < 5.0, "{}", b.phase_deg);
        let g = compliance(
            &lin,
            &Controller::new(&bench, bench.plant_constants(), Mode::Gcf1).unwrap(),
            0.5,
        )
        .unwrap();
        assert!(
            g.magnitude_n_per_mm < 0.6 * b.magnitude_n_per_mm,
            "{g:?} vs {b:?}"
        );
        // the closed-loop part dominates the series (Eq. 7): Z_sf ≈ Z_sf² ≪ Z_sf¹
        assert!(b.closed_loop_n_per_mm < 0.05 * b.natural_n_per_mm, "{b:?}");
        assert!(Controller::new(&bench, bench.plant_constants(), Mode::CrossFf).is_none());
    }
}
