//! Disturbance trajectories: pure, total functions of the time into the disturbance. Built
//! from a validated profile (`plan::disturbance`), so every number here is finite; the
//! evaluation still never panics. The force set-point and the loop-gain injection are
//! evaluated here too. Trigonometry comes from the `libm` crate so the references
//! are the same bits on every CPU.
//!
//! Positions are the disturbance rod's displacement x_D from mid-stroke, positive toward the
//! tested cylinder (compressing the sensor); the paper's X_L is −x_D.

use serde::{Deserialize, Serialize};

/// A disturbance ready to evaluate. Periodic ones (sine, chirp, multisine) fade in over
/// `lead_s`: the amplitude rises as ½(1 − cos(π t / lead_s)), so that position and velocity
/// both start from zero (no velocity jump, no start-up impact in the measurement). After
/// `duration_s` (the end of full amplitude and of the evaluation window) they fade out the
/// same way over `lead_out_s`, so that the run ends at rest instead of at full velocity (no
/// force transient closing the log). The chirp plays its last frequency while it fades.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    Sine {
        a_m: f64,
        f_hz: f64,
        lead_s: f64,
        duration_s: f64,
        lead_out_s: f64,
    },
    Step {
        a_m: f64,
        at_s: f64,
        duration_s: f64,
    },
    Ramp {
        a_m: f64,
        ramp_s: f64,
        duration_s: f64,
    },
    Chirp {
        a_m: f64,
        f0_hz: f64,
        f1_hz: f64,
        lead_s: f64,
        duration_s: f64,
        lead_out_s: f64,
    },
    /// A sum of sines on the grid of `period_s` (Schroeder phases), scaled so that its peak
    /// is `a_m`, faded in over `lead_s`; periodic with `period_s` after the lead-in.
    Multisine {
        a_m: f64,
        /// Each line's frequency and phase (rad).
        lines: Vec<(f64, f64)>,
        /// The scale from the unit sum to metres (a_m / the sum's peak).
        gain_m: f64,
        period_s: f64,
        lead_s: f64,
        duration_s: f64,
        lead_out_s: f64,
    },
    /// Linear interpolation of (time, position) rows; at least two, times increasing.
    Table { t_s: Vec<f64>, x_m: Vec<f64> },
}

/// The force set-point: constant, or a sine about an offset. Read by hand (not serde's
/// untagged enum, whose error was "data did not match any variant"): a wrong type is said in
/// plain words with what was given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum ForceSetpoint {
    Constant(f64),
    Sine {
        offset_n: f64,
        amplitude_n: f64,
        frequency_hz: f64,
    },
}

impl<'de> Deserialize<'de> for ForceSetpoint {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(SetpointVisitor)
    }
}

struct SetpointVisitor;

const SINE_FIELDS: &[&str] = &["offset_n", "amplitude_n", "frequency_hz"];

impl<'de> serde::de::Visitor<'de> for SetpointVisitor {
    type Value = ForceSetpoint;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(
            "a force in N (a number such as 1000.0) or a sine table { offset_n, amplitude_n, frequency_hz }",
        )
    }

    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Self::Value, E> {
        // −0 N is 0 N: one condition, one name
        Ok(ForceSetpoint::Constant(v + 0.0))
    }

    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Self::Value, E> {
        Ok(ForceSetpoint::Constant(v as f64))
    }

    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Self::Value, E> {
        Ok(ForceSetpoint::Constant(v as f64))
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        use serde::de::Error;
        let mut fields: [Option<f64>; 3] = [None; 3];
        while let Some(key) = map.next_key::<String>()? {
            let Some(i) = SINE_FIELDS.iter().position(|f| *f == key) else {
                return Err(A::Error::unknown_field(&key, SINE_FIELDS));
            };
            if fields[i].is_some() {
                return Err(A::Error::duplicate_field(SINE_FIELDS[i]));
            }
            fields[i] = Some(map.next_value()?);
        }
        let get = |i: usize| fields[i].ok_or_else(|| A::Error::missing_field(SINE_FIELDS[i]));
        Ok(ForceSetpoint::Sine {
            offset_n: get(0)? + 0.0,
            amplitude_n: get(1)?,
            frequency_hz: get(2)?,
        })
    }
}

