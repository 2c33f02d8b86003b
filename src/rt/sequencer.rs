//! The sequencer: the phase machine of one run (start-up, plausibility check, enable, ramp,
//! settle, disturbance, hold, taper, disable, done). Pure: it sees the cycle number, the trip
//! the supervisors found, readiness and the operator's hold, and decides the set-points and
//! the gate on the commands. `trip` is the only fault path: stop tapers, e-stop disables,
//! and nothing ever re-enables a run that has started to stop.

use bench_config::{Action, LimitId};
use drivers::devices::{SUPPLY_SYNC_DIVIDER, ValveState, control_word};
use serde::Serialize;

use super::record::Phase;
use super::sample::Sample;
use super::trip::{Cause, DeviceSet, Reading, Trip};
use crate::rt::reference::{ForceSetpoint, Trajectory};

/// Cycles for `s` seconds at period `ts` (a duration that is a whole number of periods up to
/// rounding counts exactly; otherwise rounded up).
pub fn cycles(s: f64, ts: f64) -> u64 {
    let x = (s / ts).max(0.0);
    let r = x.round();
    if (x - r).abs() < 1e-6 {
        r as u64
    } else {
        x.ceil() as u64
    }
}

/// Disable lasts this many cycles (the safe commands repeated) before NMT stop.
pub const DISABLE_CYCLES: u64 = 3;

/// A run's timing in cycles, from the validated configuration and run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Timing {
    pub ts: f64,
    pub startup_cycles: u64,
    pub enable_cycles: u64,
    pub ramp_cycles: u64,
    pub settle_cycles: u64,
    pub dist_cycles: u64,
    pub taper_cycles: u64,
    pub hold_release_cycles: u64,
    pub max_hold_cycles: u64,
    /// The evaluation window, in cycles into the disturbance: `[start, end)`.
    pub window: (u64, u64),
}

/// The durations a run's timing is made of (seconds), from the bench and the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Durations {
    pub startup_timeout_s: f64,
    pub enable_timeout_s: f64,
    pub ramp_s: f64,
    /// The run's settle time plus its preload time.
    pub settle_s: f64,
    pub taper_s: f64,
    pub hold_release_s: f64,
    pub max_hold_s: f64,
    /// The start of a sine's full amplitude that the window leaves out.
    pub transient_s: f64,
}

impl Timing {
    /// The timing of a run playing `traj` at period `ts` (computed once, before the run).
    pub fn new(ts: f64, d: &Durations, traj: &Trajectory) -> Self {
        let dist_cycles = cycles(traj.duration_s(), ts);
        let (w0, w1) = window_s(traj, d.transient_s);
        Self {
            ts,
            startup_cycles: cycles(d.startup_timeout_s, ts),
            enable_cycles: cycles(d.enable_timeout_s, ts).max(1),
            ramp_cycles: cycles(d.ramp_s, ts).max(1),
            settle_cycles: cycles(d.settle_s, ts),
            dist_cycles,
            taper_cycles: cycles(d.taper_s, ts).max(1),
            hold_release_cycles: cycles(d.hold_release_s, ts),
            max_hold_cycles: cycles(d.max_hold_s, ts).max(1),
            window: (
                cycles(w0, ts).min(dist_cycles),
                cycles(w1, ts).min(dist_cycles),
            ),
        }
    }

    /// Cycles of a run that starts promptly and is never held.
    pub fn nominal_cycles(&self) -> u64 {
        saturating_sum(&[
            SUPPLY_SYNC_DIVIDER + 3,
            self.ramp_cycles,
            self.settle_cycles,
            self.dist_cycles,
            self.taper_cycles,
            DISABLE_CYCLES + 1,
        ])
    }

    /// Cycles of a run that uses every timeout and the longest allowed hold.
    pub fn worst_cycles(&self) -> u64 {
        saturating_sum(&[
            self.startup_cycles,
            1,
            self.enable_cycles,
            self.ramp_cycles,
            self.settle_cycles,
            self.dist_cycles,
            self.max_hold_cycles,
            self.taper_cycles,
            DISABLE_CYCLES + 1,
        ])
    }

    /// Cycles inside the evaluation window of a complete run.
    pub fn window_cycles(&self) -> u64 {
        self.window.1.saturating_sub(self.window.0)
    }
}

