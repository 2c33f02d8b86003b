//! One run: the deterministic cycle of both bench loops as stages,
//!
//! ```text
//! cycle k:  clock  ─▶ io.sync, io.collect ─▶ Sample + Inbox                  (shell)
//!           sequencer.setpoints ─▶ controller.step ─▶ raw commands           (pure)
//!           supervisor.supervise ─▶ Option<Trip>                             (pure)
//!           sequencer.step(trip) ─▶ Gate (phase, scale, control word)        (pure)
//!           io.write(gated commands); record ─▶ ring                          (shell)
//! ```
//!
//! The cycle allocates nothing, takes no lock and does no I/O but CAN; records leave through
//! a lock-free ring. A panic in the loop is caught here, the valves are commanded safe
//! through the loop's own bus (with a SYNC so that they act on it), and the run ends.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};

use bench_config::Action;
use drivers::devices::ValveState;
use drivers::nodes::{Device, PerDevice};
use serde::Serialize;

use super::control::{ControlInputs, ControlOutputs, Controller};
use super::io::Io;
use super::record::{CycleRecord, Phase, StatusSnapshot};
use super::reference::RefPoint;
use super::sample::{Inbox, Sample, dev_index};
use super::sequencer::{Ending, Gate, Readiness, SeqInputs, Sequencer, Setpoints};
use super::spec::{LoopSpec, SelfFaults};
use super::stats::{Histogram, TimingSummary};
use super::supervisor::{Observation, Requests, Supervisor, Verdict};
use super::transport::Transport;
use super::trip::{Requester, Trip};
use bench_config::LoadPressureSource;

/// What the operator and the shell ask of the campaign in progress, shared with the loop.
#[derive(Debug, Default)]
pub struct Flags {
    /// Safe stop of the run in progress, and the end of the campaign.
    pub stop: AtomicBool,
    /// E-stop: valves to fail-safe at once.
    pub estop: AtomicBool,
    /// Freeze the disturbance profile, keep the force loop.
    pub hold: AtomicBool,
    /// Stop this run safely and go on with the next.
    pub skip: AtomicBool,
    /// The number of the last terminating signal (0: none), set by signal-hook.
    pub signal: Arc<AtomicUsize>,
    /// The operator's word after a run they held past `timeouts.max_hold_s` (an
    /// `AfterHold` as u8; 0: none yet). The campaign waits for it before the next run.
    pub after_hold: AtomicU8,
}

/// What the operator says when a run they held has ended at `timeouts.max_hold_s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum AfterHold {
    /// Go on with the next run.
    Continue = 1,
    /// Leave the next run out (recorded as skipped, never started); ask again after it.
    SkipNext = 2,
    /// End the campaign here (the next run does not start).
    Quit = 3,
}

impl AfterHold {
    /// Takes the operator's word, if there is one.
    pub fn take(flags: &Flags) -> Option<Self> {
        match flags.after_hold.swap(0, Ordering::Relaxed) {
            1 => Some(AfterHold::Continue),
            2 => Some(AfterHold::SkipNext),
            3 => Some(AfterHold::Quit),
            _ => None,
        }
    }

    /// Gives the operator's word.
    pub fn say(self, flags: &Flags) {
        flags.after_hold.store(self as u8, Ordering::Relaxed);
    }
}

impl Flags {
    /// The signal that asked for a stop, if any.
    pub fn signal(&self) -> Option<i32> {
        match self.signal.load(Ordering::Relaxed) {
            0 => None,
            n => Some(n as i32),
        }
    }
}

/// A status snapshot leaves the loop every this many cycles (50 Hz at 1 kHz).
const STATUS_EVERY: u64 = 20;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Completed,
    /// Stopped by a trip (a fault, a limit, a request) or a panic.
    Aborted,
    /// The operator skipped it (`n`): not a campaign abort.
    Skipped,
    /// The operator held it longer than `timeouts.max_hold_s`: it ended safely, invalid;
    /// not a campaign abort (the screen's campaign waits for the operator's word).
    Held,
}

/// A panic in the loop, and what the valves did about it.
#[derive(Debug, Clone, Serialize)]
pub struct Panicked {
    pub message: String,
    pub cycle: u64,
    /// The valves as the bench reports them after the disable and its SYNC, before NMT stop
    /// (in-process emulator; a real bench's valves are not read back).
    pub valves_after: Option<[ValveState; 2]>,
}

