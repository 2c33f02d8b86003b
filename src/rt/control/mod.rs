//! The bench's control laws: the force loop of the tested cylinder with the paper's
//! compensators, and the disturbance position loop. Pure, stateful, allocation-free steps.

pub mod cross_ff;
pub mod gcf1;
pub mod gcf2;
pub mod gcf3;
pub mod leak_ff;
pub mod noise;
pub mod own_ff;
pub mod pid;

use bench_config::{ControlConfig, PlantConstants};
use serde::Serialize;

/// Compensation modes (Table 2's ①②③ and the ones beyond the paper).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    None,
    Gcf1,
    Gcf2Gcf3,
    Compound,
    /// Beyond the paper, bench-only: the disturbance valve command mirrored onto the tested
    /// valve (both loops run here), plus Gcf2 + Gcf3.
    CrossFf,
    /// Beyond the paper, realisable on a robot joint: feed-forward of the tested rod's own
    /// motion through flow continuity (its own sensors only), plus Gcf2 + Gcf3.
    OwnMotionFf,
}

impl Mode {
    /// Every mode this build has.
    pub const ALL: [Mode; 6] = [
        Mode::None,
        Mode::Gcf1,
        Mode::Gcf2Gcf3,
        Mode::Compound,
        Mode::CrossFf,
        Mode::OwnMotionFf,
    ];

    /// The profile name.
    pub fn name(self) -> &'static str {
        match self {
            Mode::None => "none",
            Mode::Gcf1 => "gcf1",
            Mode::Gcf2Gcf3 => "gcf2_gcf3",
            Mode::Compound => "compound",
            Mode::CrossFf => "cross_ff",
            Mode::OwnMotionFf => "own_motion_ff",
        }
    }

    /// A mode by name; an unknown one is an error listing the modes that exist.
    pub fn parse(s: &str) -> Result<Self, UnknownMode> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownMode {
                name: s.to_string(),
            })
    }

    fn uses_gcf1(self) -> bool {
        matches!(self, Mode::Gcf1 | Mode::Compound)
    }

    /// Gcf2 and Gcf3 adapt in this mode (they raise the loop gain up to their bounds).
    pub fn uses_gcf2_gcf3(self) -> bool {
        matches!(
            self,
            Mode::Gcf2Gcf3 | Mode::Compound | Mode::CrossFf | Mode::OwnMotionFf
        )
    }
}

/// A mode name this build does not have.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown compensation mode `{name}` (this build has: {})", Mode::ALL.map(Mode::name).join(", "))]
pub struct UnknownMode {
    pub name: String,
}

/// What the control laws see in one cycle (SI units, already decoded).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlInputs {
    pub force_ref_n: f64,
    pub force_n: f64,
    pub x_d_ref_m: f64,
    pub v_d_ref_m_s: f64,
    pub x_d_m: f64,
    /// The tested rod's own position and speed (its own sensor).
    pub x_t_m: f64,
    pub v_t_m_s: f64,
    /// Load pressure p_A − p_B of each cylinder.
    pub p_l_t_pa: f64,
    pub p_l_d_pa: f64,
    pub p_s_pa: f64,
    /// Whether the loops are closed (false while the valves are disabled).
    pub closed: bool,
}

/// Inputs beyond these magnitudes are physically impossible; they are clipped so that no
/// product inside the laws overflows (a reading that is not finite counts as 0).
const MAX_FORCE_N: f64 = 1e7;
const MAX_POSITION_M: f64 = 10.0;
const MAX_VELOCITY_M_S: f64 = 1e3;
const MAX_PRESSURE_PA: f64 = 1e10;

/// `v` clipped to ±`max`, 0 when it is not a number.
fn sane(v: f64, max: f64) -> f64 {
    if v.is_nan() {
        0.0
    } else {
        v.max(-max).min(max)
    }
}