/// A sum of cycle counts that stops at `u64::MAX` instead of wrapping (a release build wraps
/// silently; a wrapped sum once made an endless run look like a short one to the caps).
fn saturating_sum(v: &[u64]) -> u64 {
    v.iter().fold(0u64, |a, b| a.saturating_add(*b))
}

/// The evaluation window inside the disturbance (s). A sine: its full-amplitude periods
/// after the lead-in, less the first whole periods covering `transient_s` (all of them when
/// fewer than two would be left). A chirp: everything after its lead-in. A multisine: its
/// periods after the first. A step: from the
/// step to the end. A ramp or a CSV table: all of it.
pub fn window_s(t: &Trajectory, transient_s: f64) -> (f64, f64) {
    match *t {
        Trajectory::Sine {
            f_hz,
            lead_s,
            duration_s,
            ..
        } => {
            let skip = (transient_s * f_hz - 1e-9).ceil().max(0.0) / f_hz;
            if lead_s + skip + 1.0 / f_hz <= duration_s + 1e-9 {
                (lead_s + skip, duration_s)
            } else {
                (lead_s, duration_s)
            }
        }
        Trajectory::Chirp {
            lead_s, duration_s, ..
        } => (lead_s, duration_s),
        // the first whole period after the lead-in is left to the transient
        Trajectory::Multisine {
            period_s,
            lead_s,
            duration_s,
            ..
        } => (lead_s + period_s, duration_s),
        Trajectory::Step {
            at_s, duration_s, ..
        } => (at_s, duration_s),
        _ => (0.0, t.duration_s()),
    }
}

/// What made a hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "by", rename_all = "snake_case")]
pub enum HoldBy {
    Operator,
    Limit { detector: LimitId },
}

/// One hold, from its first cycle to the cycle it released (none: still held at the end).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct HoldSpan {
    pub from_cycle: u64,
    pub to_cycle: Option<u64>,
    pub by: HoldBy,
}

/// The holds of a run (the first `HOLD_LOG` of them, and how many and how long in all).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct HoldLog {
    #[serde(serialize_with = "spans")]
    spans: [Option<HoldSpan>; HOLD_LOG],
    pub count: u64,
    pub cycles: u64,
}

const HOLD_LOG: usize = 16;

fn spans<S: serde::Serializer>(v: &[Option<HoldSpan>; HOLD_LOG], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(v.iter().flatten())
}

impl HoldLog {
    fn start(&mut self, cycle: u64, by: HoldBy) {
        if let Some(slot) = self.spans.get_mut(self.count as usize) {
            *slot = Some(HoldSpan {
                from_cycle: cycle,
                to_cycle: None,
                by,
            });
        }
        self.count += 1;
    }

    fn end(&mut self, cycle: u64) {
        if let Some(Some(s)) = self.spans.get_mut(self.count.saturating_sub(1) as usize) {
            s.to_cycle.get_or_insert(cycle);
        }
    }

    /// The logged holds.
    pub fn iter(&self) -> impl Iterator<Item = &HoldSpan> {
        self.spans.iter().flatten()
    }
}

/// The sequencer's view of start-up: are all devices there?
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Readiness {
    pub not_operational: DeviceSet,
    pub no_tpdo: DeviceSet,
}

impl Readiness {
    fn ready(&self) -> bool {
        self.not_operational.0 == 0 && self.no_tpdo.0 == 0
    }
}

/// What the sequencer sees in one cycle.
#[derive(Debug, Clone, Copy)]
pub struct SeqInputs<'a> {
    pub cycle: u64,
    pub trip: Option<Trip>,
    pub readiness: Readiness,
    pub sample: &'a Sample,
    /// The operator holds (level: held while true).
    pub hold_operator: bool,
    /// A `hold` limit detector is outside its bound this cycle.
    pub hold_limit: Option<LimitId>,
}

/// The set-points of a cycle, decided before the controller runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoints {
    pub force_ref_n: f64,
    /// Time into the disturbance, while the disturbance (or its hold or taper) plays.
    pub dist_t_s: Option<f64>,
    /// The disturbance advances (its velocity is fed forward).
    pub advancing: bool,
    pub window: bool,
    pub closed: bool,
}

/// The gate on this cycle's commands, decided after the supervisors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gate {
    pub phase: Phase,
    /// 0..1: multiplies both commands (the taper; 0 while disabled).
    pub scale: f64,
    /// Each valve's CiA 408 control word (tested valve first).
    pub control_words: [u16; 2],
    /// Whether commands are sent at all (not once the run is done).
    pub send: bool,
    /// NMT stop to every node this cycle (the end of the run).
    pub nmt_stop: bool,
}