/// Everything the run measured, for the manifest and summary.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub outcome: Outcome,
    #[serde(flatten)]
    pub ending: Ending,
    /// The first time each indicating (or holding) detector left its bound.
    pub indications: Vec<Trip>,
    pub panicked: Option<Panicked>,
    pub cycles: u64,
    pub lateness: TimingSummary,
    pub compute: TimingSummary,
    pub overruns: u64,
    /// Whole periods skipped after stalls (real time), never made up in a burst.
    pub missed_periods: u64,
    pub missing_frames: PerDevice<u64>,
    /// TPDOs that arrived for an earlier SYNC, per device.
    pub late_frames: PerDevice<u64>,
    pub rejected: drivers::router::RejectCounters,
    pub send_errors: [u64; 2],
    pub bus: Vec<drivers::BusCounters>,
    /// Cycles from the detection of a fault to the first safe valve commands sent.
    pub cycles_detection_to_safe_command: Option<u64>,
    /// Cycles from the detection to NMT stop (the end of the run).
    pub cycles_detection_to_nmt_stop: Option<u64>,
    /// Cycles the loop spent in the evaluation window, and how many a whole run has.
    pub window_cycles: u64,
    pub window_cycles_expected: u64,
}

impl RunResult {
    /// A run that did nothing: one that could not start (scoring fixtures fill it in).
    pub fn nothing() -> Self {
        RunResult {
            outcome: Outcome::Aborted,
            ending: Ending {
                trip: None,
                escalation: None,
                holds: Default::default(),
            },
            indications: Vec::new(),
            panicked: None,
            cycles: 0,
            lateness: Default::default(),
            compute: Default::default(),
            overruns: 0,
            missed_periods: 0,
            missing_frames: PerDevice::splat(0),
            late_frames: PerDevice::splat(0),
            rejected: Default::default(),
            send_errors: [0; 2],
            bus: Vec::new(),
            cycles_detection_to_safe_command: None,
            cycles_detection_to_nmt_stop: None,
            window_cycles: 0,
            window_cycles_expected: 0,
        }
    }
}

/// The run's inputs that do not change during it: its spec and the shell's flags.
pub struct RunContext<'a> {
    pub spec: &'a LoopSpec,
    pub flags: &'a Flags,
    /// Set by this run's recorder when it cannot write: the run stops with that reason.
    pub writer_failed: &'a AtomicBool,
    /// Set by the process's panic hook when any thread panics.
    pub panicked: &'a AtomicBool,
}

/// Where records and snapshots go.
pub struct Sinks<'a> {
    pub records: &'a mut rtrb::Producer<CycleRecord>,
    pub status: Option<&'a mut rtrb::Producer<StatusSnapshot>>,
}

/// Runs one run to its end on `tr`, pushing one record per cycle.
pub fn run(ctx: &RunContext, tr: &mut dyn Transport, sinks: Sinks) -> RunResult {
    let mut lp = Loop::new(ctx, sinks);
    let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        lp.io.start(tr);
        while !lp.cycle(tr) {}
    }));
    if let Err(p) = caught {
        lp.after_panic(tr, p);
    }
    lp.finish(tr)
}

/// The loop's state: the stages, the sinks and the statistics.
struct Loop<'a> {
    ctx: &'a RunContext<'a>,
    sinks: Sinks<'a>,
    io: Io,
    sup: Supervisor,
    seq: Sequencer,
    ctl: Option<Controller>,
    sample: Sample,
    k: u64,
    schedule: super::thread::Schedule,
    missed_periods: u64,
    lat: Histogram,
    comp: Histogram,
    overruns: u64,
    last_overrun: bool,
    ring_full: bool,
    missing: PerDevice<u64>,
    /// Each limit's first, the overruns', the valves' first flags and EMCY warnings.
    indications: [Option<Trip>; 16],
    to_safe: Option<u64>,
    to_stop: Option<u64>,
    window_cycles: u64,
    faults: SelfFaults,
    panicked: Option<Panicked>,
}

impl<'a> Loop<'a> {
    fn new(ctx: &'a RunContext<'a>, sinks: Sinks<'a>) -> Self {
        let spec = ctx.spec;
        Self {
            ctx,
            sinks,
            io: Io::new(spec.io),
            sup: Supervisor::new(spec.supervisor),
            seq: Sequencer::new(&spec.sequencer),
            // validated by `check`, which builds every mode's controller; if it still fails
            // the run cannot close its loop and stops in start-up
            ctl: Controller::with_model(&spec.control, spec.mode, &spec.model).ok(),
            sample: Sample {
                p_s_pa: spec.control.plant.p_s_pa,
                ..Default::default()
            },
            k: 0,
            schedule: super::thread::Schedule::new(
                super::thread::now_ns(),
                (spec.period_s() * 1e9) as u64,
            ),
            missed_periods: 0,
            lat: Histogram::default(),
            comp: Histogram::default(),
            overruns: 0,
            last_overrun: false,
            ring_full: false,
            missing: PerDevice::splat(0),
            indications: [None; 16],
            to_safe: None,
            to_stop: None,
            window_cycles: 0,
            faults: spec.self_faults,
            panicked: None,
        }
    }

