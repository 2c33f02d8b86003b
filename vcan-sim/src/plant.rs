//! The two-cylinder HIVC bench as a pure nonlinear ODE (model notes §2) and its fixed-step
//! RK4 integrator. No I/O, no clock: `rhs` is a function of state, inputs and parameters.

use nalgebra::SVector;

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

/// Friction force of a piston moving at `v` (opposes motion).
#[inline]
fn friction_n(v: f64, f: &FrictionParams) -> f64 {
    let stribeck = (v / f.stribeck_m_s) * (v / f.stribeck_m_s);
    (f.coulomb_n + (f.static_n - f.coulomb_n) * libm::exp(-stribeck))
        * libm::tanh(v / f.smoothing_m_s)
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

/// Derivatives of one cylinder's block given the sensor force acting against its rod.
#[inline]
fn cylinder_rhs(
    s: &State,
    c: usize,
    u_v: f64,
    force_n: f64,
    ps: f64,
    side: &SideParams,
    fl: &FluidParams,
) -> [f64; 6] {
    let (vp, cy) = (&side.valve, &side.cylinder);
    let (x, v, p1, p2, xv, w) = (
        s[c + X],
        s[c + V],
        s[c + P1],
        s[c + P2],
        s[c + XV],
        s[c + W],
    );
    let u = vp.limited_input_v(u_v);
    let dw = vp.omega_rad_s * vp.omega_rad_s * (vp.k_sv_m_per_v * u - xv)
        - 2.0 * vp.zeta * vp.omega_rad_s * w;
    let (xp, xn) = (xv.max(0.0), (-xv).max(0.0));
    let d = vp.dp_smooth_pa;
    let p0 = fl.p_0_pa;
    let q1 = vp.k_d * (xp * phi(ps - p1, d) - xn * phi(p1 - p0, d));
    let q2 = vp.k_d * (xp * phi(p2 - p0, d) - xn * phi(ps - p2, d));
    let null = vp.null_leak_m3_s_pa;
    let q1_null = null * ((ps - p1) - (p1 - p0));
    let q2_null = null * ((ps - p2) - (p2 - p0));
    let v1 = (cy.v_g1_m3 + cy.a_p_m2 * (cy.l0_m + x)).max(0.2 * cy.v_g1_m3);
    let v2 = (cy.v_g2_m3 + cy.a_p_m2 * (cy.l0_m - x)).max(0.2 * cy.v_g2_m3);
    let leak = cy.c_ip_m3_s_pa * (p1 - p2);
    let mut dp1 = fl.beta_e_pa / v1 * (q1 + q1_null - cy.a_p_m2 * v - leak - cy.c_ep_m3_s_pa * p1);
    let mut dp2 = fl.beta_e_pa / v2 * (-q2 + q2_null + cy.a_p_m2 * v + leak - cy.c_ep_m3_s_pa * p2);
    dp1 = guard(p1, dp1, fl.p_floor_pa, ps);
    dp2 = guard(p2, dp2, fl.p_floor_pa, ps);
    let dv = (cy.a_p_m2 * (p1 - p2) - force_n - friction_n(v, &side.friction)
        + end_stop_n(x, v, cy))
        / cy.mass_kg;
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

/// The right-hand side ds/dt.
pub fn rhs(s: &State, inp: &Inputs, p: &PlantParams) -> State {
    let mut s_eff = *s;
    if p.paper_mode {
        s_eff[D + X] = inp.x_d_imposed_m;
        s_eff[D + V] = inp.v_d_imposed_m_s;
    }
    let f = coupling_force_n(&s_eff, p);
    let t = cylinder_rhs(&s_eff, T, inp.u_t_v, f, inp.p_s_pa, &p.tested, &p.fluid);
    let mut out = State::zeros();
    out.fixed_rows_mut::<6>(T).copy_from_slice(&t);
    if !p.paper_mode {
        let d = cylinder_rhs(
            &s_eff,
            D,
            inp.u_d_v,
            f,
            inp.p_s_pa,
            &p.disturbance,
            &p.fluid,
        );
        out.fixed_rows_mut::<6>(D).copy_from_slice(&d);
    }
    out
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

/// One classic RK4 step of length `h_s`, pressures clipped after every stage.
pub fn rk4_step(s: &State, inp: &Inputs, p: &PlantParams, h_s: f64) -> State {
    let ps = inp.p_s_pa;
    let k1 = rhs(s, inp, p);
    let mut s2 = s + k1 * (0.5 * h_s);
    clip(&mut s2, p, ps);
    let k2 = rhs(&s2, inp, p);
    let mut s3 = s + k2 * (0.5 * h_s);
    clip(&mut s3, p, ps);
    let k3 = rhs(&s3, inp, p);
    let mut s4 = s + k3 * h_s;
    clip(&mut s4, p, ps);
    let k4 = rhs(&s4, inp, p);
    let mut out = s + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h_s / 6.0);
    clip(&mut out, p, ps);
    if p.paper_mode {
        out[D + X] = inp.x_d_imposed_m;
        out[D + V] = inp.v_d_imposed_m_s;
    }
    out
}

/// Advances `period_s` in `substeps` RK4 steps with the inputs held (zero-order hold).
pub fn advance(s: &State, inp: &Inputs, p: &PlantParams, period_s: f64, substeps: u32) -> State {
    let h = period_s / substeps as f64;
    let mut x = *s;
    for _ in 0..substeps {
        x = rk4_step(&x, inp, p, h);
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

    /// Peak sensor force of a 3 mm disturbance step under a PD force loop (the bench's
    /// default gains, one period of command delay as over CANopen), with `substeps` RK4 steps
    /// per 1 ms period.
    fn peak_force_3mm(substeps: u32) -> f64 {
        let p = PlantParams::default();
        let (kf, kp, kd, tf, ts) = (7.7e-4, 0.25, 3e-4, 2e-3, 1e-3);
        let mut s = initial_state(&p);
        let (mut d, mut prev_y, mut pending, mut peak) = (0.0, 0.0, (0.0, 0.0), 0.0f64);
        for k in 0..600 {
            let f = coupling_force_n(&s, &p);
            let y = kf * f;
            d += ts / (tf + ts) * ((y - prev_y) / ts - d);
            prev_y = y;
            let u_t = kp * kf * -f - kd * d;
            let x_ref = if k >= 100 { 3e-3 } else { 0.0 };
            let u_d = 130.0 * (x_ref - s[D + X]);
            let inp = Inputs {
                u_t_v: pending.0,
                u_d_v: pending.1,
                p_s_pa: p.fluid.p_s_pa,
                x_d_imposed_m: 0.0,
                v_d_imposed_m_s: 0.0,
            };
            pending = (u_t, u_d);
            s = advance(&s, &inp, &p, ts, substeps);
            peak = peak.max(coupling_force_n(&s, &p).abs());
        }
        peak
    }

    #[test]
    fn halving_the_step_changes_the_3mm_step_peak_by_less_than_half_a_percent() {
        let (a, b) = (peak_force_3mm(20), peak_force_3mm(40));
        let change = ((a - b) / b).abs();
        assert!(a > 500.0, "a real impact: {a} N");
        assert!(
            change < 0.005,
            "h = 50 us: {a} N, h = 25 us: {b} N, change {:.4} %",
            change * 100.0
        );
    }
}