impl ControlInputs {
    /// Every input finite and inside its physical range.
    pub fn sanitized(&self) -> Self {
        Self {
            force_ref_n: sane(self.force_ref_n, MAX_FORCE_N),
            force_n: sane(self.force_n, MAX_FORCE_N),
            x_d_ref_m: sane(self.x_d_ref_m, MAX_POSITION_M),
            v_d_ref_m_s: sane(self.v_d_ref_m_s, MAX_VELOCITY_M_S),
            x_d_m: sane(self.x_d_m, MAX_POSITION_M),
            x_t_m: sane(self.x_t_m, MAX_POSITION_M),
            v_t_m_s: sane(self.v_t_m_s, MAX_VELOCITY_M_S),
            p_l_t_pa: sane(self.p_l_t_pa, MAX_PRESSURE_PA),
            p_l_d_pa: sane(self.p_l_d_pa, MAX_PRESSURE_PA),
            p_s_pa: sane(self.p_s_pa, MAX_PRESSURE_PA),
            closed: self.closed,
        }
    }
}

/// A controller that cannot be built from its configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    #[error("Butterworth design failed: {0}")]
    FilterDesign(String),
}

/// What they produce.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutputs {
    pub u_t_v: f64,
    pub u_d_v: f64,
    pub u_pid_v: f64,
    pub u_cf1_v: f64,
    pub u_cf2_v: f64,
    pub u_ff_v: f64,
    pub kp_gain: f64,
    pub k_adapt_pa: f64,
}

/// Both loops of the bench with the compensators of one mode.
pub struct Controller {
    mode: Mode,
    ts: f64,
    k_f: f64,
    limit_t_v: f64,
    /// The leakage feed-forward's fraction and the model it computes with.
    leakage_ff: f64,
    model: PlantConstants,
    force: pid::ForcePid,
    position: pid::PositionLoop,
    gcf1: gcf1::Gcf1,
    gcf2: gcf2::Gcf2,
    gcf3: gcf3::Gcf3,
    cross: cross_ff::CrossFf,
    own: own_ff::OwnFf,
    /// The force error's noise (N), for the adaptive laws' dead zones.
    noise: noise::NoiseFloor,
    /// Those dead zones in σ of it: Gcf2's, Gcf3's.
    dead_zone_sigmas: [f64; 2],
}

/// How long the force error's noise is averaged over.
const NOISE_WINDOW_S: f64 = 0.5;

impl Controller {
    /// A controller at rest for `mode` (allocates: build it before the cycle starts).
    pub fn new(cfg: &ControlConfig, mode: Mode) -> Result<Self, ControlError> {
        Self::with_model(cfg, mode, &cfg.plant)
    }

    /// As `new`, with the compensators' model of the plant given (a robustness run's
    /// `model.*` factors); the disturbance position loop keeps the bench's constants.
    pub fn with_model(
        cfg: &ControlConfig,
        mode: Mode,
        model: &PlantConstants,
    ) -> Result<Self, ControlError> {
        let ts = cfg.period_s;
        let fl = &cfg.force_loop;
        let k = model;
        Ok(Self {
            mode,
            ts,
            k_f: fl.k_f_v_per_n,
            limit_t_v: fl.output_limit_v,
            leakage_ff: fl.leakage_ff,
            model: *k,
            force: pid::ForcePid::new(fl.derivative_filter_s, ts),
            position: pid::PositionLoop::new(&cfg.disturbance_loop, &cfg.plant),
            gcf1: gcf1::Gcf1::new(&cfg.gcf1, k, ts)?,
            gcf2: gcf2::Gcf2::new(&cfg.gcf2, k),
            gcf3: gcf3::Gcf3::new(&cfg.gcf3, [fl.kp, fl.ki, fl.kd]),
            cross: cross_ff::CrossFf::new(&cfg.cross_ff, k),
            own: own_ff::OwnFf::new(&cfg.own_ff, k, ts)?,
            noise: noise::NoiseFloor::new(NOISE_WINDOW_S, ts),
            dead_zone_sigmas: [cfg.gcf2.dead_zone_sigmas, cfg.gcf3.dead_zone_sigmas],
        })
    }

