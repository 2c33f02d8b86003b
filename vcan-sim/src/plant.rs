//! The two-cylinder HIVC bench as a pure nonlinear ODE (model notes §2) and its fixed-step
//! RK4 integrator. No I/O, no clock: `rhs` is a function of state, inputs and parameters.

use nalgebra::SVector;

use crate::fastexp;
use crate::params::{CylinderParams, FluidParams, FrictionParams, PlantParams, SideParams};

/// 12 states: per cylinder [x, v, p1, p2, xv, w]; tested cylinder first.
pub type State = SVector<f64, 12>;

/// Offsets of the tested and disturbance cylinder in the state vector.
pub const T: usize = 0;
pub const D: usize = 6;
/// Offsets inside one cylinder's block.
pub const X: usize = 0;
pub const V: usize = 1;
pub const P1: usize = 2;
pub const P2: usize = 3;
pub const XV: usize = 4;
pub const W: usize = 5;

/// Inputs held over one integration step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Valve input voltages (before the valve's own saturation).
    pub u_t_v: f64,
    pub u_d_v: f64,
    /// Supply pressure actually available (a fault can drop it).
    pub p_s_pa: f64,
    /// Paper mode only: the imposed disturbance rod position and velocity.
    pub x_d_imposed_m: f64,
    pub v_d_imposed_m_s: f64,
}

/// The initial state: centred rods and spools, chamber pressures at (p_s + p_0)/2.
pub fn initial_state(p: &PlantParams) -> State {
    let mid = 0.5 * (p.fluid.p_s_pa + p.fluid.p_0_pa);
    let mut s = State::zeros();
    for c in [T, D] {
        s[c + P1] = mid;
        s[c + P2] = mid;
    }
    s
}

/// Signed, smoothed square root: φ(Δ) = Δ / (Δ² + δ²)^¼.
#[inline]
fn phi(dp: f64, delta: f64) -> f64 {
    dp / (dp * dp + delta * delta).sqrt().sqrt()
}

/// The force in the sensor, compression positive.
#[inline]
pub fn coupling_force_n(s: &State, p: &PlantParams) -> f64 {
    p.coupling.k_n_m * (s[T + X] + s[D + X]) + p.coupling.b_n_s_m * (s[T + V] + s[D + V])
}

/// `|x|` beyond which tanh(x) is ±1 in f64 (1 − 2e⁻⁴⁰ rounds to 1).
const TANH_IS_ONE: f64 = 20.0;
/// `x` beyond which exp(−x) is below the smallest subnormal (libm returns 0).
const EXP_NEG_IS_ZERO: f64 = 745.2;

/// tanh from one exponential: tanh|x| = (1 − e^{−2|x|}) / (1 + e^{−2|x|}). Near 0 the
/// difference loses relative precision but not absolute (≈ 1e-16, 6e-15 N of friction).
#[inline]
fn tanh(x: f64) -> f64 {
    let a = x.abs();
    if a >= TANH_IS_ONE {
        return x.signum();
    }
    let e = fastexp::exp(-2.0 * a);
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// Friction force of a piston moving at `v` (opposes motion): Coulomb plus a Stribeck bump,
/// its sign smoothed by tanh over `smoothing_m_s`, plus viscous.
#[inline]
pub fn friction_n(v: f64, f: &FrictionParams) -> f64 {
    friction_with(
        v,
        f,
        &Reciprocals {
            per_mass_1_kg: 1.0,
            per_stribeck_s_m: 1.0 / f.stribeck_m_s,
            per_smoothing_s_m: 1.0 / f.smoothing_m_s,
        },
    )
}

#[inline]
fn friction_with(v: f64, f: &FrictionParams, r: &Reciprocals) -> f64 {
    let stribeck = v * r.per_stribeck_s_m;
    let bump = if stribeck * stribeck > EXP_NEG_IS_ZERO {
        0.0
    } else {
        fastexp::exp(-(stribeck * stribeck))
    };
    (f.coulomb_n + (f.static_n - f.coulomb_n) * bump) * tanh(v * r.per_smoothing_s_m)
        + f.viscous_n_s_m * v
}

/// End-stop contact force at |x| beyond the stroke half.
#[inline]
fn end_stop_n(x: f64, v: f64, c: &CylinderParams) -> f64 {
    let lim = c.l0_m;
    if x > lim {
        -c.end_stop_n_m * (x - lim) - c.end_stop_damping_n_s_m * v.max(0.0)
    } else if x < -lim {
        -c.end_stop_n_m * (x + lim) - c.end_stop_damping_n_s_m * v.min(0.0)
    } else {
        0.0
    }
}

/// The inputs as the equations see them over a held period: each spool's input after its
/// valve's input limit, worked out once per period rather than in every stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    pub spool_in_t_v: f64,
    pub spool_in_d_v: f64,
    pub p_s_pa: f64,
    pub x_d_imposed_m: f64,
    pub v_d_imposed_m_s: f64,
    /// Each side's reciprocals (tested, disturbance): multiplications in the stages instead
    /// of divisions, whose latency was half the cost of a stage.
    pub recip: [Reciprocals; 2],
}

