//! One run: the deterministic cycle of both bench loops over a `Transport`, with the
//! start-up / shut-down sequence, limits and watchdogs. The cycle allocates nothing, takes no
//! lock and does no I/O but CAN; records leave through a lock-free ring.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use drivers::canopen::{self, NmtCommand, NmtState};
use drivers::devices::{SUPPLY_SYNC_DIVIDER, ValveCommand, ValveState, control_word};
use drivers::nodes::{BusMap, Device, NodeIds};
use drivers::router::{ControllerRouter, RejectCounters, ToController};
use serde::Serialize;

use crate::config::{Action, BenchConfig, LIMIT_NAMES, Limit};
use crate::control::{ControlInputs, Controller};
use crate::profile::RunSpec;
use crate::record::{CycleRecord, Phase, StatusSnapshot};
use crate::reference::Trajectory;
use crate::stats::{Histogram, TimingSummary};
use crate::transport::Transport;

/// Set by SIGINT / SIGTERM (a signal handler can only reach a static); the loop turns it
/// into a `stop`.
pub static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);
/// Set by the panic hook; the loop (if it still runs) turns it into an `estop`.
pub static ESTOP_REQUESTED: AtomicBool = AtomicBool::new(false);

/// What the operator asks of the campaign in progress (the TUI's keys), shared with the loop.
#[derive(Debug, Default)]
pub struct Requests {
    /// Safe stop of the run in progress, and the end of the campaign.
    pub stop: AtomicBool,
    /// E-stop: valves to fail-safe at once.
    pub estop: AtomicBool,
    /// Freeze the disturbance profile, keep the force loop.
    pub hold: AtomicBool,
    /// Stop this run safely and go on with the next.
    pub skip: AtomicBool,
}

/// A status snapshot leaves the loop every this many cycles (50 Hz at 1 kHz).
const STATUS_EVERY: u64 = 20;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trip {
    pub source: String,
    pub action: Action,
    pub value: f64,
    pub cycle: u64,
}

/// Everything the run measured, for the manifest and summary.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    pub completed: bool,
    pub reason: Option<String>,
    pub trip: Option<Trip>,
    pub indications: Vec<Trip>,
    pub cycles: u64,
    pub lateness: TimingSummary,
    pub compute: TimingSummary,
    pub overruns: u64,
    pub missing_frames: [u64; 6],
    /// TPDOs that arrived for an earlier SYNC, per device.
    pub late_frames: [u64; 6],
    pub rejected: RejectCounters,
    pub bus: Vec<drivers::BusCounters>,
    /// Cycles from the detection of a fault to the first safe valve commands sent.
    pub cycles_detection_to_safe_command: Option<u64>,
    /// Cycles from the detection to NMT stop (the end of the run).
    pub cycles_detection_to_nmt_stop: Option<u64>,
    /// The operator skipped this run (`n`): not a campaign abort.
    pub skipped: bool,
}

/// Precompiled limit detectors (order of `LIMIT_NAMES`).
type Limits = [Option<Limit>; 8];

fn compile_limits(map: &std::collections::BTreeMap<String, Limit>) -> Limits {
    let mut l = [None; 8];
    for (i, n) in LIMIT_NAMES.iter().enumerate() {
        l[i] = map.get(*n).copied();
    }
    l
}

fn check_limit(l: &Option<Limit>, v: f64) -> bool {
    l.is_some_and(|l| l.max.is_some_and(|m| v > m) || l.min.is_some_and(|m| v < m))
}

/// Latest decoded measurements.
#[derive(Debug, Clone, Copy, Default)]
struct Sample {
    force_n: f64,
    x_t_m: f64,
    x_d_m: f64,
    p_a_t: f64,
    p_b_t: f64,
    p_a_d: f64,
    p_b_d: f64,
    p_s: f64,
    valve_state: [Option<ValveState>; 2],
}

const DEVS: [Device; 6] = Device::ALL;

/// The run's inputs that do not change during it.
pub struct RunContext<'a> {
    pub cfg: &'a BenchConfig,
    pub spec: &'a RunSpec,
    pub limits: &'a std::collections::BTreeMap<String, Limit>,
    pub lockstep: bool,
    pub map: BusMap,
    pub requests: &'a Requests,
    /// Set by this run's recorder when it cannot write: the run stops with that reason.
    pub writer_failed: &'a AtomicBool,
}