    /// One cycle of both loops: finite commands inside the output limits, whatever the
    /// inputs (they are sanitized first, and every output is checked again).
    pub fn step(&mut self, i: &ControlInputs) -> ControlOutputs {
        let i = &i.sanitized();
        let u_e = self.k_f * (i.force_ref_n - i.force_n);
        self.noise.update(i.force_ref_n - i.force_n);
        // what Gcf2 and Gcf3 learn from: the error beyond their dead zones in the noise
        let noise_v = self.k_f * self.noise.sigma();
        let [dz2, dz3] = self.dead_zone_sigmas.map(|k| k * noise_v);
        let gains = if self.mode.uses_gcf2_gcf3() && i.closed {
            self.gcf3.step(noise::beyond(u_e, dz3), self.ts)
        } else {
            self.gcf3.nominal()
        };
        let u_pid = self
            .force
            .step(u_e, self.k_f * i.force_n, gains, i.closed, self.limit_t_v);
        let u_d = self
            .position
            .step(i.x_d_ref_m, i.v_d_ref_m_s, i.x_d_m, self.ts, i.closed);
        // Filters run in every mode so a mode's first cycle starts from settled states.
        let u_cf1 = self.gcf1.step(-i.x_d_m, i.p_l_t_pa, i.p_s_pa);
        let u_cf2 = self.gcf2.step(
            u_pid,
            noise::beyond(u_e, dz2),
            i.p_l_t_pa,
            i.p_s_pa,
            self.ts,
            self.mode.uses_gcf2_gcf3() && i.closed,
        );
        let u_ff = self.feed_forward(i, u_d);
        let mut out = ControlOutputs {
            u_pid_v: u_pid,
            kp_gain: gains[0],
            k_adapt_pa: self.gcf2.k_adapt_pa(),
            u_d_v: u_d,
            ..Default::default()
        };
        if self.mode.uses_gcf1() {
            out.u_cf1_v = u_cf1;
        }
        if self.mode.uses_gcf2_gcf3() {
            out.u_cf2_v = u_cf2;
        }
        if matches!(self.mode, Mode::CrossFf | Mode::OwnMotionFf) {
            out.u_ff_v = u_ff;
        }
        // in every mode: the force loop's own feed-forward, logged with the others (0 at 0 N)
        // (own_motion_ff and cross_ff carry it as a flow, inverted with their own)
        let u_leak = match self.mode {
            Mode::OwnMotionFf | Mode::CrossFf => 0.0,
            _ => leak_ff::leakage_ff_v(&self.model, self.leakage_ff, i.force_ref_n, i.p_s_pa),
        };
        if u_leak != 0.0 {
            out.u_ff_v += u_leak;
        }
        let u = if i.closed {
            u_pid + out.u_cf1_v + out.u_cf2_v + out.u_ff_v
        } else {
            0.0
        };
        out.u_t_v = sane(u, self.limit_t_v);
        out.u_d_v = sane(out.u_d_v, self.position.limit_v());
        for v in [
            &mut out.u_pid_v,
            &mut out.u_cf1_v,
            &mut out.u_cf2_v,
            &mut out.u_ff_v,
            &mut out.kp_gain,
            &mut out.k_adapt_pa,
        ] {
            *v = sane(*v, f64::MAX);
        }
        out
    }

    /// The feed-forward of `cross_ff` or `own_motion_ff` (computed in every mode, so that a
    /// mode's first cycle starts from settled filters; used only by its own).
    fn feed_forward(&mut self, i: &ControlInputs, u_d: f64) -> f64 {
        match self.mode {
            Mode::CrossFf => {
                // the disturbance valve's holding flow (its own leak at the held force)
                // moves nothing: mirrored, it would undo the tested side's leakage term
                let m = &self.model;
                let q_hold_d = leak_ff::leakage_flow_m3_s(m, 1.0, i.force_ref_n, i.p_s_pa);
                let q_hold_t =
                    leak_ff::leakage_flow_m3_s(m, self.leakage_ff, i.force_ref_n, i.p_s_pa);
                let (p_l_d, p_l_t) = (i.p_l_d_pa, i.p_l_t_pa);
                self.cross
                    .step(u_d, q_hold_d, q_hold_t, p_l_d, p_l_t, i.p_s_pa)
            }
            _ => self.own.step(
                i.x_t_m,
                i.v_t_m_s,
                i.p_l_t_pa,
                i.p_s_pa,
                i.force_ref_n - i.force_n,
                leak_ff::leakage_flow_m3_s(&self.model, self.leakage_ff, i.force_ref_n, i.p_s_pa),
            ),
        }
    }
}