impl ForceSetpoint {
    /// The set-point at `t_s` into the disturbance window.
    pub fn at(&self, t_s: f64) -> f64 {
        match *self {
            ForceSetpoint::Constant(f) => f,
            ForceSetpoint::Sine {
                offset_n,
                amplitude_n,
                frequency_hz,
            } => offset_n + amplitude_n * libm::sin(std::f64::consts::TAU * frequency_hz * t_s),
        }
    }

    /// The value the ramp goes to before the disturbance starts.
    pub fn initial(&self) -> f64 {
        self.at(0.0)
    }

    /// The largest |set-point|.
    pub fn peak_abs_n(&self) -> f64 {
        match *self {
            ForceSetpoint::Constant(f) => f.abs(),
            ForceSetpoint::Sine {
                offset_n,
                amplitude_n,
                ..
            } => offset_n.abs() + amplitude_n.abs(),
        }
    }
}

/// A sine added to the tested valve's command while the disturbance plays (the loop-gain
/// measurement of `hivc-bench margin`): the loop's own answer to it, against what was sent,
/// is the loop gain at that frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Injection {
    /// Amplitude of the injected sine.
    pub amplitude_v: f64,
    /// Frequency of the injected sine.
    pub frequency_hz: f64,
}

impl Injection {
    /// The injected volts at `t_s` into the disturbance.
    pub fn at(&self, t_s: f64) -> f64 {
        self.amplitude_v * libm::sin(std::f64::consts::TAU * self.frequency_hz * t_s)
    }
}

/// Position and velocity of the reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefPoint {
    pub x_m: f64,
    pub v_m_s: f64,
}

impl Trajectory {
    /// Length of the disturbance as played (a periodic one's lead-out included).
    pub fn duration_s(&self) -> f64 {
        match self {
            Trajectory::Sine {
                duration_s,
                lead_out_s,
                ..
            }
            | Trajectory::Chirp {
                duration_s,
                lead_out_s,
                ..
            }
            | Trajectory::Multisine {
                duration_s,
                lead_out_s,
                ..
            } => duration_s + lead_out_s,
            Trajectory::Step { duration_s, .. } | Trajectory::Ramp { duration_s, .. } => {
                *duration_s
            }
            Trajectory::Table { t_s, .. } => t_s.last().copied().unwrap_or(0.0),
        }
    }

    /// Largest |x| the reference reaches (m).
    pub fn peak_abs_m(&self) -> f64 {
        match self {
            Trajectory::Sine { a_m, .. }
            | Trajectory::Step { a_m, .. }
            | Trajectory::Ramp { a_m, .. }
            | Trajectory::Chirp { a_m, .. }
            | Trajectory::Multisine { a_m, .. } => a_m.abs(),
            Trajectory::Table { x_m, .. } => x_m.iter().fold(0.0f64, |m, x| m.max(x.abs())),
        }
    }