    /// One cycle; true when the run is done.
    fn cycle(&mut self, tr: &mut dyn Transport) -> bool {
        let k = self.k;
        if self.faults.panic_at == Some(k) {
            panic!("injected controller panic at cycle {k} (fault injection)");
        }
        let (start_ns, lateness_us, missed) = self.wait();
        self.io.sync(tr, k);
        let need = self.io.due(k, &self.sup.nmt());
        let inbox = self.io.collect(tr, k, start_ns, need, &mut self.sample);
        let c_start = super::thread::now_ns();
        let sp = self.seq.setpoints(k);
        let r = sp
            .dist_t_s
            .map_or(RefPoint::default(), |t| self.ctx.spec.trajectory.at(t));
        let v_ref = if sp.advancing { r.v_m_s } else { 0.0 };
        let out = self.control(&sp, r, v_ref);
        let verdict = self.supervise(tr, &inbox, &sp, &out, v_ref);
        let gate = self.sequence(&inbox, &verdict);
        let sent = [gate.apply(0, out.u_t_v), gate.apply(1, out.u_d_v)];
        self.io.write(tr, k, &gate, sent);
        self.note_safety(&gate, sent);
        let missing = self.count_missing(&inbox, &gate);
        self.window_cycles += sp.window as u64;
        let mut rec = self.record(k, &gate, &sp, r, &out, sent, lateness_us, &verdict, missing);
        rec.missed_periods = missed;
        self.ring_full |= self.sinks.records.push(rec).is_err();
        self.stall(k);
        self.timing(c_start);
        self.snapshot(tr, &gate, &verdict);
        self.k += 1;
        gate.phase == Phase::Done
    }

    /// Real time: sleeps to the cycle's absolute deadline; returns it and the lateness.
    /// Real time: sleeps to the cycle's absolute deadline; returns it, the lateness and the
    /// periods skipped after a stall.
    fn wait(&mut self) -> (u64, f64, u32) {
        if self.ctx.spec.lockstep {
            return (0, 0.0, 0);
        }
        super::thread::sleep_until_ns(self.schedule.next_ns());
        let t = self.schedule.arrive(super::thread::now_ns());
        self.lat.add(t.lateness_ns);
        self.missed_periods += t.missed;
        (
            t.deadline_ns,
            t.lateness_ns as f64 / 1e3,
            t.missed.min(u32::MAX as u64) as u32,
        )
    }

    fn control(&mut self, sp: &Setpoints, r: RefPoint, v_ref: f64) -> ControlOutputs {
        let s = &self.sample;
        let k = &self.ctx.spec.control.plant;
        let inp = ControlInputs {
            force_ref_n: sp.force_ref_n,
            force_n: s.force_n,
            x_d_ref_m: r.x_m,
            v_d_ref_m_s: v_ref,
            x_d_m: s.x_d_m,
            x_t_m: s.x_t_m,
            v_t_m_s: s.v_t_m_s,
            p_l_t_pa: match self.ctx.spec.load_pressure {
                LoadPressureSource::Measured => s.p_a_t_pa - s.p_b_t_pa,
                LoadPressureSource::Force => s.force_n / k.a_p_m2,
            },
            p_l_d_pa: s.p_a_d_pa - s.p_b_d_pa,
            p_s_pa: s.p_s_pa,
            closed: sp.closed,
        };
        let mut out = self
            .ctl
            .as_mut()
            .map_or(ControlOutputs::default(), |c| c.step(&inp));
        if let (Some(inj), Some(t), true) = (self.ctx.spec.injection, sp.dist_t_s, sp.closed) {
            let limit_v = self.ctx.spec.control.force_loop.output_limit_v;
            out.u_t_v = (out.u_t_v + inj.at(t)).clamp(-limit_v, limit_v);
        }
        out
    }

    fn requests(&self) -> Requests {
        let f = self.ctx.flags;
        let get = |a: &AtomicBool| a.load(Ordering::Relaxed);
        let estop = if get(&f.estop) {
            Some(Requester::Operator)
        } else if get(self.ctx.panicked) {
            Some(Requester::Panic)
        } else {
            None
        };
        let stop = match f.signal() {
            Some(signal) => Some(Requester::Signal { signal }),
            None if get(&f.stop) => Some(Requester::Operator),
            None => None,
        };
        Requests {
            stop,
            estop,
            skip: get(&f.skip),
            writer_failed: get(self.ctx.writer_failed),
            ring_full: self.ring_full,
        }
    }