/// The flow gain K_sv·K_d·√(max(p_s − p_0 − σ·p̂_L, 0.1(p_s − p_0)) / c) of a valve whose flow
/// goes the way of `sigma` (+1 extends), with p̂_L clipped to ±0.9(p_s − p_0).
/// A supply at or below return pressure (a pump that is off) counts as the smallest drop,
/// 10 % of the nominal one, so the gain stays finite and positive.
pub fn flow_gain(k: &PlantConstants, p_s_pa: f64, p_l_pa: f64, sigma: f64, c: f64) -> f64 {
    let k_q = k.k_sv_m_per_v * k.k_d * (drop_pa(k, p_s_pa, p_l_pa, sigma) / c).sqrt();
    if k_q.is_finite() && k_q > 0.0 {
        k_q
    } else {
        f64::MIN_POSITIVE
    }
}

/// The pressure drop across the metering edges, max(p_s − p_0 − σ·p̂_L, 0.1(p_s − p_0)),
/// with p̂_L clipped to ±0.9(p_s − p_0); never below 10 % of the nominal drop.
pub fn drop_pa(k: &PlantConstants, p_s_pa: f64, p_l_pa: f64, sigma: f64) -> f64 {
    let floor = 0.1 * (k.p_s_pa - k.p_0_pa);
    let dp = (p_s_pa - k.p_0_pa).max(floor);
    let pl = p_l_pa.max(-0.9 * dp).min(0.9 * dp);
    (dp - sigma * pl).max(0.1 * dp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_modes_are_an_error_that_lists_the_known_ones() {
        assert_eq!(Mode::parse("compound"), Ok(Mode::Compound));
        assert_eq!(
            Mode::parse("dob").unwrap_err().to_string(),
            "unknown compensation mode `dob` (this build has: none, gcf1, gcf2_gcf3, compound, cross_ff, own_motion_ff)"
        );
    }

    #[test]
    fn flow_gain_falls_with_load_pressure_in_the_flow_direction() {
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let g0 = flow_gain(&k, 1e7, 0.0, 1.0, 1.0);
        assert!((g0 - 4.5e-4 * 1.248e-4 * 9.5e6f64.sqrt()).abs() < 1e-12);
        assert!(flow_gain(&k, 1e7, 3e6, 1.0, 1.0) < g0);
        assert!(flow_gain(&k, 1e7, 3e6, -1.0, 1.0) > g0);
        // clamped where the pressure drop becomes small
        assert_eq!(
            flow_gain(&k, 1e7, 9.4e6, 1.0, 1.0),
            flow_gain(&k, 1e7, 2e7, 1.0, 1.0)
        );
        assert!((flow_gain(&k, 1e7, 0.0, 1.0, 2.0) * 2f64.sqrt() - g0).abs() < 1e-15);
    }
}

/// Steady-state response of a step function to a sine input of `f_hz`: (gain, phase in rad),
/// by correlation over the second half of 20 periods (the first half lets it settle).
#[cfg(test)]
pub(crate) fn sine_response(
    f_hz: f64,
    ts: f64,
    amp: f64,
    mut step: impl FnMut(f64) -> f64,
) -> (f64, f64) {
    use std::f64::consts::TAU;
    let n = (20.0 / f_hz / ts) as usize;
    let (mut c, mut s, mut m) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let ph = TAU * f_hz * k as f64 * ts;
        let y = step(amp * ph.sin());
        if k >= n / 2 {
            s += y * ph.sin();
            c += y * ph.cos();
            m += 1.0;
        }
    }
    let (a, b) = (2.0 * s / m, 2.0 * c / m);
    ((a * a + b * b).sqrt() / amp, b.atan2(a))
}