/// Runs one run to its end on `tr`, pushing one record per cycle into `ring`.
pub fn run(
    ctx: &RunContext,
    tr: &mut dyn Transport,
    ring: &mut rtrb::Producer<CycleRecord>,
    mut status: Option<&mut rtrb::Producer<StatusSnapshot>>,
) -> RunResult {
    let cfg = ctx.cfg;
    let ts = cfg.period_s();
    let nodes: NodeIds = cfg.nodes;
    let router = ControllerRouter { nodes };
    let traj = Trajectory::new(&ctx.spec.disturbance).expect("validated by check");
    let mut ctl = Controller::new(cfg, ctx.spec.mode).expect("validated by check");
    let limits = compile_limits(ctx.limits);
    let buses = tr.bus_count();
    let period_ns = (ts * 1e9) as u64;
    let win = window(&traj);

    let mut res = RunResult {
        completed: false,
        reason: None,
        trip: None,
        indications: Vec::with_capacity(LIMIT_NAMES.len()),
        cycles: 0,
        lateness: TimingSummary::default(),
        compute: TimingSummary::default(),
        overruns: 0,
        missing_frames: [0; 6],
        late_frames: [0; 6],
        rejected: RejectCounters::default(),
        bus: Vec::new(),
        cycles_detection_to_safe_command: None,
        cycles_detection_to_nmt_stop: None,
        skipped: false,
    };
    let mut lat = Histogram::default();
    let mut comp = Histogram::default();
    let mut s = Sample {
        p_s: cfg.plant_constants.p_s_pa,
        ..Default::default()
    };
    let mut phase = Phase::Startup;
    let mut phase_start = 0u64;
    let mut last_tpdo = [0u64; 6];
    let mut last_hb: [Option<u64>; 6] = [None; 6];
    let mut nmt: [Option<NmtState>; 6] = [None; 6];
    let mut stale = [0u32; 6];
    let mut silent_cycles = 0u32;
    let mut force_ref = 0.0;
    let mut ramp_from = 0.0;
    let mut dist_t = 0.0; // time into the disturbance (frozen while holding)
    let mut holding;
    let mut taper_from = 1.0;
    let mut prev_force = 0.0;
    let mut overruns = crate::watch::OverrunWatch::new(cfg.timeouts.overrun_burst, 1000);
    let overrun_watch_on = cfg.timeouts.overrun_burst > 0;
    let mut overrun_burst = false;
    let mut stuck_force = crate::watch::StuckWatch::new(cfg.timeouts.stuck_cycles);
    let mut stuck_pos_d = crate::watch::StuckWatch::new(cfg.timeouts.stuck_cycles);
    let mut hold_until: Option<u64> = None;
    let hold_release_cycles = (cfg.timeouts.hold_release_s / ts).ceil() as u64;
    let mut moving = false;
    let mut detection_cycle: Option<u64> = None;
    let mut indicated = [false; 8];
    let hb_every = (cfg.timeouts.heartbeat_period_s / ts).round().max(1.0) as u64;
    let hb_timeout_cycles = (cfg.timeouts.heartbeat_timeout_s / ts).ceil() as u64;
    let startup_cycles = (cfg.timeouts.startup_timeout_s / ts).ceil() as u64;
    let enable_cycles = (cfg.sequence.enable_timeout_s / ts).ceil() as u64;
    let ramp_cycles = (cfg.sequence.ramp_s / ts).ceil().max(1.0) as u64;
    let settle_cycles = ((ctx.spec.settle_s + ctx.spec.preload_s) / ts).ceil() as u64;
    let dist_cycles = (traj.duration_s() / ts).ceil() as u64;
    let taper_cycles = (cfg.sequence.taper_s / ts).ceil().max(1.0) as u64;
    let rx_wait = if ctx.lockstep {
        Duration::from_secs_f64(cfg.loop_.lockstep_rx_timeout_s)
    } else {
        Duration::from_secs_f64(ts * cfg.loop_.rx_deadline_fraction)
    };
    // Fault injection on the controller itself: a panic at a given bench time.
    let panic_at = ctx
        .spec
        .faults
        .iter()
        .find(|f| f.kind == vcan_sim::faults::FaultKind::ControllerPanic)
        .map(|f| (f.at_s / ts).round() as u64);
    let stall = ctx
        .spec
        .faults
        .iter()
        .find(|f| f.kind == vcan_sim::faults::FaultKind::ControllerStall)
        .copied();
    let t0 = crate::rt::now_ns();

    // Reset every node (the emulator power-cycles the bench on it), then start them all,
    // before the first SYNC.
    for b in 0..buses {
        let _ = tr.send(b, &canopen::nmt_frame(NmtCommand::ResetNode, 0));
        let _ = tr.send(b, &canopen::nmt_frame(NmtCommand::Start, 0));
    }

    let mut cycle = 0u64;
    loop {
        if panic_at == Some(cycle) {
            panic!("injected controller panic at cycle {cycle} (fault injection)");
        }
        // ---- timing ----
        let mut lateness_us = 0.0;
        if !ctx.lockstep {
            let deadline = t0 + cycle * period_ns;
            crate::rt::sleep_until_ns(deadline);
            let late = crate::rt::now_ns().saturating_sub(deadline);
            lat.add(late);
            lateness_us = late as f64 / 1e3;
        }
        let sync = canopen::sync_counter(cycle);
        for b in 0..buses {
            let _ = tr.send(b, &canopen::sync_frame(sync));
        }
        // ---- collect the TPDO set ----
        let supply_due = cycle.is_multiple_of(SUPPLY_SYNC_DIVIDER);
        let mut got = [false; 6];
        let deadline = Instant::now() + rx_wait;
        let mut frames_this_cycle = 0u32;
        loop {
            let need = DEVS.iter().enumerate().any(|(i, d)| {
                !got[i]
                    && (*d != Device::Supply || supply_due)
                    && (ctx.lockstep || nmt[i] == Some(NmtState::Operational))
            });
            // Lock-step waits for every due TPDO (deterministic whatever the transport); real
            // time only for the devices known to be operational. With the set complete, only
            // drain what is already there.
            let until = if need { deadline } else { Instant::now() };
            match tr.recv_until(until) {
                Ok(Some((_, rx))) => {
                    frames_this_cycle += 1;
                    match router.decode(&rx.frame, sync) {
                        Ok(m) => apply(
                            m,
                            &mut s,
                            &mut got,
                            &mut last_hb,
                            &mut nmt,
                            cycle,
                            &mut res,
                            &mut detection_cycle,
                        ),
                        Err(r) => {
                            res.rejected.count(r);
                            if r == drivers::router::RejectReason::StaleSync
                                && let Some(i) =
                                    DEVS.iter().position(|&d| nodes.tpdo(d) == rx.frame.id)
                            {
                                res.late_frames[i] += 1;
                            }
                        }
                    }
                }
                Ok(None) => break,
                Err(_) => break,
            }
        }
        // Compute time: from the complete TPDO set to the RPDOs sent and the record pushed.
        let c_start = crate::rt::now_ns();
        silent_cycles = if frames_this_cycle == 0 {
            silent_cycles + 1
        } else {
            0
        };
        let mut missing = 0u32;
        for (i, d) in DEVS.iter().enumerate() {
            let due = *d != Device::Supply || supply_due;
            if got[i] {
                last_tpdo[i] = cycle;
                stale[i] = 0;
            } else if due && phase != Phase::Startup {
                stale[i] += 1;
                missing += 1;
                res.missing_frames[i] += 1;
            }
        }

        // ---- watchdogs and operator requests ----
        let mut trip: Option<Trip> = None;
        let mk = |source: &str, action: Action, value: f64| {
            Some(Trip {
                source: source.to_string(),
                action,
                value,
                cycle,
            })
        };
        if res.trip.is_none() && phase != Phase::Startup {
            if silent_cycles >= cfg.timeouts.tpdo_stale_cycles {
                trip = mk(
                    "watchdog: no frames from the bench (emulator or bus dead)",
                    Action::Estop,
                    silent_cycles as f64,
                );
            }
            for (i, d) in DEVS.iter().enumerate() {
                let limit = if *d == Device::Supply {
                    cfg.timeouts.tpdo_stale_cycles as u64 * SUPPLY_SYNC_DIVIDER
                } else {
                    cfg.timeouts.tpdo_stale_cycles as u64
                };
                if trip.is_none() && cycle.saturating_sub(last_tpdo[i]) >= limit {
                    trip = mk(
                        watchdog_name(*d, "tpdo"),
                        Action::Estop,
                        (cycle - last_tpdo[i]) as f64,
                    );
                }
                if trip.is_none()
                    && last_hb[i].is_none_or(|h| cycle.saturating_sub(h) > hb_timeout_cycles)
                {
                    trip = mk(
                        watchdog_name(*d, "heartbeat"),
                        Action::Estop,
                        last_hb[i].map_or(f64::INFINITY, |h| (cycle - h) as f64 * ts),
                    );
                }
            }
            for i in 0..2 {
                if trip.is_none() && matches!(s.valve_state[i], Some(ValveState::Fault)) {
                    trip = mk(
                        if i == 0 {
                            "valve_t: FAULT state"
                        } else {
                            "valve_d: FAULT state"
                        },
                        Action::Estop,
                        0.0,
                    );
                }
            }
            if trip.is_none()
                && let Some(c) = detection_cycle
                && c == cycle
            {
                let what = res.reason.clone().unwrap_or_else(|| "EMCY".into());
                trip = mk(&what, Action::Estop, 0.0);
            }
            for b in 0..buses {
                if trip.is_none() && tr.state(b) == drivers::BusState::BusOff {
                    trip = mk("bus-off", Action::Estop, b as f64);
                }
            }
            if trip.is_none() && overrun_burst {
                trip = mk(
                    "overrun burst",
                    Action::Stop,
                    cfg.timeouts.overrun_burst as f64,
                );
            }
            let closed_phase = matches!(
                phase,
                Phase::Ramp | Phase::Settle | Phase::Disturbance | Phase::Taper
            );
            if stuck_force.sample(s.force_n, closed_phase && got[2]) && trip.is_none() {
                trip = mk("watchdog: force sensor stuck", Action::Estop, s.force_n);
            }
            if stuck_pos_d.sample(s.x_d_m, moving && got[4]) && trip.is_none() {
                trip = mk(
                    "watchdog: position_d sensor stuck while moving",
                    Action::Estop,
                    s.x_d_m,
                );
            }
            if trip.is_none()
                && (STOP_REQUESTED.load(Ordering::Relaxed)
                    || ctx.requests.stop.load(Ordering::Relaxed))
            {
                trip = mk(
                    "stop requested (SIGINT/SIGTERM or the operator)",
                    Action::Stop,
                    0.0,
                );
            }
            if trip.is_none()
                && (ESTOP_REQUESTED.load(Ordering::Relaxed)
                    || ctx.requests.estop.load(Ordering::Relaxed))
            {
                trip = mk("e-stop", Action::Estop, 0.0);
            }
            if trip.is_none() && ctx.writer_failed.load(Ordering::Relaxed) {
                trip = mk("the log writer failed", Action::Stop, 0.0);
            }
            if trip.is_none() && ctx.requests.skip.load(Ordering::Relaxed) {
                trip = mk("skipped by the operator", Action::Stop, 0.0);
                res.skipped = true;
            }
        }

        // ---- limits ----
        let mut limit_tripped = -1i32;
        let force_rate = (s.force_n - prev_force) / ts;
        prev_force = s.force_n;
        if matches!(
            phase,
            Phase::Ramp | Phase::Settle | Phase::Disturbance | Phase::Taper
        ) {
            let vals = [
                s.force_n.abs(),
                (force_ref - s.force_n).abs(),
                s.x_t_m.abs(),
                s.x_d_m.abs(),
                s.p_a_t.max(s.p_b_t).max(s.p_a_d).max(s.p_b_d),
                s.p_s,
                0.0,
                force_rate.abs(),
            ];
            for (i, l) in limits.iter().enumerate() {
                if check_limit(l, vals[i]) {
                    let l = l.expect("limit");
                    limit_tripped = i as i32;
                    if l.action == Action::Indicate || l.action == Action::Hold {
                        if !indicated[i] && res.indications.len() < res.indications.capacity() {
                            indicated[i] = true;
                            res.indications.push(Trip {
                                source: LIMIT_NAMES[i].to_string(),
                                action: l.action,
                                value: vals[i],
                                cycle,
                            });
                        }
                        if l.action == Action::Hold {
                            hold_until = Some(cycle + hold_release_cycles);
                        }
                    } else if trip.is_none() && res.trip.is_none() {
                        trip = mk(LIMIT_NAMES[i], l.action, vals[i]);
                    }
                }
            }
        }
        if let Some(t) = trip.take() {
            detection_cycle.get_or_insert(cycle);
            taper_from = if phase == Phase::Taper {
                taper_from * (1.0 - (cycle - phase_start) as f64 / taper_cycles as f64)
            } else {
                1.0
            };
            phase = if t.action == Action::Estop
                || matches!(phase, Phase::Startup | Phase::Check | Phase::Enable)
            {
                Phase::Disable
            } else {
                Phase::Taper
            };
            phase_start = cycle;
            res.reason = Some(format!(
                "{} ({}, value {}, cycle {})",
                t.source,
                action_name(t.action),
                t.value,
                t.cycle
            ));
            res.trip = Some(t);
        }

        // ---- sequence ----
        let since = cycle - phase_start;
        let next = |p: Phase, ps: &mut u64| {
            *ps = cycle;
            p
        };
        phase = match phase {
            Phase::Startup => {
                let all_op = nmt.iter().all(|n| *n == Some(NmtState::Operational));
                let all_tpdo = DEVS
                    .iter()
                    .enumerate()
                    .all(|(i, d)| got[i] || *d == Device::Supply);
                if all_op && all_tpdo && cycle >= SUPPLY_SYNC_DIVIDER {
                    next(Phase::Check, &mut phase_start)
                } else if since >= startup_cycles {
                    let not_op: Vec<&str> = DEVS
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| nmt[*i] != Some(NmtState::Operational))
                        .map(|(_, d)| d.name())
                        .collect();
                    let no_tpdo: Vec<&str> = DEVS
                        .iter()
                        .enumerate()
                        .filter(|(i, d)| !got[*i] && **d != Device::Supply)
                        .map(|(_, d)| d.name())
                        .collect();
                    res.reason = Some(format!(
                        "startup: after {} s not operational: [{}]; no TPDO for the current SYNC: [{}]",
                        cfg.timeouts.startup_timeout_s,
                        not_op.join(", "),
                        no_tpdo.join(", ")
                    ));
                    next(Phase::Done, &mut phase_start)
                } else {
                    Phase::Startup
                }
            }
            Phase::Check => match plausibility(&s, cfg) {
                Ok(()) => next(Phase::Enable, &mut phase_start),
                Err(e) => {
                    res.reason = Some(format!("plausibility check: {e}"));
                    next(Phase::Disable, &mut phase_start)
                }
            },
            Phase::Enable => {
                if s.valve_state.iter().all(|v| *v == Some(ValveState::Active)) {
                    ramp_from = s.force_n;
                    next(Phase::Ramp, &mut phase_start)
                } else if since >= enable_cycles {
                    res.reason = Some(format!(
                        "enable: valves not ACTIVE after {} s: {:?}",
                        cfg.sequence.enable_timeout_s, s.valve_state
                    ));
                    next(Phase::Disable, &mut phase_start)
                } else {
                    Phase::Enable
                }
            }
            Phase::Ramp if since >= ramp_cycles => next(Phase::Settle, &mut phase_start),
            Phase::Settle if since >= settle_cycles => next(Phase::Disturbance, &mut phase_start),
            Phase::Disturbance if dist_t >= dist_cycles as f64 * ts => {
                taper_from = 1.0;
                next(Phase::Taper, &mut phase_start)
            }
            Phase::Taper if since >= taper_cycles => next(Phase::Disable, &mut phase_start),
            Phase::Disable if since >= 3 => {
                for b in 0..buses {
                    let _ = tr.send(b, &canopen::nmt_frame(NmtCommand::Stop, 0));
                }
                if res.reason.is_none() {
                    res.completed = true;
                }
                if let Some(d) = detection_cycle {
                    res.cycles_detection_to_nmt_stop.get_or_insert(cycle - d);
                }
                next(Phase::Done, &mut phase_start)
            }
            p => p,
        };
        let since = cycle - phase_start;

        let limit_hold = hold_until.is_some_and(|c| cycle < c);
        holding = limit_hold || ctx.requests.hold.load(Ordering::Relaxed);
        // ---- references ----
        let target = ctx.spec.force_setpoint.initial();
        let (closed, scale, control) = match phase {
            Phase::Startup | Phase::Check | Phase::Done => (false, 0.0, 0),
            Phase::Enable => (false, 0.0, control_word::ENABLE),
            Phase::Ramp => {
                let k = (since as f64 / ramp_cycles as f64).min(1.0);
                force_ref = ramp_from + k * (target - ramp_from);
                (true, 1.0, control_word::ENABLE)
            }
            Phase::Settle => {
                force_ref = target;
                (true, 1.0, control_word::ENABLE)
            }
            Phase::Disturbance => {
                if !holding {
                    dist_t += ts;
                }
                force_ref = ctx.spec.force_setpoint.at(dist_t);
                (true, 1.0, control_word::ENABLE)
            }
            Phase::Taper => (
                true,
                taper_from * (1.0 - since as f64 / taper_cycles as f64).max(0.0),
                control_word::ENABLE,
            ),
            Phase::Disable => (false, 0.0, 0),
        };
        let r = if matches!(phase, Phase::Disturbance | Phase::Taper) {
            traj.at(dist_t)
        } else {
            Default::default()
        };
        let v_ref = if phase == Phase::Disturbance && !holding {
            r.v_m_s
        } else {
            0.0
        };
        moving = v_ref.abs() > 1e-3;
        let inp = ControlInputs {
            force_ref_n: force_ref,
            force_n: s.force_n,
            x_d_ref_m: r.x_m,
            v_d_ref_m_s: v_ref,
            x_d_m: s.x_d_m,
            p_l_t_pa: match cfg.gcf1.load_pressure {
                crate::config::LoadPressureSource::Measured => s.p_a_t - s.p_b_t,
                crate::config::LoadPressureSource::Force => s.force_n / cfg.plant_constants.a_p_m2,
            },
            p_l_d_pa: s.p_a_d - s.p_b_d,
            p_s_pa: s.p_s,
            output_scale: scale,
            closed,
        };
        let out = ctl.step(&inp);

        // ---- commands ----
        if phase != Phase::Done {
            let map = ctx.map;
            for (d, u) in [(Device::ValveT, out.u_t_v), (Device::ValveD, out.u_d_v)] {
                if let Ok(f) = (ValveCommand {
                    control,
                    spool_cmd_v: u,
                })
                .encode(nodes.rpdo(d))
                {
                    let _ = tr.send(map.of(d), &f);
                }
            }
            // The first cycle after a detection whose commands are safe: valves disabled, or
            // both commands tapered to 0 V.
            if let Some(d) = detection_cycle
                && res.cycles_detection_to_safe_command.is_none()
                && (control == 0 || (out.u_t_v == 0.0 && out.u_d_v == 0.0))
            {
                res.cycles_detection_to_safe_command = Some(cycle - d);
            }
            if cycle.is_multiple_of(hb_every) {
                for b in 0..buses {
                    let _ = tr.send(
                        b,
                        &canopen::heartbeat_frame(nodes.controller, NmtState::Operational),
                    );
                }
            }
        }

        // ---- telemetry ----
        let in_window = phase == Phase::Disturbance && dist_t >= win.0 && dist_t < win.1;
        let rec = CycleRecord {
            cycle,
            time_s: cycle as f64 * ts,
            phase,
            window: in_window,
            force_ref_n: force_ref,
            force_n: s.force_n,
            force_error_n: force_ref - s.force_n,
            x_d_ref_m: r.x_m,
            x_d_m: s.x_d_m,
            x_t_m: s.x_t_m,
            p_a_t_pa: s.p_a_t,
            p_b_t_pa: s.p_b_t,
            p_a_d_pa: s.p_a_d,
            p_b_d_pa: s.p_b_d,
            p_s_pa: s.p_s,
            u_t_v: out.u_t_v,
            u_d_v: out.u_d_v,
            u_pid_v: out.u_pid_v,
            u_cf1_v: out.u_cf1_v,
            u_cf2_v: out.u_cf2_v,
            u_ff_v: out.u_ff_v,
            kp_gain: out.kp_gain,
            k_adapt_pa: out.k_adapt_pa,
            lateness_us,
            limit_tripped,
            missing_frames: missing,
        };
        if ring.push(rec).is_err() && res.trip.is_none() {
            res.trip = Some(Trip {
                source: "log writer cannot keep up".into(),
                action: Action::Stop,
                value: 0.0,
                cycle,
            });
            res.reason = Some(format!(
                "log writer cannot keep up (ring full at cycle {cycle})"
            ));
            phase = Phase::Taper;
            phase_start = cycle;
        }
        if let Some(f) = stall
            && f.active(cycle as f64 * ts)
        {
            let until = crate::rt::now_ns() + (f.value.unwrap_or(2000.0) * 1e3) as u64;
            while crate::rt::now_ns() < until {
                std::hint::spin_loop();
            }
        }
        let c_end = crate::rt::now_ns();
        comp.add(c_end - c_start);
        if !ctx.lockstep && c_end > t0 + (cycle + 1) * period_ns {
            res.overruns += 1;
            overrun_burst |= overrun_watch_on && overruns.overrun(cycle);
        }

        if let Some(st) = status.as_deref_mut()
            && (cycle.is_multiple_of(STATUS_EVERY) || phase == Phase::Done)
        {
            let mut snap = StatusSnapshot {
                cycle,
                phase,
                holding,
                lockstep: ctx.lockstep,
                rate_hz: cfg.loop_.rate_hz,
                lateness: lat.summary(),
                compute: comp.summary(),
                overruns: res.overruns,
                buses: buses.min(2) as u8,
                bus: [drivers::BusCounters::default(); 2],
                rejected: res.rejected,
                valve_state: s.valve_state,
                nmt,
                heartbeat_age_cycles: [0; 6],
                limit_tripped,
                estop: res.trip.as_ref().is_some_and(|t| t.action == Action::Estop),
            };
            for b in 0..buses.min(2) {
                snap.bus[b] = tr.counters(b);
            }
            for (age, hb) in snap.heartbeat_age_cycles.iter_mut().zip(&last_hb) {
                *age = hb.map_or(u64::MAX, |h| cycle - h);
            }
            let _ = st.push(snap);
        }
        cycle += 1;
        if phase == Phase::Done {
            break;
        }
    }
    res.cycles = cycle;
    res.lateness = lat.summary();
    res.compute = comp.summary();
    res.bus = (0..buses).map(|b| tr.counters(b)).collect();
    res
}