    fn supervise(
        &mut self,
        tr: &mut dyn Transport,
        inbox: &Inbox,
        sp: &Setpoints,
        out: &ControlOutputs,
        v_ref: f64,
    ) -> Verdict {
        let bus_off =
            [0, 1].map(|b| b < tr.bus_count() && tr.state(b) == drivers::BusState::BusOff);
        let v = self.sup.supervise(&Observation {
            cycle: self.k,
            phase: self.seq.phase(),
            sample: &self.sample,
            inbox,
            command_v: [out.u_t_v, out.u_d_v],
            force_ref_n: sp.force_ref_n,
            moving: v_ref.abs() > 1e-3,
            bus_off,
            send_failed: self.io.send_failed,
            overrun: self.last_overrun,
            requests: self.requests(),
        });
        for t in [
            v.first_indication,
            v.overrun_indication,
            v.device_indication,
        ]
        .into_iter()
        .flatten()
        {
            if let Some(slot) = self.indications.iter_mut().find(|s| s.is_none()) {
                *slot = Some(t);
            }
        }
        v
    }

    fn sequence(&mut self, inbox: &Inbox, v: &Verdict) -> Gate {
        let mut ready = Readiness::default();
        for d in Device::ALL {
            let i = dev_index(d);
            if self.sup.nmt()[i] != Some(drivers::canopen::NmtState::Operational) {
                ready.not_operational.insert(d);
            }
            if !inbox.got[i] && d != Device::Supply {
                ready.no_tpdo.insert(d);
            }
        }
        if self.ctl.is_none() {
            ready.not_operational.insert(Device::ValveT);
        }
        self.seq.step(&SeqInputs {
            cycle: self.k,
            trip: v.trip,
            readiness: ready,
            sample: &self.sample,
            hold_operator: self.ctx.flags.hold.load(Ordering::Relaxed),
            hold_limit: v.hold,
        })
    }

    /// Cycles from the detection to safe commands and to NMT stop.
    fn note_safety(&mut self, gate: &Gate, sent: [f64; 2]) {
        let Some(d) = self.seq.ending().trip.map(|t| t.cycle) else {
            return;
        };
        if self.to_safe.is_none() && (!gate.any_active() || sent == [0.0, 0.0]) {
            self.to_safe = Some(self.k - d);
        }
        if gate.nmt_stop {
            self.to_stop.get_or_insert(self.k - d);
        }
    }

    /// Counts the due TPDOs that did not arrive (after start-up); returns this cycle's.
    fn count_missing(&mut self, inbox: &Inbox, gate: &Gate) -> u32 {
        if gate.phase == Phase::Startup {
            return 0;
        }
        let supply_due = self.k.is_multiple_of(drivers::devices::SUPPLY_SYNC_DIVIDER);
        let mut n = 0;
        for d in Device::ALL {
            let i = dev_index(d);
            if !inbox.got[i] && (d != Device::Supply || supply_due) {
                self.missing[i] += 1;
                n += 1;
            }
        }
        n
    }

    #[allow(clippy::too_many_arguments)]
    fn record(
        &self,
        k: u64,
        gate: &Gate,
        sp: &Setpoints,
        r: RefPoint,
        out: &ControlOutputs,
        sent: [f64; 2],
        lateness_us: f64,
        v: &Verdict,
        missing: u32,
    ) -> CycleRecord {
        let s = &self.sample;
        CycleRecord {
            cycle: k,
            time_s: k as f64 * self.ctx.spec.period_s(),
            phase: gate.phase,
            window: sp.window,
            force_ref_n: sp.force_ref_n,
            force_n: s.force_n,
            force_error_n: sp.force_ref_n - s.force_n,
            x_d_ref_m: r.x_m,
            x_d_m: s.x_d_m,
            x_t_m: s.x_t_m,
            p_a_t_pa: s.p_a_t_pa,
            p_b_t_pa: s.p_b_t_pa,
            p_a_d_pa: s.p_a_d_pa,
            p_b_d_pa: s.p_b_d_pa,
            p_s_pa: s.p_s_pa,
            u_t_v: sent[0],
            u_d_v: sent[1],
            u_pid_v: out.u_pid_v,
            u_cf1_v: out.u_cf1_v,
            u_cf2_v: out.u_cf2_v,
            u_ff_v: out.u_ff_v,
            kp_gain: out.kp_gain,
            k_adapt_pa: out.k_adapt_pa,
            lateness_us,
            limit_tripped: v.limit_tripped,
            missing_frames: missing,
            missed_periods: 0,
        }
    }