    /// The reference at `t_s` into the window (held at its last value after the end).
    pub fn at(&self, t_s: f64) -> RefPoint {
        use std::f64::consts::TAU;
        let end = self.duration_s();
        let t = t_s.max(0.0).min(end);
        let moving = t_s >= 0.0 && t_s <= end;
        let p = match *self {
            Trajectory::Sine {
                a_m,
                f_hz,
                lead_s,
                duration_s,
                lead_out_s,
            } => {
                let (w, dw) = fade(t, lead_s, duration_s, lead_out_s);
                let (s, c) = (libm::sin(TAU * f_hz * t), libm::cos(TAU * f_hz * t));
                RefPoint {
                    x_m: a_m * w * s,
                    v_m_s: a_m * (dw * s + w * TAU * f_hz * c),
                }
            }
            Trajectory::Step { a_m, at_s, .. } => RefPoint {
                x_m: if t >= at_s { a_m } else { 0.0 },
                v_m_s: 0.0,
            },
            Trajectory::Ramp { a_m, ramp_s, .. } if t < ramp_s => RefPoint {
                x_m: a_m * t / ramp_s,
                v_m_s: a_m / ramp_s,
            },
            Trajectory::Ramp { a_m, .. } => RefPoint {
                x_m: a_m,
                v_m_s: 0.0,
            },
            Trajectory::Chirp { .. } => chirp_at(self, t),
            Trajectory::Multisine {
                ref lines,
                gain_m,
                lead_s,
                duration_s,
                lead_out_s,
                ..
            } => {
                let (w, dw) = fade(t, lead_s, duration_s, lead_out_s);
                let (x, v) = unit_multisine(lines, t);
                RefPoint {
                    x_m: gain_m * w * x,
                    v_m_s: gain_m * (dw * x + w * v),
                }
            }
            Trajectory::Table { ref t_s, ref x_m } => table_at(t_s, x_m, t),
        };
        if moving {
            p
        } else {
            RefPoint {
                x_m: p.x_m,
                v_m_s: 0.0,
            }
        }
    }
}

/// A chirp at `t` into its window: the frequency sweeps after the lead-in (at f0 during it)
/// and stays at f1 during the lead-out.
fn chirp_at(chirp: &Trajectory, t: f64) -> RefPoint {
    use std::f64::consts::TAU;
    let Trajectory::Chirp {
        a_m,
        f0_hz,
        f1_hz,
        lead_s,
        duration_s,
        lead_out_s,
    } = *chirp
    else {
        return RefPoint::default();
    };
    let sweep = (duration_s - lead_s).max(f64::MIN_POSITIVE);
    let k = (f1_hz - f0_hz) / sweep;
    let ts = (t - lead_s).max(0.0);
    let (swept, phase) = if ts <= sweep {
        (ts, TAU * (f0_hz * t + 0.5 * k * ts * ts))
    } else {
        (sweep, TAU * (f0_hz * t + k * sweep * (ts - 0.5 * sweep)))
    };
    let (w, dw) = fade(t, lead_s, duration_s, lead_out_s);
    let (s, c) = (libm::sin(phase), libm::cos(phase));
    RefPoint {
        x_m: a_m * w * s,
        v_m_s: a_m * (dw * s + w * TAU * (f0_hz + k * swept) * c),
    }
}

/// Σ sin(2π f t + φ) and its time derivative.
fn unit_multisine(lines: &[(f64, f64)], t: f64) -> (f64, f64) {
    use std::f64::consts::TAU;
    lines.iter().fold((0.0, 0.0), |(x, v), &(f, ph)| {
        let a = TAU * f * t + ph;
        (x + libm::sin(a), v + TAU * f * libm::cos(a))
    })
}

/// A multisine on `lines_hz` with Schroeder phases (a low crest factor), scaled so that its
/// peak over the loop's samples of one period (`ts` apart; the period is whole cycles, so
/// these are every value the loop plays) is `a_m`.
pub fn multisine(
    a_m: f64,
    lines_hz: &[f64],
    period_s: f64,
    ts: f64,
    lead_s: f64,
    duration_s: f64,
    lead_out_s: f64,
) -> Trajectory {
    let m = lines_hz.len().max(1) as f64;
    let lines: Vec<(f64, f64)> = lines_hz
        .iter()
        .enumerate()
        .map(|(i, &f)| (f, -std::f64::consts::PI * (i * (i + 1)) as f64 / m))
        .collect();
    let samples = (period_s / ts).round().clamp(1.0, 1e7) as usize;
    let peak = (0..samples)
        .map(|k| unit_multisine(&lines, k as f64 * ts).0.abs())
        .fold(0.0f64, f64::max);
    Trajectory::Multisine {
        a_m,
        lines,
        gain_m: if peak > 0.0 { a_m / peak } else { 0.0 },
        period_s,
        lead_s,
        duration_s,
        lead_out_s,
    }
}