/// Reciprocals of one side's parameters, worked out once per held period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reciprocals {
    pub per_mass_1_kg: f64,
    pub per_stribeck_s_m: f64,
    pub per_smoothing_s_m: f64,
}

impl Reciprocals {
    fn of(side: &SideParams) -> Self {
        Self {
            per_mass_1_kg: 1.0 / side.cylinder.mass_kg,
            per_stribeck_s_m: 1.0 / side.friction.stribeck_m_s,
            per_smoothing_s_m: 1.0 / side.friction.smoothing_m_s,
        }
    }
}

impl Inputs {
    /// The held form of these inputs for the plant `p`.
    pub fn held(&self, p: &PlantParams) -> Held {
        Held {
            spool_in_t_v: p.tested.valve.limited_input_v(self.u_t_v),
            spool_in_d_v: p.disturbance.valve.limited_input_v(self.u_d_v),
            p_s_pa: self.p_s_pa,
            x_d_imposed_m: self.x_d_imposed_m,
            v_d_imposed_m_s: self.v_d_imposed_m_s,
            recip: [Reciprocals::of(&p.tested), Reciprocals::of(&p.disturbance)],
        }
    }
}

/// Orifice flows into chamber 1 and out of chamber 2 of a spool at `xv`: only the metering
/// edges the spool opens carry flow (the closed ones are multiplied by zero in the model).
#[inline]
fn orifice_flows(xv: f64, p1: f64, p2: f64, ps: f64, p0: f64, k_d: f64, d: f64) -> (f64, f64) {
    if xv > 0.0 {
        (k_d * (xv * phi(ps - p1, d)), k_d * (xv * phi(p2 - p0, d)))
    } else if xv < 0.0 {
        let xn = -xv;
        (k_d * -(xn * phi(p1 - p0, d)), k_d * -(xn * phi(ps - p2, d)))
    } else {
        (0.0, 0.0)
    }
}

/// Derivatives of one cylinder's block given the sensor force acting against its rod.
#[inline]
fn cylinder_rhs(
    s: &State,
    c: usize,
    u: f64,
    force_n: f64,
    ps: f64,
    side: (&SideParams, &Reciprocals),
    fl: &FluidParams,
) -> [f64; 6] {
    let (side, recip) = side;
    let (vp, cy) = (&side.valve, &side.cylinder);
    let (x, v, p1, p2, xv, w) = (
        s[c + X],
        s[c + V],
        s[c + P1],
        s[c + P2],
        s[c + XV],
        s[c + W],
    );
    let dw = vp.omega_rad_s * vp.omega_rad_s * (vp.k_sv_m_per_v * u - xv)
        - 2.0 * vp.zeta * vp.omega_rad_s * w;
    let p0 = fl.p_0_pa;
    let (q1, q2) = orifice_flows(xv, p1, p2, ps, p0, vp.k_d, vp.dp_smooth_pa);
    let null = vp.null_leak_m3_s_pa;
    let q1_null = null * ((ps - p1) - (p1 - p0));
    let q2_null = null * ((ps - p2) - (p2 - p0));
    let v1 = (cy.v_g1_m3 + cy.a_p_m2 * (cy.l0_m + x)).max(0.2 * cy.v_g1_m3);
    let v2 = (cy.v_g2_m3 + cy.a_p_m2 * (cy.l0_m - x)).max(0.2 * cy.v_g2_m3);
    let leak = cy.c_ip_m3_s_pa * (p1 - p2);
    // β/V1 and β/V2 from one division
    let beta_per_v1v2 = fl.beta_e_pa / (v1 * v2);
    let mut dp1 = beta_per_v1v2 * v2 * (q1 + q1_null - cy.a_p_m2 * v - leak - cy.c_ep_m3_s_pa * p1);
    let mut dp2 =
        beta_per_v1v2 * v1 * (-q2 + q2_null + cy.a_p_m2 * v + leak - cy.c_ep_m3_s_pa * p2);
    dp1 = guard(p1, dp1, fl.p_floor_pa, ps);
    dp2 = guard(p2, dp2, fl.p_floor_pa, ps);
    let friction = friction_with(v, &side.friction, recip);
    let dv =
        (cy.a_p_m2 * (p1 - p2) - force_n - friction + end_stop_n(x, v, cy)) * recip.per_mass_1_kg;
    [v, dv, dp1, dp2, w, dw]
}