#[cfg(test)]
mod bumpless {
    use super::*;

    /// Every mode starts from rest: closing the loop at rest does not kick the valves, so
    /// switching modes between runs is bumpless.
    #[test]
    fn closing_the_loop_at_rest_does_not_kick_in_any_mode() {
        let cfg = bench_config::BenchConfig::shipped();
        for mode in Mode::ALL {
            let mut c = Controller::new(&cfg.control(), mode).unwrap();
            let mut i = ControlInputs {
                p_s_pa: 1e7,
                closed: false,
                ..Default::default()
            };
            for _ in 0..100 {
                assert_eq!(c.step(&i).u_t_v, 0.0);
            }
            i.closed = true;
            let mut prev = 0.0;
            for k in 0..100 {
                let u = c.step(&i).u_t_v;
                assert!(
                    (u - prev).abs() < 1e-9,
                    "{}: step {k} jumps {prev} -> {u}",
                    mode.name()
                );
                prev = u;
            }
        }
    }
}

#[cfg(test)]
mod never_panics {
    use super::*;
    use proptest::prelude::*;

    fn reading() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<f64>(),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(f64::MAX),
            Just(f64::MIN_POSITIVE),
            -2e7..2e7f64,
        ]
    }

    fn inputs() -> impl Strategy<Value = ControlInputs> {
        (
            [reading(), reading(), reading(), reading(), reading()],
            [reading(), reading(), reading(), reading(), reading()],
            any::<bool>(),
        )
            .prop_map(|(a, b, closed)| ControlInputs {
                x_t_m: b[3],
                v_t_m_s: b[4],
                force_ref_n: a[0],
                force_n: a[1],
                x_d_ref_m: a[2],
                v_d_ref_m_s: a[3],
                x_d_m: a[4],
                p_l_t_pa: b[0],
                p_l_d_pa: b[1],
                // a supply below return pressure (a pump that is off) included
                p_s_pa: b[2],
                closed,
            })
    }

    proptest! {
        /// Whatever the sensors say (NaN, ±inf, 0, extremes, p_s below p_0), every mode's
        /// step returns finite commands inside the output limits, cycle after cycle.
        #[test]
        fn commands_are_finite_and_inside_the_limits(
            seq in prop::collection::vec(inputs(), 1..40),
            mode in 0usize..Mode::ALL.len(),
        ) {
            let cfg = bench_config::BenchConfig::shipped();
            let (lt, ld) = (cfg.force_loop().output_limit_v, cfg.disturbance_loop().output_limit_v);
            let mut c = Controller::new(&cfg.control(), Mode::ALL[mode]).unwrap();
            for i in &seq {
                let o = c.step(i);
                for v in [o.u_t_v, o.u_d_v, o.u_pid_v, o.u_cf1_v, o.u_cf2_v, o.u_ff_v, o.kp_gain, o.k_adapt_pa] {
                    prop_assert!(v.is_finite(), "{o:?} from {i:?}");
                }
                prop_assert!(o.u_t_v.abs() <= lt && o.u_d_v.abs() <= ld, "{o:?}");
            }
        }
    }

    #[test]
    fn a_pump_that_is_off_does_not_panic_the_flow_gain_or_gcf2() {
        let cfg = bench_config::BenchConfig::shipped();
        let k = cfg.plant_constants();
        for p_s in [0.0, 1e5, k.p_0_pa, -1e6, f64::NAN] {
            for p_l in [-2e7, 0.0, 2e7] {
                let g = flow_gain(k, p_s, p_l, 1.0, 1.0);
                assert!(g.is_finite() && g > 0.0, "{p_s} {p_l}: {g}");
            }
        }
        let mut c = Controller::new(&cfg.control(), Mode::Compound).unwrap();
        let o = c.step(&ControlInputs {
            force_ref_n: 100.0,
            p_s_pa: 1e5,
            closed: true,
            ..Default::default()
        });
        assert!(o.u_t_v.is_finite());
    }
}