#[allow(clippy::too_many_arguments)]
fn apply(
    m: ToController,
    s: &mut Sample,
    got: &mut [bool; 6],
    last_hb: &mut [Option<u64>; 6],
    nmt: &mut [Option<NmtState>; 6],
    cycle: u64,
    res: &mut RunResult,
    detection: &mut Option<u64>,
) {
    let idx = |d: Device| DEVS.iter().position(|&x| x == d).expect("device");
    match m {
        ToController::Valve(d, v) => {
            got[idx(d)] = true;
            if d == Device::ValveT {
                (s.p_a_t, s.p_b_t, s.valve_state[0]) = (v.p_a_pa, v.p_b_pa, Some(v.state));
            } else {
                (s.p_a_d, s.p_b_d, s.valve_state[1]) = (v.p_a_pa, v.p_b_pa, Some(v.state));
            }
        }
        ToController::Force(f) => {
            got[idx(Device::Force)] = true;
            s.force_n = f.force_n;
        }
        ToController::Position(d, p) => {
            got[idx(d)] = true;
            if d == Device::PositionT {
                s.x_t_m = p.pos_m
            } else {
                s.x_d_m = p.pos_m
            }
        }
        ToController::Supply(p) => {
            got[idx(Device::Supply)] = true;
            s.p_s = p.p_supply_pa;
        }
        ToController::Heartbeat(d, st) => {
            last_hb[idx(d)] = Some(cycle);
            nmt[idx(d)] = Some(st);
        }
        ToController::Emcy(d, e) => {
            if e.error_code != canopen::emcy_code::NO_ERROR
                && detection.is_none()
                && res.trip.is_none()
            {
                *detection = Some(cycle);
                res.reason = Some(format!(
                    "EMCY from {} (error code 0x{:04X}, fault {})",
                    d.name(),
                    e.error_code,
                    e.fault_code
                ));
            }
        }
    }
}