/// Zeroes a pressure derivative that points out of [lo, hi] while on the bound.
#[inline]
fn guard(pr: f64, dp: f64, lo: f64, hi: f64) -> f64 {
    if (pr <= lo && dp < 0.0) || (pr >= hi && dp > 0.0) {
        0.0
    } else {
        dp
    }
}

/// ds/dt with the inputs held.
fn rhs_held(s: &State, inp: &Held, p: &PlantParams) -> State {
    let mut s_eff = *s;
    if p.paper_mode {
        s_eff[D + X] = inp.x_d_imposed_m;
        s_eff[D + V] = inp.v_d_imposed_m_s;
    }
    let f = coupling_force_n(&s_eff, p);
    let ps = inp.p_s_pa;
    let tested = (&p.tested, &inp.recip[0]);
    let t = cylinder_rhs(&s_eff, T, inp.spool_in_t_v, f, ps, tested, &p.fluid);
    let mut out = State::zeros();
    out.fixed_rows_mut::<6>(T).copy_from_slice(&t);
    if !p.paper_mode {
        let dist = (&p.disturbance, &inp.recip[1]);
        let d = cylinder_rhs(&s_eff, D, inp.spool_in_d_v, f, ps, dist, &p.fluid);
        out.fixed_rows_mut::<6>(D).copy_from_slice(&d);
    }
    out
}

/// The right-hand side ds/dt.
pub fn rhs(s: &State, inp: &Inputs, p: &PlantParams) -> State {
    rhs_held(s, &inp.held(p), p)
}

/// Keeps pressures in [floor, p_s] after an integration stage.
#[inline]
fn clip(s: &mut State, p: &PlantParams, ps: f64) {
    for c in [T, D] {
        for k in [P1, P2] {
            s[c + k] = s[c + k].clamp(p.fluid.p_floor_pa, ps);
        }
    }
}

/// Pins an imposed disturbance rod (paper mode) to its input after a step.
#[inline]
fn impose(s: &mut State, inp: &Held, p: &PlantParams) {
    if p.paper_mode {
        s[D + X] = inp.x_d_imposed_m;
        s[D + V] = inp.v_d_imposed_m_s;
    }
}

/// One classic RK4 step of length `h_s`, pressures clipped after every stage. Explicit, so
/// the step must stay inside its stability limit: `PlantParams::substeps` sees to it.
pub fn rk4_step(s: &State, inp: &Held, p: &PlantParams, h_s: f64) -> State {
    let ps = inp.p_s_pa;
    let f = |y: &State| rhs_held(y, inp, p);
    let k1 = f(s);
    let mut s2 = s + k1 * (0.5 * h_s);
    clip(&mut s2, p, ps);
    let k2 = f(&s2);
    let mut s3 = s + k2 * (0.5 * h_s);
    clip(&mut s3, p, ps);
    let k3 = f(&s3);
    let mut s4 = s + k3 * h_s;
    clip(&mut s4, p, ps);
    let k4 = f(&s4);
    let mut out = s + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h_s / 6.0);
    clip(&mut out, p, ps);
    impose(&mut out, inp, p);
    out
}