impl Gate {
    /// Valve `i`'s command actually sent: scaled, zero unless the valve is asked to be
    /// ACTIVE, never non-finite.
    pub fn apply(&self, i: usize, u_v: f64) -> f64 {
        let u = if self.control_words[i] == control_word::ACTIVE {
            u_v * self.scale
        } else {
            0.0
        };
        if u.is_finite() { u } else { 0.0 }
    }

    /// Whether either valve is asked to be ACTIVE.
    pub fn any_active(&self) -> bool {
        self.control_words.contains(&control_word::ACTIVE)
    }
}

/// How a run ended, as the sequencer saw it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ending {
    /// The first trip (none: the run completed).
    pub trip: Option<Trip>,
    /// A stronger trip after the first (an e-stop during a taper).
    pub escalation: Option<Trip>,
    pub holds: HoldLog,
}

/// What the phase machine of one run is told before it starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SequencerConfig {
    pub timing: Timing,
    pub setpoint: ForceSetpoint,
    /// At rest before enabling: |force| and |x_D| below these.
    pub rest_force_n: f64,
    pub rest_position_m: f64,
    /// The supply pressure the start-up waits for (the narrowed limit's bound).
    pub supply_min_pa: f64,
}

/// The phase machine of one run.
#[derive(Debug, Clone)]
pub struct Sequencer {
    c: SequencerConfig,
    phase: Phase,
    phase_start: u64,
    settle_k: u64,
    dist_k: u64,
    ramp_from_n: f64,
    taper_from: f64,
    resume: Phase,
    release_at: u64,
    /// The hold detector that last set `release_at`.
    hold_by: LimitId,
    ending: Ending,
}