    /// The `controller_stall` fault: the cycle takes longer (bounded by validation, and
    /// cut short by a stop or e-stop request).
    fn stall(&self, k: u64) {
        let Some(f) = self.faults.stall else { return };
        if !f.active(k as f64 * self.ctx.spec.period_s()) {
            return;
        }
        let until = super::thread::now_ns() + (f.value.unwrap_or(2000.0) * 1e3) as u64;
        while super::thread::now_ns() < until {
            let r = self.requests();
            if r.stop.is_some() || r.estop.is_some() {
                break;
            }
            std::hint::spin_loop();
        }
    }

    fn timing(&mut self, c_start: u64) {
        let c_end = super::thread::now_ns();
        self.comp.add(c_end.saturating_sub(c_start));
        self.last_overrun = !self.ctx.spec.lockstep && self.schedule.overran(c_end);
        self.overruns += self.last_overrun as u64;
    }

    fn snapshot(&mut self, tr: &mut dyn Transport, gate: &Gate, v: &Verdict) {
        if self.sinks.status.is_none()
            || !(self.k.is_multiple_of(STATUS_EVERY) || gate.phase == Phase::Done)
        {
            return;
        }
        let mut snap = StatusSnapshot {
            cycle: self.k,
            phase: gate.phase,
            holding: self.seq.holding(),
            lockstep: self.ctx.spec.lockstep,
            rate_hz: self.ctx.spec.rate_hz,
            lateness: self.lat.summary(),
            compute: self.comp.summary(),
            overruns: self.overruns,
            buses: tr.bus_count().min(2) as u8,
            bus: [drivers::BusCounters::default(); 2],
            bus_state: [drivers::BusState::ErrorActive; 2],
            rejected: self.io.rejected,
            valve_state: self.sample.valve_state,
            nmt: self.sup.nmt(),
            heartbeat_age_cycles: self.sup.heartbeat_age(self.k),
            limit_tripped: v.limit_tripped,
            trip: self.seq.ending().trip,
        };
        for b in 0..tr.bus_count().min(2) {
            snap.bus[b] = tr.counters(b);
            snap.bus_state[b] = tr.state(b);
        }
        if let Some(st) = self.sinks.status.as_deref_mut() {
            // a full status ring only means the screen is behind: it misses a snapshot
            let _ = st.push(snap);
        }
    }

    /// After a panic in the cycle: safe commands on the loop's own bus and what the valves
    /// report afterwards.
    fn after_panic(&mut self, tr: &mut dyn Transport, p: Box<dyn std::any::Any + Send>) {
        self.io.disable_now(tr, self.k);
        let valves_after = tr.valve_states();
        self.io.nmt_stop_all(tr);
        let message = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "panic".into());
        self.panicked = Some(Panicked {
            message,
            cycle: self.k,
            valves_after,
        });
    }

    fn finish(self, tr: &mut dyn Transport) -> RunResult {
        let ending = *self.seq.ending();
        let outcome = match (ending.trip.map(|t| t.cause), &self.panicked) {
            (_, Some(_)) => Outcome::Aborted,
            (None, None) => Outcome::Completed,
            (Some(super::trip::Cause::Skipped), None) => Outcome::Skipped,
            (Some(super::trip::Cause::OperatorHeld), None) => Outcome::Held,
            _ => Outcome::Aborted,
        };
        RunResult {
            outcome,
            ending,
            indications: self.indications.iter().flatten().copied().collect(),
            panicked: self.panicked,
            cycles: self.k,
            lateness: self.lat.summary(),
            compute: self.comp.summary(),
            overruns: self.overruns,
            missed_periods: self.missed_periods,
            missing_frames: self.missing,
            late_frames: self.io.late_frames,
            rejected: self.io.rejected,
            send_errors: self.io.send_errors,
            bus: (0..tr.bus_count()).map(|b| tr.counters(b)).collect(),
            cycles_detection_to_safe_command: self.to_safe,
            cycles_detection_to_nmt_stop: self.to_stop,
            window_cycles: self.window_cycles,
            window_cycles_expected: self.seq.timing().window_cycles(),
        }
    }
}

/// Whether a trip stops the run (for the TUI and tests).
pub fn stops(t: &Trip) -> bool {
    t.action >= Action::Stop
}