/// Advances `period_s` in `substeps` RK4 steps with the inputs held (zero-order hold).
pub fn advance(s: &State, inp: &Inputs, p: &PlantParams, period_s: f64, substeps: u32) -> State {
    let h = period_s / substeps as f64;
    let held = inp.held(p);
    let mut x = *s;
    for _ in 0..substeps {
        x = rk4_step(&x, &held, p, h);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> PlantParams {
        PlantParams::default()
    }

    fn idle(p: &PlantParams) -> Inputs {
        Inputs {
            u_t_v: 0.0,
            u_d_v: 0.0,
            p_s_pa: p.fluid.p_s_pa,
            x_d_imposed_m: 0.0,
            v_d_imposed_m_s: 0.0,
        }
    }

    #[test]
    fn centred_spools_without_load_do_not_drift() {
        let p = params();
        let mut s = initial_state(&p);
        for _ in 0..2000 {
            s = advance(&s, &idle(&p), &p, 1e-3, 20);
        }
        assert!(s[T + X].abs() < 1e-9 && s[D + X].abs() < 1e-9, "{s}");
        assert!(coupling_force_n(&s, &p).abs() < 1e-3);
        let mid = 0.5 * (p.fluid.p_s_pa + p.fluid.p_0_pa);
        assert!((s[T + P1] - mid).abs() < 1.0);
    }

    #[test]
    fn closed_valve_after_a_push_settles_pressures_and_stops_the_piston() {
        let p = params();
        let mut s = initial_state(&p);
        let mut inp = idle(&p);
        inp.u_t_v = 0.1;
        for _ in 0..20 {
            s = advance(&s, &inp, &p, 1e-3, 20);
        }
        inp.u_t_v = 0.0;
        for _ in 0..1000 {
            s = advance(&s, &inp, &p, 1e-3, 20);
        }
        let a = s;
        s = advance(&s, &inp, &p, 1e-3, 20);
        // at rest: no velocity, pressures constant, forces balanced on the tested piston
        assert!(s[T + V].abs() < 1e-6, "v = {}", s[T + V]);
        assert!((s[T + P1] - a[T + P1]).abs() < 50.0);
        let f = coupling_force_n(&s, &p);
        let hyd = p.tested.cylinder.a_p_m2 * (s[T + P1] - s[T + P2]);
        assert!(
            (hyd - f).abs() < p.tested.friction.static_n + 1.0,
            "hyd {hyd} vs sensor {f}"
        );
    }

    #[test]
    fn mass_balance_holds_with_the_valve_closed() {
        // With the spool centred and no leakage, oil in chamber 1 only changes by compression:
        // dp1·V1/βe = −Ap·dx, integrated over a motion forced through the coupling.
        let mut p = params();
        for side in [&mut p.tested, &mut p.disturbance] {
            side.cylinder.c_ip_m3_s_pa = 0.0;
            side.valve.null_leak_m3_s_pa = 0.0;
        }
        let mut s = initial_state(&p);
        let mut inp = idle(&p);
        inp.u_d_v = 0.1; // the disturbance cylinder pushes the tested one
        let cy = p.tested.cylinder;
        let v1 = |s: &State| cy.v_g1_m3 + cy.a_p_m2 * (cy.l0_m + s[T + X]);
        // oil mass ~ V·(1 + p/βe) is conserved in a closed chamber (linear compressibility)
        let m0 = v1(&s) * (1.0 + s[T + P1] / p.fluid.beta_e_pa);
        for _ in 0..50 {
            s = advance(&s, &inp, &p, 1e-3, 20);
        }
        let m1 = v1(&s) * (1.0 + s[T + P1] / p.fluid.beta_e_pa);
        assert!(s[T + X].abs() > 1e-7, "the rod moved: {}", s[T + X]);
        assert!(
            ((m1 - m0) / m0).abs() < 1e-4,
            "mass drift {}",
            (m1 - m0) / m0
        );
    }

    #[test]
    fn pressures_stay_between_floor_and_supply() {
        let p = params();
        let mut s = initial_state(&p);
        let mut inp = idle(&p);
        inp.u_t_v = 10.0;
        inp.u_d_v = -10.0;
        for _ in 0..500 {
            s = advance(&s, &inp, &p, 1e-3, 20);
            for c in [T, D] {
                for k in [P1, P2] {
                    assert!(s[c + k] >= p.fluid.p_floor_pa && s[c + k] <= p.fluid.p_s_pa);
                }
            }
        }
    }

    #[test]
    fn paper_mode_imposes_the_disturbance_rod() {
        let mut p = params();
        p.paper_mode = true;
        let mut inp = idle(&p);
        let mut s = initial_state(&p);
        // 1 mm in 10 ms, then held: the tested side is compressed through the sensor
        for k in 1..=20 {
            inp.x_d_imposed_m = 1e-4 * f64::from(k.min(10));
            inp.v_d_imposed_m_s = if k <= 10 { 0.1 } else { 0.0 };
            s = advance(&s, &inp, &p, 1e-3, 20);
        }
        assert_eq!(s[D + X], 1e-3);
        let f = coupling_force_n(&s, &p);
        assert!(f > 1000.0, "{f}");
    }

    #[test]
    fn flow_reverses_sign_with_the_spool() {
        let p = params();
        for (u, sign) in [(0.1, 1.0), (-0.1, -1.0)] {
            let mut inp = idle(&p);
            inp.u_d_v = u;
            let mut s = initial_state(&p);
            let mut pp = p;
            pp.coupling.k_n_m = 1.0; // free rods
            pp.coupling.b_n_s_m = 0.0;
            for _ in 0..30 {
                s = advance(&s, &inp, &pp, 1e-3, 20);
            }
            assert!(s[D + X] * sign > 1e-4, "u {u}: x {}", s[D + X]);
        }
    }
}

#[cfg(test)]
mod convergence {
    use super::*;

    /// The sensor force over 2 s of a disturbance step (3 mm at 0.1 s) or sine (4 mm, 2 Hz)
    /// under a PD force loop (the bench's default gains, one period of command delay as over
    /// CANopen), with `substeps` RK4 steps per 1 ms period.
    fn force_trace(p: &PlantParams, substeps: u32, sine: bool) -> Vec<f64> {
        let (kf, kp, kd, tf, ts) = (7.7e-4, 0.25, 3e-4, 2e-3, 1e-3);
        let mut s = initial_state(p);
        let (mut d, mut prev_y, mut pending) = (0.0, 0.0, (0.0, 0.0));
        let mut out = Vec::new();
        for k in 0..2000 {
            let f = coupling_force_n(&s, p);
            let y = kf * f;
            d += ts / (tf + ts) * ((y - prev_y) / ts - d);
            prev_y = y;
            let u_t = kp * kf * -f - kd * d;
            let t_s = k as f64 * ts;
            let x_ref = match (sine, k >= 100) {
                (true, _) => 4e-3 * libm::sin(std::f64::consts::TAU * 2.0 * t_s),
                (false, true) => 3e-3,
                (false, false) => 0.0,
            };
            let u_d = 130.0 * (x_ref - s[D + X]);
            let inp = Inputs {
                u_t_v: pending.0,
                u_d_v: pending.1,
                p_s_pa: p.fluid.p_s_pa,
                x_d_imposed_m: 0.0,
                v_d_imposed_m_s: 0.0,
            };
            pending = (u_t, u_d);
            s = advance(&s, &inp, p, ts, substeps);
            out.push(coupling_force_n(&s, p));
        }
        out
    }

    fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// RK4 at 2.5 µs (400 steps per period) is the reference: a twentieth of any step used.
    const REFERENCE_SUBSTEPS: u32 = 400;

    #[test]
    fn the_chosen_step_meets_the_error_budget_on_a_step_and_a_sine() {
        // docs/model.md §4: within 0.05 N of the reference over the whole 3 mm step (peak
        // ≈ 1228 N) and 0.1 N over the 4 mm 2 Hz sine
        let p = PlantParams::default();
        let n = p.substeps(1e-3);
        assert_eq!(
            n, 13,
            "the shipped plant: the friction's stability limit sets 77 µs"
        );
        for (sine, budget_n) in [(false, 0.05), (true, 0.1)] {
            let (a, r) = (
                force_trace(&p, n, sine),
                force_trace(&p, REFERENCE_SUBSTEPS, sine),
            );
            let err = max_abs_diff(&a, &r);
            let peak = r.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(peak > 500.0, "a real transient: {peak} N");
            assert!(err < budget_n, "sine {sine}: {err} N from the reference");
        }
    }

    #[test]
    fn a_stiffer_plant_takes_more_steps_and_stays_accurate() {
        // half the piston mass and 1.5x the static friction: the friction's eigenvalue is
        // 2.8x the shipped one, beyond RK4's limit at the old fixed 20 steps (50 µs)
        let mut p = PlantParams::default();
        for side in [&mut p.tested, &mut p.disturbance] {
            side.cylinder.mass_kg *= 0.5;
            side.friction.static_n *= 1.5;
        }
        let n = p.substeps(1e-3);
        assert!(n > 30, "{n} steps");
        let r = force_trace(&p, REFERENCE_SUBSTEPS, true);
        let fixed = max_abs_diff(&force_trace(&p, 20, true), &r);
        let chosen = max_abs_diff(&force_trace(&p, n, true), &r);
        assert!(fixed > 5.0, "20 fixed steps chatter: {fixed} N");
        assert!(chosen < 0.5, "{n} steps: {chosen} N");
    }
}