/// The fade weight and its time derivative at `t`: up over `lead_s` from 0, full until
/// `end_s`, down over `lead_out_s` after it (raised cosines: position and velocity are
/// continuous, zero at both ends).
fn fade(t: f64, lead_s: f64, end_s: f64, lead_out_s: f64) -> (f64, f64) {
    if lead_s > 0.0 && t < lead_s {
        let a = std::f64::consts::PI / lead_s;
        (0.5 * (1.0 - libm::cos(a * t)), 0.5 * a * libm::sin(a * t))
    } else if lead_out_s > 0.0 && t > end_s {
        let a = std::f64::consts::PI / lead_out_s;
        let u = (t - end_s).min(lead_out_s);
        (0.5 * (1.0 + libm::cos(a * u)), -0.5 * a * libm::sin(a * u))
    } else {
        (1.0, 0.0)
    }
}

/// Linear interpolation in a table (a table of fewer than two rows is at rest at 0).
fn table_at(t_s: &[f64], x_m: &[f64], t: f64) -> RefPoint {
    let n = t_s.len().min(x_m.len());
    if n < 2 {
        return RefPoint::default();
    }
    let i = t_s[..n].partition_point(|&x| x <= t).max(1).min(n - 1);
    let (t0, t1, x0, x1) = (t_s[i - 1], t_s[i], x_m[i - 1], x_m[i]);
    let v = (x1 - x0) / (t1 - t0);
    RefPoint {
        x_m: x0 + v * (t - t0).max(0.0).min(t1 - t0),
        v_m_s: v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sine_velocity_is_the_derivative_of_position() {
        let t = Trajectory::Sine {
            a_m: 2e-3,
            f_hz: 1.0,
            lead_s: 1.0,
            duration_s: 3.0,
            lead_out_s: 1.0,
        };
        // through the lead-in, the full amplitude and the lead-out
        for k in 1..300 {
            let s = k as f64 * 0.0137;
            let h = 1e-6;
            let num = (t.at(s + h).x_m - t.at(s - h).x_m) / (2.0 * h);
            assert!((num - t.at(s).v_m_s).abs() < 1e-6);
        }
        assert_eq!(t.at(5.0).v_m_s, 0.0);
    }

    /// The fade-in starts from rest (no velocity jump) and reaches full amplitude after the
    /// lead-in; without a lead-in a sine starts with its full velocity.
    #[test]
    fn periodic_disturbances_fade_in_from_rest() {
        let t = Trajectory::Sine {
            a_m: 3e-3,
            f_hz: 1.5,
            lead_s: 1.0 / 1.5,
            duration_s: 3.0,
            lead_out_s: 0.0,
        };
        assert_eq!(t.at(0.0), RefPoint::default());
        assert!(t.at(1e-3).v_m_s.abs() < 1e-4, "{:?}", t.at(1e-3));
        let peak = |from: f64, to: f64| {
            (0..1000)
                .map(|k| t.at(from + (to - from) * k as f64 / 1000.0).x_m.abs())
                .fold(0.0f64, f64::max)
        };
        assert!(peak(0.0, 0.3) < 1e-3 && (peak(1.0, 2.0) - 3e-3).abs() < 1e-5);
        let jump = Trajectory::Sine {
            a_m: 3e-3,
            f_hz: 1.5,
            lead_s: 0.0,
            duration_s: 3.0,
            lead_out_s: 0.0,
        };
        assert!((jump.at(0.0).v_m_s - 3e-3 * std::f64::consts::TAU * 1.5).abs() < 1e-12);
    }

    /// A run ends at rest: after the full-amplitude window the amplitude fades out, so that
    /// position and velocity are zero at the end (a sine used to stop at full velocity: at
    /// 4 mm and 2 Hz, 50 mm/s), and the full-amplitude part is untouched.
    #[test]
    fn periodic_disturbances_fade_out_to_rest() {
        let (a_m, f_hz) = (4e-3, 2.0);
        let peak_v = a_m * std::f64::consts::TAU * f_hz;
        let sine = Trajectory::Sine {
            a_m,
            f_hz,
            lead_s: 0.5,
            duration_s: 3.0,
            lead_out_s: 0.5,
        };
        let chirp = Trajectory::Chirp {
            a_m,
            f0_hz: 0.5,
            f1_hz: f_hz,
            lead_s: 2.0,
            duration_s: 6.0,
            lead_out_s: 0.5,
        };
        let multi = multisine(a_m, &[0.5, 1.0, 1.5], 2.0, 1e-3, 1.0, 5.0, 2.0);
        for t in [&sine, &chirp, &multi] {
            let end = t.duration_s();
            let last = t.at(end);
            assert!(
                last.x_m.abs() < 1e-15 && last.v_m_s.abs() < 1e-15,
                "{t:?}: {last:?}"
            );
            let near = t.at(end - 1e-3);
            assert!(
                near.v_m_s.abs() < 1e-3 * peak_v,
                "{t:?} at the end: {near:?}"
            );
            assert_eq!(t.at(end + 1.0), RefPoint::default());
        }
        assert_eq!(sine.duration_s(), 3.5);
        // full amplitude up to the window's end (a crest at 2.625 s)
        assert!((sine.at(2.625).x_m - a_m).abs() < 1e-12);
        let no_lead_out = Trajectory::Sine {
            a_m,
            f_hz,
            lead_s: 0.5,
            duration_s: 3.0,
            lead_out_s: 0.0,
        };
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            assert_eq!(sine.at(t), no_lead_out.at(t), "at {t} s");
        }
        assert!((no_lead_out.at(3.0).v_m_s - peak_v).abs() < 1e-9 * peak_v);
    }

    #[test]
    fn step_ramp_chirp_and_table_shapes() {
        let s = Trajectory::Step {
            a_m: 1e-3,
            at_s: 0.5,
            duration_s: 1.5,
        };
        assert_eq!((s.at(0.49).x_m, s.at(0.5).x_m), (0.0, 1e-3));
        let r = Trajectory::Ramp {
            a_m: 2e-3,
            ramp_s: 1.0,
            duration_s: 1.5,
        };
        assert!((r.at(0.5).x_m - 1e-3).abs() < 1e-12 && (r.at(0.5).v_m_s - 2e-3).abs() < 1e-12);
        let c = Trajectory::Chirp {
            a_m: 1e-3,
            f0_hz: 0.5,
            f1_hz: 2.0,
            lead_s: 2.0,
            duration_s: 6.0,
            lead_out_s: 0.5,
        };
        assert!(c.at(1.3).x_m.abs() <= 1e-3);
        // the phase and its rate stay continuous into the lead-out (played at f1)
        for k in 1..560 {
            let s = k as f64 * 0.0117;
            let h = 1e-6;
            let num = (c.at(s + h).x_m - c.at(s - h).x_m) / (2.0 * h);
            assert!((num - c.at(s).v_m_s).abs() < 1e-6, "chirp velocity at {s}");
        }
        let t = Trajectory::Table {
            t_s: vec![0.0, 1.0, 2.0],
            x_m: vec![0.0, 2e-3, 2e-3],
        };
        assert!((t.at(0.5).x_m - 1e-3).abs() < 1e-12);
        assert!((t.at(0.5).v_m_s - 2e-3).abs() < 1e-12);
        assert_eq!(t.peak_abs_m(), 2e-3);
    }

    #[test]
    fn evaluation_is_total_even_at_nonsense_times() {
        let s = Trajectory::Sine {
            a_m: 1e-3,
            f_hz: 1.0,
            lead_s: 0.0,
            duration_s: 2.0,
            lead_out_s: 0.5,
        };
        for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1.0, 1e300] {
            let _ = s.at(t);
        }
        let empty = Trajectory::Table {
            t_s: vec![],
            x_m: vec![],
        };
        assert_eq!(empty.at(1.0), RefPoint::default());
    }
}