fn watchdog_name(d: Device, what: &str) -> &'static str {
    match (d, what) {
        (Device::ValveT, "tpdo") => "watchdog: valve_t TPDO missing",
        (Device::ValveD, "tpdo") => "watchdog: valve_d TPDO missing",
        (Device::Force, "tpdo") => "watchdog: force TPDO missing",
        (Device::PositionT, "tpdo") => "watchdog: position_t TPDO missing",
        (Device::PositionD, "tpdo") => "watchdog: position_d TPDO missing",
        (Device::Supply, "tpdo") => "watchdog: supply TPDO missing",
        (Device::ValveT, _) => "watchdog: valve_t heartbeat timeout",
        (Device::ValveD, _) => "watchdog: valve_d heartbeat timeout",
        (Device::Force, _) => "watchdog: force heartbeat timeout",
        (Device::PositionT, _) => "watchdog: position_t heartbeat timeout",
        (Device::PositionD, _) => "watchdog: position_d heartbeat timeout",
        (Device::Supply, _) => "watchdog: supply heartbeat timeout",
    }
}

/// The action's name as `bench.toml` writes it.
pub fn action_name(a: Action) -> &'static str {
    match a {
        Action::Indicate => "indicate",
        Action::Hold => "hold",
        Action::Stop => "stop",
        Action::Estop => "estop",
    }
}