impl Sequencer {
    /// A run about to start.
    pub fn new(c: &SequencerConfig) -> Self {
        Self {
            c: *c,
            phase: Phase::Startup,
            phase_start: 0,
            settle_k: 0,
            dist_k: 0,
            ramp_from_n: 0.0,
            taper_from: 1.0,
            resume: Phase::Settle,
            release_at: 0,
            hold_by: LimitId::ForceAbsN,
            ending: Ending {
                trip: None,
                escalation: None,
                holds: HoldLog::default(),
            },
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn timing(&self) -> &Timing {
        &self.c.timing
    }

    /// How the run ended (or is ending).
    pub fn ending(&self) -> &Ending {
        &self.ending
    }

    /// Whether the run is held now.
    pub fn holding(&self) -> bool {
        self.phase == Phase::Hold
    }

    /// The set-points for cycle `k`, from the state the last cycle left.
    pub fn setpoints(&self, k: u64) -> Setpoints {
        let ts = self.c.timing.ts;
        let since = k.saturating_sub(self.phase_start);
        let dist_t = self.dist_k as f64 * ts;
        let target = self.c.setpoint.initial();
        let (force_ref_n, dist) = match self.phase {
            Phase::Ramp => {
                let f = (since as f64 / self.c.timing.ramp_cycles as f64).min(1.0);
                (self.ramp_from_n + f * (target - self.ramp_from_n), false)
            }
            Phase::Settle => (target, false),
            Phase::Hold => (
                self.c.setpoint.at(dist_t),
                self.resume == Phase::Disturbance,
            ),
            Phase::Disturbance => (self.c.setpoint.at(dist_t), true),
            Phase::Taper => (self.c.setpoint.at(dist_t), self.dist_k > 0),
            // before the ramp no force is commanded (the valves are not yet enabled): the
            // reference is 0 N, not the set-point the ramp will reach, so the log shows no
            // error that was never asked for
            Phase::Startup | Phase::Check | Phase::Enable => (0.0, false),
            _ => (target, false),
        };
        let advancing = self.phase == Phase::Disturbance;
        Setpoints {
            force_ref_n,
            dist_t_s: dist.then_some(dist_t),
            advancing,
            window: advancing
                && self.dist_k >= self.c.timing.window.0
                && self.dist_k < self.c.timing.window.1,
            closed: self.phase.closed(),
        }
    }

    /// One cycle: the trip (if any), then the phase's own transitions; returns the gate.
    pub fn step(&mut self, i: &SeqInputs) -> Gate {
        let k = i.cycle;
        if let Some(t) = i.trip {
            self.trip(t, k);
        }
        self.hold(i);
        let before = self.phase;
        self.advance(i);
        let nmt_stop = before == Phase::Disable && self.phase == Phase::Done;
        self.gate(k, nmt_stop, i.sample.valve_state)
    }

    /// The only fault path: a stop tapers (or disables before the loop is closed), an e-stop
    /// disables at once; a weaker trip than the one in force changes nothing.
    pub fn trip(&mut self, t: Trip, k: u64) {
        let first = self.ending.trip.is_none();
        let in_force = self.ending.trip.map(|f| f.action);
        if t.action < Action::Stop || matches!(self.phase, Phase::Done) {
            return;
        }
        if first {
            self.ending.trip = Some(t);
        } else if in_force.is_some_and(|a| t.action > a) && self.ending.escalation.is_none() {
            self.ending.escalation = Some(t);
        }
        if self.phase == Phase::Hold {
            self.ending.holds.end(k);
        }
        match (t.action, self.phase) {
            (_, Phase::Disable) => {}
            (Action::Estop, _) | (_, Phase::Startup | Phase::Check | Phase::Enable) => {
                self.enter(Phase::Disable, k)
            }
            (_, Phase::Taper) => {}
            _ => {
                self.taper_from = 1.0;
                self.enter(Phase::Taper, k);
            }
        }
    }

    fn enter(&mut self, p: Phase, k: u64) {
        self.phase = p;
        self.phase_start = k;
    }

    /// Holds: entered from settle or the disturbance while the operator holds or a hold
    /// limit has not been back inside for `hold_release_s`; longer than `max_hold_s` in all
    /// is a stop.
    fn hold(&mut self, i: &SeqInputs) {
        let k = i.cycle;
        if let Some(d) = i.hold_limit {
            self.release_at = self
                .release_at
                .max(k + self.c.timing.hold_release_cycles.max(1));
            self.hold_by = d;
        }
        let by_limit = k < self.release_at;
        let held = i.hold_operator || by_limit;
        match self.phase {
            Phase::Settle | Phase::Disturbance if held => {
                self.resume = self.phase;
                self.phase = Phase::Hold;
                let by = if by_limit {
                    HoldBy::Limit {
                        detector: self.hold_by,
                    }
                } else {
                    HoldBy::Operator
                };
                self.ending.holds.start(k, by);
            }
            Phase::Hold if !held => {
                self.phase = self.resume;
                self.ending.holds.end(k);
            }
            _ => {}
        }
        if self.phase == Phase::Hold {
            self.ending.holds.cycles += 1;
            if self.ending.holds.cycles >= self.c.timing.max_hold_cycles {
                let held_s = self.ending.holds.cycles as f64 * self.c.timing.ts;
                let max_s = self.c.timing.max_hold_cycles as f64 * self.c.timing.ts;
                // whose hold it is now: a limit's is the bench's problem (the campaign ends),
                // the operator's is the operator's (the run ends, the campaign waits)
                let cause = if by_limit {
                    Cause::HoldTimeout
                } else {
                    Cause::OperatorHeld
                };
                self.trip(Trip::measured(cause, Action::Stop, held_s, max_s, k), k);
            }
        }
    }

    /// The phase's own transitions.
    fn advance(&mut self, i: &SeqInputs) {
        let k = i.cycle;
        let since = k.saturating_sub(self.phase_start);
        let t = self.c.timing;
        match self.phase {
            Phase::Startup => self.startup(i, since),
            Phase::Check => self.check(i.sample, k),
            Phase::Enable => {
                if i.sample
                    .valve_state
                    .iter()
                    .all(|v| *v == Some(ValveState::Active))
                {
                    self.ramp_from_n = i.sample.force_n;
                    self.enter(Phase::Ramp, k);
                } else if since >= t.enable_cycles {
                    let cause = Cause::EnableTimeout {
                        valve_t: i.sample.valve_state[0],
                        valve_d: i.sample.valve_state[1],
                    };
                    self.trip(Trip::new(cause, Action::Stop, k), k);
                }
            }
            Phase::Ramp if since >= t.ramp_cycles => self.enter(Phase::Settle, k),
            Phase::Settle => {
                self.settle_k += 1;
                if self.settle_k >= t.settle_cycles {
                    self.enter(Phase::Disturbance, k);
                }
            }
            Phase::Disturbance => {
                self.dist_k += 1;
                if self.dist_k >= t.dist_cycles {
                    self.taper_from = 1.0;
                    self.enter(Phase::Taper, k);
                }
            }
            Phase::Taper if since >= t.taper_cycles => self.enter(Phase::Disable, k),
            Phase::Disable if since >= DISABLE_CYCLES => self.enter(Phase::Done, k),
            _ => {}
        }
    }

    fn startup(&mut self, i: &SeqInputs, since: u64) {
        let k = i.cycle;
        if i.readiness.ready() && k >= SUPPLY_SYNC_DIVIDER {
            self.enter(Phase::Check, k);
        } else if since >= self.c.timing.startup_cycles {
            let cause = Cause::StartupTimeout {
                not_operational: i.readiness.not_operational,
                no_tpdo: i.readiness.no_tpdo,
            };
            self.trip(Trip::new(cause, Action::Stop, k), k);
        }
    }

    /// The bench at rest before the valves are enabled: small force, rods near mid-stroke,
    /// the supply above its limit.
    fn check(&mut self, s: &Sample, k: u64) {
        let checks = [
            (Reading::Force, s.force_n.abs(), self.c.rest_force_n, true),
            (
                Reading::PositionT,
                s.x_t_m.abs(),
                self.c.rest_position_m,
                true,
            ),
            (
                Reading::PositionD,
                s.x_d_m.abs(),
                self.c.rest_position_m,
                true,
            ),
            (
                Reading::SupplyPressure,
                s.p_s_pa,
                self.c.supply_min_pa,
                false,
            ),
        ];
        for (reading, value, bound, upper) in checks {
            let ok = if upper {
                value <= bound
            } else {
                value >= bound
            };
            if !ok {
                let t = Trip::measured(Cause::NotAtRest { reading }, Action::Stop, value, bound, k);
                self.trip(t, k);
                return;
            }
        }
        self.enter(Phase::Enable, k);
    }

    /// The gate of this cycle: the taper's scale and each valve's CiA 408 control word:
    /// INIT before the enable, the enable sequence one state per answer (INIT → DISABLED →
    /// HOLD → ACTIVE), ACTIVE while the loop runs, DISABLED (fail-safe spool) at the end.
    fn gate(&self, k: u64, nmt_stop: bool, valves: [Option<ValveState>; 2]) -> Gate {
        let since = k.saturating_sub(self.phase_start);
        let (scale, control_words) = match self.phase {
            Phase::Startup | Phase::Check => (0.0, [control_word::INIT; 2]),
            Phase::Disable | Phase::Done => (0.0, [control_word::DISABLED; 2]),
            Phase::Enable => (
                0.0,
                valves.map(|v| v.map_or(control_word::DISABLED, ValveState::toward_active)),
            ),
            Phase::Taper => (
                self.taper_from * (1.0 - since as f64 / self.c.timing.taper_cycles as f64).max(0.0),
                [control_word::ACTIVE; 2],
            ),
            _ => (1.0, [control_word::ACTIVE; 2]),
        };
        Gate {
            phase: self.phase,
            scale,
            control_words,
            send: self.phase != Phase::Done,
            nmt_stop,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use drivers::canopen::NmtState;

    /// The shipped bench's sequence for a run playing `traj` (settle 0.1 s, transient 1 s).
    fn spec(traj: Trajectory) -> SequencerConfig {
        let b = bench_config::BenchConfig::shipped();
        let (sq, to) = (b.sequence(), b.timeouts());
        let d = Durations {
            startup_timeout_s: to.startup_timeout_s,
            enable_timeout_s: sq.enable_timeout_s,
            ramp_s: sq.ramp_s,
            settle_s: 0.1,
            taper_s: sq.taper_s,
            hold_release_s: to.hold_release_s,
            max_hold_s: to.max_hold_s,
            transient_s: 1.0,
        };
        SequencerConfig {
            timing: Timing::new(b.period_s(), &d, &traj),
            setpoint: ForceSetpoint::Constant(0.0),
            rest_force_n: sq.rest_force_max_n,
            rest_position_m: sq.rest_position_max_m,
            supply_min_pa: 7e6,
        }
    }

    fn sine() -> SequencerConfig {
        spec(Trajectory::Sine {
            a_m: 1e-3,
            f_hz: 1.0,
            lead_s: 1.0,
            duration_s: 4.0,
            lead_out_s: 0.5,
        })
    }

    fn at_rest() -> Sample {
        Sample {
            p_s_pa: 1e7,
            valve_state: [Some(ValveState::Active); 2],
            ..Default::default()
        }
    }

    /// Runs the sequencer alone with a healthy bench; `event(k)` may inject a trip or a hold.
    fn play(
        seq: &mut Sequencer,
        mut event: impl FnMut(u64) -> (Option<Trip>, bool, Option<LimitId>),
    ) -> Vec<Gate> {
        let s = at_rest();
        let mut gates = Vec::new();
        for k in 0..20_000 {
            let (trip, hold_operator, hold_limit) = event(k);
            let g = seq.step(&SeqInputs {
                cycle: k,
                trip,
                readiness: Readiness::default(),
                sample: &s,
                hold_operator,
                hold_limit,
            });
            gates.push(g);
            if g.phase == Phase::Done {
                break;
            }
        }
        gates
    }

    #[test]
    fn a_healthy_run_goes_through_every_phase_to_done() {
        let mut seq = Sequencer::new(&sine());
        let g = play(&mut seq, |_| (None, false, None));
        let phases: Vec<Phase> = g.iter().map(|g| g.phase).collect();
        for p in [
            Phase::Check,
            Phase::Enable,
            Phase::Ramp,
            Phase::Settle,
            Phase::Disturbance,
            Phase::Taper,
            Phase::Disable,
            Phase::Done,
        ] {
            assert!(phases.contains(&p), "{p:?}");
        }
        assert_eq!(g.iter().filter(|g| g.nmt_stop).count(), 1);
        assert!(seq.ending().trip.is_none());
        let t = seq.timing();
        assert_eq!(
            phases.iter().filter(|p| **p == Phase::Disturbance).count() as u64,
            t.dist_cycles
        );
        // 1 s of lead-in, then 1 s of transient left out, then the evaluated periods, then
        // the 0.5 s lead-out that the window leaves out
        assert_eq!(t.dist_cycles, 4500);
        assert_eq!(t.window, (2000, 4000));
    }

    #[test]
    fn a_stop_tapers_an_estop_disables_and_nothing_re_enables() {
        let mut seq = Sequencer::new(&sine());
        let stop = Trip::new(Cause::Skipped, Action::Stop, 0);
        let estop = Trip::new(Cause::NoFrames, Action::Estop, 0);
        let g = play(&mut seq, |k| match k {
            1000 => (Some(stop), false, None),
            1050 => (Some(estop), false, None),
            1060.. => (Some(stop), false, None), // a ring-full stop after the disable
            _ => (None, false, None),
        });
        assert_eq!(g[1000].phase, Phase::Taper);
        assert_eq!(g[1000].scale, 1.0);
        assert!(g[1049].scale < 1.0 && g[1049].scale > 0.0);
        let disabled = [control_word::DISABLED; 2];
        assert_eq!(
            (g[1050].phase, g[1050].control_words),
            (Phase::Disable, disabled)
        );
        assert!(
            g[1051..]
                .iter()
                .all(|g| g.control_words == disabled && g.scale == 0.0)
        );
        let e = seq.ending();
        assert_eq!(e.trip.unwrap().cause, Cause::Skipped);
        assert_eq!(e.escalation.unwrap().cause, Cause::NoFrames);
    }

    #[test]
    fn a_stop_before_the_loop_is_closed_disables_at_once() {
        let mut seq = Sequencer::new(&sine());
        let g = play(&mut seq, |k| {
            let t = Trip::new(Cause::Skipped, Action::Stop, k);
            (if k == 3 { Some(t) } else { None }, false, None)
        });
        assert_eq!(g[3].phase, Phase::Disable);
        assert_eq!(g.last().unwrap().phase, Phase::Done);
    }

    #[test]
    fn holds_freeze_the_disturbance_are_logged_and_time_out() {
        let mut seq = Sequencer::new(&sine());
        let g = play(&mut seq, |k| (None, (1500..1700).contains(&k), None));
        let held = g.iter().filter(|g| g.phase == Phase::Hold).count();
        assert_eq!(held, 200);
        let h = seq.ending().holds;
        assert_eq!((h.count, h.cycles), (1, 200));
        assert_eq!(h.iter().next().unwrap().by, HoldBy::Operator);
        // the disturbance still plays all of its cycles
        assert_eq!(
            g.iter().filter(|g| g.phase == Phase::Disturbance).count() as u64,
            seq.timing().dist_cycles
        );
        // the operator's hold past max_hold_s ends the run as the operator's (not a limit's)
        let mut seq = Sequencer::new(&sine());
        let g = play(&mut seq, |k| (None, k > 1500, None));
        assert_eq!(seq.ending().trip.unwrap().cause, Cause::OperatorHeld);
        assert_eq!(g.last().unwrap().phase, Phase::Done);
        // a hold limit that never clears stops the run after max_hold_s
        let mut seq = Sequencer::new(&sine());
        let g = play(&mut seq, |k| {
            (None, false, (k > 1500).then_some(LimitId::ForceAbsN))
        });
        let t = seq.ending().trip.unwrap();
        assert_eq!(t.cause, Cause::HoldTimeout);
        assert_eq!(g.last().unwrap().phase, Phase::Done);
        assert_eq!(
            seq.ending().holds.iter().next().unwrap().by,
            HoldBy::Limit {
                detector: LimitId::ForceAbsN
            }
        );
    }

    #[test]
    fn start_up_waits_for_every_device_and_says_which_is_missing() {
        let mut seq = Sequencer::new(&sine());
        let mut missing = DeviceSet::default();
        missing.insert(drivers::nodes::Device::Force);
        let s = at_rest();
        let _ = NmtState::Operational;
        let mut k = 0;
        while seq.phase() != Phase::Done && k < 10_000 {
            seq.step(&SeqInputs {
                cycle: k,
                trip: None,
                readiness: Readiness {
                    not_operational: missing,
                    no_tpdo: missing,
                },
                sample: &s,
                hold_operator: false,
                hold_limit: None,
            });
            k += 1;
        }
        let t = seq.ending().trip.unwrap();
        assert_eq!(t.cycle, 2000);
        assert_eq!(
            t.to_string(),
            "startup: not operational: [force]; no TPDO for the current SYNC: [force] (stop, cycle 2000)"
        );
    }

    #[test]
    fn cycle_totals_saturate_instead_of_wrapping() {
        // a disturbance of u64::MAX cycles once wrapped the total to a few thousand cycles
        // in a release build, so the caps let an endless run through
        let t = Timing {
            ts: 1e-3,
            startup_cycles: 2000,
            enable_cycles: 500,
            ramp_cycles: 500,
            settle_cycles: 500,
            dist_cycles: u64::MAX,
            taper_cycles: 200,
            hold_release_cycles: 500,
            max_hold_cycles: 10_000,
            window: (0, u64::MAX),
        };
        assert_eq!(t.nominal_cycles(), u64::MAX);
        assert_eq!(t.worst_cycles(), u64::MAX);
        assert_eq!(cycles(1e300, 1e-3), u64::MAX);
    }

    #[test]
    fn the_gate_never_lets_a_non_finite_command_through() {
        let g = Gate {
            phase: Phase::Disturbance,
            scale: 1.0,
            control_words: [control_word::ACTIVE, control_word::HOLD],
            send: true,
            nmt_stop: false,
        };
        assert_eq!(g.apply(0, f64::NAN), 0.0);
        assert_eq!(g.apply(0, 0.5), 0.5);
        assert_eq!(
            g.apply(1, 0.5),
            0.0,
            "a valve not asked to be ACTIVE gets 0"
        );
    }

    /// The enable phase steps each valve through CiA 408's DISABLED, HOLD, ACTIVE by the
    /// state it reports (Moog's table), one state per answer, each valve on its own.
    #[test]
    fn the_enable_phase_asks_each_valve_for_its_next_state() {
        let mut seq = Sequencer::new(&sine());
        let mut s = at_rest();
        s.valve_state = [Some(ValveState::Init), Some(ValveState::Disabled)];
        let mut k = 0;
        let g = loop {
            let g = seq.step(&SeqInputs {
                cycle: k,
                trip: None,
                readiness: Readiness::default(),
                sample: &s,
                hold_operator: false,
                hold_limit: None,
            });
            k += 1;
            if g.phase == Phase::Enable || k > 100 {
                break g;
            }
        };
        assert_eq!(g.control_words, [0x0001, 0x0003]);
        s.valve_state = [Some(ValveState::Hold), Some(ValveState::Active)];
        let g = seq.step(&SeqInputs {
            cycle: k,
            trip: None,
            readiness: Readiness::default(),
            sample: &s,
            hold_operator: false,
            hold_limit: None,
        });
        assert_eq!(g.control_words, [0x0007, 0x0007]);
    }
}