/// Sensor plausibility before the valves are enabled.
fn plausibility(s: &Sample, cfg: &BenchConfig) -> Result<(), String> {
    if s.force_n.abs() > 500.0 {
        return Err(format!("force {} N at rest (more than 500 N)", s.force_n));
    }
    for (n, x) in [("position_t", s.x_t_m), ("position_d", s.x_d_m)] {
        if x.abs() > 0.005 {
            return Err(format!(
                "{n} {x} m at rest (more than 5 mm from mid-stroke)"
            ));
        }
    }
    // the supply must be above its limit detector's minimum (70 % of nominal without one)
    let min = cfg
        .limits
        .get("supply_pressure_min_pa")
        .and_then(|l| l.min)
        .unwrap_or(0.7 * cfg.plant_constants.p_s_pa);
    if s.p_s < min {
        return Err(format!("supply pressure {} Pa below {min} Pa", s.p_s));
    }
    Ok(())
}

/// The evaluation window inside the disturbance (s): sines over whole periods after ≥ 2 s
/// of transient (the whole run when it is too short), steps from the step for `hold_s`.
pub fn window(t: &Trajectory) -> (f64, f64) {
    match *t {
        Trajectory::Sine {
            f_hz, duration_s, ..
        } => {
            let start = (2.0 * f_hz).ceil() / f_hz;
            if start + 1.0 / f_hz <= duration_s + 1e-9 {
                (start - 1e-9, duration_s)
            } else {
                (0.0, duration_s)
            }
        }
        Trajectory::Step {
            at_s, duration_s, ..
        } => (at_s - 1e-9, duration_s),
        _ => (0.0, t.duration_s()),
    }
}

#[cfg(test)]
mod alloc_tests {
    use super::*;
    use crate::test_alloc::{allocations_on_this_thread, count_on_this_thread};

    fn bench() -> BenchConfig {
        toml::from_str(crate::config::DEFAULT_BENCH_TOML).unwrap()
    }

    /// Heap allocations made by one whole lock-step run of `cycles` sine cycles, counted on
    /// the loop thread only (the in-process emulator runs there too).
    fn allocations_for(cycles: u32) -> (u64, u64) {
        let cfg = bench();
        let text = format!(
            "name = \"a\"\n[[runs]]\ndisturbance = {{ type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = {cycles} }}\nmode = \"compound\"\n"
        );
        let plan = crate::profile::parse(&text, std::path::Path::new("alloc.toml"), &cfg).unwrap();
        let spec = plan.runs[0].clone();
        let emu = vcan_sim::Emulator::new(
            vcan_sim::PlantParams::default(),
            vcan_sim::EmulatorConfig {
                bus_map: cfg.bus_map(),
                ..Default::default()
            },
            1,
            Default::default(),
        );
        let mut tr = crate::transport::SimTransport::new(emu, cfg.bus_count(), false);
        let (mut prod, mut cons) = rtrb::RingBuffer::<CycleRecord>::new(1 << 16);
        let ctx = RunContext {
            cfg: &cfg,
            spec: &spec,
            limits: &plan.limits,
            lockstep: true,
            map: cfg.bus_map(),
            requests: &Requests::default(),
            writer_failed: &AtomicBool::new(false),
        };
        let (res, n) = std::thread::scope(|s| {
            let h = s.spawn(|| {
                count_on_this_thread(true);
                let r = run(&ctx, &mut tr, &mut prod, None);
                count_on_this_thread(false);
                (r, allocations_on_this_thread())
            });
            h.join().unwrap()
        });
        assert!(res.completed, "{:?}", res.reason);
        let mut drained = 0;
        while cons.pop().is_ok() {
            drained += 1;
        }
        assert_eq!(drained, res.cycles);
        (n, res.cycles)
    }

    #[test]
    fn the_cycle_allocates_nothing_after_start() {
        let (short, c_short) = allocations_for(2);
        let (long, c_long) = allocations_for(5);
        assert!(c_long > c_short + 2500);
        // set-up allocates (controller, filter, trajectory); the cycles add nothing
        assert!(short > 0, "the counter counts");
        assert_eq!(
            long,
            short,
            "{} more cycles allocated {} more times",
            c_long - c_short,
            long as i64 - short as i64
        );
    }
}
