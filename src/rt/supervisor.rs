//! Supervisors: pure functions of what the cycle observed and their own small state, each
//! returning at most one `Trip`. Watchdogs (TPDOs, heartbeats, valve state, EMCY, bus-off,
//! overruns, stuck sensors, failed sends), plausibility (non-finite readings), the limit
//! detectors and the operator's and the shell's requests. The strongest trip of a cycle goes
//! to the sequencer, the only place that acts on it.

use bench_config::{Action, LimitId, Limits};
use drivers::canopen::NmtState;
use drivers::devices::{SUPPLY_SYNC_DIVIDER, ValveState};
use drivers::nodes::{Device, PerDevice};

use super::oscillation::OscillationWatch;
use super::record::Phase;
use super::sample::{Inbox, Sample, dev_index};
use super::trip::{Cause, Reading, Requester, Trip};
use super::watch::{OverrunWatch, StuckWatch};

/// Overruns are counted over this many cycles.
pub const OVERRUN_WINDOW: u64 = 1000;

/// The supervisors' settings, from the validated bench config (in cycles).
#[derive(Debug, Clone, Copy)]
pub struct SupervisorConfig {
    pub ts: f64,
    pub tpdo_stale_cycles: u64,
    pub hb_timeout_cycles: u64,
    pub overrun_burst: u32,
    /// What an overrun burst does: stop on hardware, indicate on the in-process emulator.
    pub overrun_action: Action,
    /// Lock-step: the bench answers every SYNC at once.
    pub lockstep: bool,
    pub stuck_cycles: u32,
    pub limits: Limits,
    /// What each device's EMCY does (`devices.emcy`).
    pub emcy: PerDevice<bench_config::boot::EmcyRule>,
    /// The `oscillation_rms_n` watch's high-pass corner for this run's disturbance (none:
    /// a table trajectory or a sweep too high to leave a band above it; the limit is off).
    pub oscillation_corner_hz: Option<f64>,
}

/// What the shell asks for this cycle (read from its flags before the supervisors run).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Requests {
    pub stop: Option<Requester>,
    pub estop: Option<Requester>,
    pub skip: bool,
    pub writer_failed: bool,
    pub ring_full: bool,
}

/// What one cycle observed.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    pub cycle: u64,
    /// The phase the cycle started in.
    pub phase: Phase,
    pub sample: &'a Sample,
    pub inbox: &'a Inbox,
    /// The controller's commands before the sequencer's gate (tested, disturbance).
    pub command_v: [f64; 2],
    pub force_ref_n: f64,
    /// The disturbance rod is commanded to move (the stuck-position watchdog is armed).
    pub moving: bool,
    pub bus_off: [bool; 2],
    /// Every command of the last cycle could not be sent, per bus.
    pub send_failed: [bool; 2],
    /// The last cycle overran its period (real time only).
    pub overrun: bool,
    pub requests: Requests,
}

/// The supervisors' verdict on one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Verdict {
    pub trip: Option<Trip>,
    /// A `hold` detector is outside its bound.
    pub hold: Option<LimitId>,
    /// The detector outside its bound this cycle (the strongest if several).
    pub limit_tripped: Option<LimitId>,
    /// A detector that indicates (or holds) left its bound for the first time this run.
    pub first_indication: Option<Trip>,
    /// The first overrun burst of the run, where overruns only indicate.
    pub overrun_indication: Option<Trip>,
    /// An EMCY whose action only indicates, or a valve's first status flag of the run.
    pub device_indication: Option<Trip>,
}

/// The supervisors' state.
#[derive(Debug, Clone)]
pub struct Supervisor {
    cfg: SupervisorConfig,
    last_tpdo: PerDevice<u64>,
    last_hb: PerDevice<Option<u64>>,
    nmt: PerDevice<Option<NmtState>>,
    silent: u64,
    send_failed: [u64; 2],
    stuck_force: StuckWatch,
    stuck_pos_d: StuckWatch,
    overruns: OverrunWatch,
    prev_force: Option<f64>,
    oscillation: Option<OscillationWatch>,
    indicated: [bool; LimitId::COUNT],
    overrun_indicated: bool,
    /// Each valve's status flags already indicated this run.
    flagged: [bool; 2],
}

impl Supervisor {
    /// Supervisors at the start of a run.
    pub fn new(cfg: SupervisorConfig) -> Self {
        Self {
            cfg,
            last_tpdo: PerDevice::splat(0),
            last_hb: PerDevice::splat(None),
            nmt: PerDevice::splat(None),
            silent: 0,
            send_failed: [0; 2],
            stuck_force: StuckWatch::new(cfg.stuck_cycles),
            stuck_pos_d: StuckWatch::new(cfg.stuck_cycles),
            overruns: OverrunWatch::new(cfg.overrun_burst, OVERRUN_WINDOW),
            prev_force: None,
            oscillation: cfg
                .oscillation_corner_hz
                .map(|c| OscillationWatch::new(c, 1.0 / cfg.ts)),
            indicated: [false; LimitId::COUNT],
            overrun_indicated: false,
            flagged: [false; 2],
        }
    }

    /// NMT state of each device, from its heartbeats.
    pub fn nmt(&self) -> PerDevice<Option<NmtState>> {
        self.nmt
    }

    /// Cycles since each device's last heartbeat (`u64::MAX`: none yet).
    pub fn heartbeat_age(&self, cycle: u64) -> PerDevice<u64> {
        self.last_hb
            .map(|h| h.map_or(u64::MAX, |h| cycle.saturating_sub(h)))
    }

    /// Every supervisor on one cycle; the strongest trip wins.
    pub fn supervise(&mut self, o: &Observation) -> Verdict {
        self.note(o);
        let mut trip = requests(o);
        // an EMCY first: it says why a valve went to FAULT in the same cycle
        let (emcy, flag) = (self.emcy(o), self.valve_flags(o));
        let mut device_indication = None;
        match emcy {
            Some(e) if e.action > Action::Indicate => trip = Trip::stronger(trip, Some(e)),
            _ => device_indication = emcy.or(flag),
        }
        trip = Trip::stronger(trip, self.watchdogs(o));
        trip = Trip::stronger(trip, plausibility(o));
        let mut v = self.limits(o);
        v.device_indication = device_indication;
        match self.overrun(o) {
            Some(t) if t.action >= Action::Stop => trip = Trip::stronger(trip, Some(t)),
            Some(t) if !self.overrun_indicated => {
                self.overrun_indicated = true;
                v.overrun_indication = Some(t);
            }
            _ => {}
        }
        v.trip = Trip::stronger(trip, v.trip);
        v
    }

    /// The overrun watchdog: a burst of `overrun_burst` overruns within `OVERRUN_WINDOW`
    /// cycles, with the configured action (a stop on hardware, an indication on the
    /// in-process emulator, where an overrun cannot hurt anything).
    fn overrun(&mut self, o: &Observation) -> Option<Trip> {
        let n = self.cfg.overrun_burst;
        if !(o.overrun && n > 0 && self.overruns.overrun(o.cycle)) {
            return None;
        }
        let cause = Cause::OverrunBurst {
            overruns: n,
            window_cycles: self.overruns.span(o.cycle) as u32,
            limit: n,
        };
        Some(Trip::measured(
            cause,
            self.cfg.overrun_action,
            n as f64,
            n as f64,
            o.cycle,
        ))
    }

    /// An EMCY as its device's policy takes it: a reset does nothing, a warning and an
    /// error do what `devices.emcy` says (by default: indicate, e-stop).
    fn emcy(&self, o: &Observation) -> Option<Trip> {
        let e = o.inbox.emcy?;
        let rule = &self.cfg.emcy[e.device];
        let class = rule.classify(e.error_code, e.error_register);
        let action = rule.action(class)?;
        let cause = Cause::Emcy {
            device: e.device,
            error_code: e.error_code,
            error_register: e.error_register,
            fault_code: e.fault_code,
            warning: class == bench_config::boot::EmcyClass::Warning,
        };
        Some(Trip::new(cause, action, o.cycle))
    }

    /// A valve's first CiA 408 status flag of the run (limit touched, control deviation)
    /// while the loop is closed: an indication.
    fn valve_flags(&mut self, o: &Observation) -> Option<Trip> {
        use drivers::cia408::status_bit::{CONTROL_DEVIATION, LIMIT_TOUCHED};
        if !o.phase.closed() {
            return None;
        }
        for (i, d) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
            let w = o.sample.valve_word[i];
            if !self.flagged[i] && w & (LIMIT_TOUCHED | CONTROL_DEVIATION) != 0 {
                self.flagged[i] = true;
                let cause = Cause::ValveFlag {
                    device: d,
                    limit_touched: w & LIMIT_TOUCHED != 0,
                    control_deviation: w & CONTROL_DEVIATION != 0,
                };
                return Some(Trip::new(cause, Action::Indicate, o.cycle));
            }
        }
        None
    }

    /// Updates the bookkeeping of what arrived.
    fn note(&mut self, o: &Observation) {
        for i in 0..6 {
            if o.inbox.got[i] {
                self.last_tpdo[i] = o.cycle;
            }
            if let Some(st) = o.inbox.heartbeat[i] {
                self.last_hb[i] = Some(o.cycle);
                self.nmt[i] = Some(st);
            }
        }
        self.silent = if o.inbox.frames == 0 {
            self.silent + 1
        } else {
            0
        };
        for b in 0..2 {
            self.send_failed[b] = if o.send_failed[b] {
                self.send_failed[b] + 1
            } else {
                0
            };
        }
    }

    /// TPDO and heartbeat watchdogs, valve FAULT, EMCY, bus-off, failed sends, overruns and
    /// stuck sensors.
    fn watchdogs(&mut self, o: &Observation) -> Option<Trip> {
        let k = o.cycle;
        let estop = |cause| Some(Trip::new(cause, Action::Estop, k));
        let mut t = None;
        for d in Device::ALL {
            if o.inbox.boot_up[dev_index(d)] && t.is_none() {
                t = estop(Cause::Rebooted { device: d });
            }
        }
        for (b, off) in o.bus_off.iter().enumerate() {
            if *off && t.is_none() {
                t = estop(Cause::BusOff { bus: b as u8 });
            }
        }
        for b in 0..2 {
            if self.send_failed[b] >= self.cfg.tpdo_stale_cycles && t.is_none() {
                t = estop(Cause::SendFailed { bus: b as u8 });
            }
        }
        // in lock-step a live bench answers every SYNC at once: silence during start-up is a
        // dead one (each silent cycle waits the lock-step timeout, so waiting the whole
        // start-up timeout would take minutes of wall time)
        if self.cfg.lockstep
            && o.phase == Phase::Startup
            && self.silent >= self.cfg.tpdo_stale_cycles
        {
            t = Trip::stronger(
                t,
                Some(Trip::measured(
                    Cause::NoFrames,
                    Action::Estop,
                    self.silent as f64,
                    self.cfg.tpdo_stale_cycles as f64,
                    k,
                )),
            );
        }
        if matches!(o.phase, Phase::Startup | Phase::Done) {
            return t;
        }
        Trip::stronger(t, self.device_watchdogs(o))
    }

    /// The watchdogs armed once every device has started: TPDOs, heartbeats, FAULT, stuck.
    fn device_watchdogs(&mut self, o: &Observation) -> Option<Trip> {
        let k = o.cycle;
        let c = &self.cfg;
        let estop = |cause, value: f64, bound: f64| {
            Some(Trip::measured(cause, Action::Estop, value, bound, k))
        };
        if self.silent >= c.tpdo_stale_cycles {
            return estop(
                Cause::NoFrames,
                self.silent as f64,
                c.tpdo_stale_cycles as f64,
            );
        }
        for d in Device::ALL {
            let i = dev_index(d);
            let limit = if d == Device::Supply {
                c.tpdo_stale_cycles * SUPPLY_SYNC_DIVIDER
            } else {
                c.tpdo_stale_cycles
            };
            let age = k.saturating_sub(self.last_tpdo[i]);
            if age >= limit {
                return estop(Cause::TpdoMissing { device: d }, age as f64, limit as f64);
            }
            let hb_age = self.last_hb[i].map_or(u64::MAX, |h| k.saturating_sub(h));
            if hb_age > c.hb_timeout_cycles {
                let age_s = if hb_age == u64::MAX {
                    f64::INFINITY
                } else {
                    hb_age as f64 * c.ts
                };
                return estop(
                    Cause::HeartbeatTimeout { device: d },
                    age_s,
                    c.hb_timeout_cycles as f64 * c.ts,
                );
            }
        }
        for (i, d) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
            if o.sample.valve_state[i].is_some_and(ValveState::is_fault) {
                return Some(Trip::new(Cause::ValveFault { device: d }, Action::Estop, k));
            }
        }
        if let Some(t) = sensor_status(o.sample, k) {
            return Some(t);
        }
        let closed = o.phase.closed();
        let s = o.sample;
        if self
            .stuck_force
            .sample(s.force_n, closed && o.inbox.got[dev_index(Device::Force)])
        {
            return estop(
                Cause::SensorStuck {
                    device: Device::Force,
                },
                s.force_n,
                c.stuck_cycles as f64,
            );
        }
        if self.stuck_pos_d.sample(
            s.x_d_m,
            o.moving && o.inbox.got[dev_index(Device::PositionD)],
        ) {
            return estop(
                Cause::SensorStuck {
                    device: Device::PositionD,
                },
                s.x_d_m,
                c.stuck_cycles as f64,
            );
        }
        None
    }

    /// The limit detectors, armed while the loop is closed.
    fn limits(&mut self, o: &Observation) -> Verdict {
        let s = o.sample;
        let rate = self
            .prev_force
            .map_or(0.0, |p| (s.force_n - p) / self.cfg.ts);
        self.prev_force = Some(s.force_n);
        let closed = o.phase.closed();
        let oscillation_n = self
            .oscillation
            .as_mut()
            .map_or(0.0, |w| w.sample(o.force_ref_n - s.force_n, closed));
        let mut v = Verdict::default();
        if !closed {
            return v;
        }
        let mut strongest: Option<Action> = None;
        for (i, &id) in LimitId::ALL.iter().enumerate() {
            let d = self.cfg.limits.get(id);
            let value = limit_value(id, o, rate, oscillation_n);
            if !d.violated(id.direction(), value) {
                continue;
            }
            if strongest.is_none_or(|a| d.action > a) {
                strongest = Some(d.action);
                v.limit_tripped = Some(id);
            }
            let t = Trip::measured(
                Cause::Limit { detector: id },
                d.action,
                value,
                d.bound,
                o.cycle,
            );
            match d.action {
                Action::Indicate | Action::Hold => {
                    if !self.indicated[i] {
                        self.indicated[i] = true;
                        v.first_indication = v.first_indication.or(Some(t));
                    }
                    if d.action == Action::Hold {
                        v.hold = v.hold.or(Some(id));
                    }
                }
                Action::Stop | Action::Estop => v.trip = Trip::stronger(v.trip, Some(t)),
            }
        }
        v
    }
}

/// The value detector `id` watches (absolute where it is an `_abs_` limit).
fn limit_value(id: LimitId, o: &Observation, force_rate_n_s: f64, oscillation_n: f64) -> f64 {
    let s = o.sample;
    match id {
        LimitId::ForceAbsN => s.force_n.abs(),
        LimitId::ForceErrorAbsN => (o.force_ref_n - s.force_n).abs(),
        LimitId::PositionTAbsM => s.x_t_m.abs(),
        LimitId::PositionDAbsM => s.x_d_m.abs(),
        LimitId::ChamberPressureMaxPa => max_nan(&[s.p_a_t_pa, s.p_b_t_pa, s.p_a_d_pa, s.p_b_d_pa]),
        LimitId::SupplyPressureMinPa => s.p_s_pa,
        LimitId::ValveCommandAbsV => max_nan(&[o.command_v[0].abs(), o.command_v[1].abs()]),
        LimitId::ForceRateAbsNS => force_rate_n_s.abs(),
        LimitId::OscillationRmsN => oscillation_n,
    }
}

/// The largest value, NaN if any is NaN (a NaN must trip, not vanish in `f64::max`).
fn max_nan(v: &[f64]) -> f64 {
    v.iter().fold(f64::NEG_INFINITY, |m, &x| {
        if x.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(x)
        }
    })
}

/// The operator's and the shell's requests.
fn requests(o: &Observation) -> Option<Trip> {
    let r = &o.requests;
    let k = o.cycle;
    if let Some(by) = r.estop {
        return Some(Trip::new(Cause::Estop(by), Action::Estop, k));
    }
    if let Some(by) = r.stop {
        return Some(Trip::new(Cause::StopRequested(by), Action::Stop, k));
    }
    let stop = |c| Some(Trip::new(c, Action::Stop, k));
    if r.writer_failed {
        return stop(Cause::WriterFailed);
    }
    if r.ring_full {
        return stop(Cause::RecorderOverflow);
    }
    if r.skip {
        return stop(Cause::Skipped);
    }
    None
}

/// Readings that are not finite numbers: the loop cannot use them, the valves go safe.
fn plausibility(o: &Observation) -> Option<Trip> {
    if o.phase == Phase::Startup {
        return None;
    }
    let s = o.sample;
    let bad = if !s.force_n.is_finite() {
        Reading::Force
    } else if !(s.x_t_m.is_finite() && s.v_t_m_s.is_finite()) {
        Reading::PositionT
    } else if !s.x_d_m.is_finite() {
        Reading::PositionD
    } else if ![s.p_a_t_pa, s.p_b_t_pa, s.p_a_d_pa, s.p_b_d_pa]
        .iter()
        .all(|p| p.is_finite())
    {
        Reading::ChamberPressure
    } else if !s.p_s_pa.is_finite() {
        Reading::SupplyPressure
    } else {
        return None;
    };
    Some(Trip::new(
        Cause::Implausible { reading: bad },
        Action::Estop,
        o.cycle,
    ))
}

/// A CiA 404 input that says its number is not to be trusted: the load cell (the force
/// loop is blind) e-stops, the supply (its limit is blind) stops. Vendor bits beyond the
/// profile's are left alone.
fn sensor_status(s: &Sample, k: u64) -> Option<Trip> {
    use drivers::devices::ai_status::DEFINED;
    [
        (Device::Force, s.force_status, Action::Estop),
        (Device::Supply, s.supply_status, Action::Stop),
    ]
    .into_iter()
    .find(|(_, status, _)| status & DEFINED != 0)
    .map(|(device, status, action)| {
        let status = status & DEFINED;
        Trip::new(Cause::SensorStatus { device, status }, action, k)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use bench_config::BenchConfig;

    fn sup() -> Supervisor {
        let b = BenchConfig::shipped();
        Supervisor::new(SupervisorConfig {
            ts: 1e-3,
            tpdo_stale_cycles: 5,
            hb_timeout_cycles: 350,
            overrun_burst: 3,
            overrun_action: Action::Stop,
            lockstep: true,
            stuck_cycles: 50,
            limits: *b.limits(),
            emcy: PerDevice::splat((&bench_config::boot::EmcyPolicy::default()).into()),
            oscillation_corner_hz: Some(20.0),
        })
    }

    fn healthy() -> (Sample, Inbox) {
        let s = Sample {
            force_n: 10.0,
            p_a_t_pa: 5e6,
            p_b_t_pa: 5e6,
            p_a_d_pa: 5e6,
            p_b_d_pa: 5e6,
            p_s_pa: 1e7,
            valve_state: [Some(ValveState::Active); 2],
            ..Default::default()
        };
        let i = Inbox {
            got: PerDevice::splat(true),
            heartbeat: PerDevice::splat(Some(NmtState::Operational)),
            boot_up: PerDevice::splat(false),
            emcy: None,
            frames: 8,
        };
        (s, i)
    }

    fn obs<'a>(k: u64, phase: Phase, s: &'a Sample, i: &'a Inbox) -> Observation<'a> {
        Observation {
            cycle: k,
            phase,
            sample: s,
            inbox: i,
            command_v: [0.0; 2],
            force_ref_n: 0.0,
            moving: false,
            bus_off: [false; 2],
            send_failed: [false; 2],
            overrun: false,
            requests: Requests::default(),
        }
    }

    #[test]
    fn a_healthy_bench_trips_nothing() {
        let mut s = sup();
        let (mut smp, i) = healthy();
        for k in 0..2000 {
            smp.force_n = 10.0 + (k % 7) as f64 * 0.01;
            assert_eq!(
                s.supervise(&obs(k, Phase::Disturbance, &smp, &i)),
                Verdict::default()
            );
        }
    }

    /// A 72 Hz ring of 100 N on the force (a limit cycle) indicates once after five whole
    /// blocks (0.25 s) with the shipped `indicate`; with `stop` it is the cycle's trip. A 2 Hz
    /// swing of 500 N (a disturbance's error) and the open loop do not arm it.
    #[test]
    fn a_sustained_ring_trips_the_oscillation_limit() {
        let (mut smp, i) = healthy();
        let two_pi = 2.0 * std::f64::consts::PI;
        let play = |s: &mut Supervisor, smp: &mut Sample, phase: Phase, f_hz: f64, amp: f64| {
            let mut seen = Vec::new();
            for k in 0..1000u64 {
                smp.force_n = amp * (two_pi * f_hz * k as f64 * 1e-3).sin();
                let v = s.supervise(&obs(k, phase, smp, &i));
                if v.first_indication.is_some() || v.trip.is_some() {
                    seen.push((k, v));
                }
            }
            seen
        };
        let mut s = sup();
        let slow = play(&mut s, &mut smp, Phase::Disturbance, 2.0, 500.0);
        assert!(slow.is_empty(), "{slow:?}");
        let mut s = sup();
        let open = play(&mut s, &mut smp, Phase::Enable, 72.0, 100.0);
        assert!(open.is_empty(), "{open:?}");
        let mut s = sup();
        let ring = play(&mut s, &mut smp, Phase::Disturbance, 72.0, 100.0);
        assert_eq!(ring.len(), 1, "{ring:?}");
        let (k, v) = ring[0];
        assert_eq!(k, 249);
        let t = v.first_indication.unwrap();
        assert_eq!(
            t.cause,
            Cause::Limit {
                detector: LimitId::OscillationRmsN
            }
        );
        assert!((t.value - 100.0 / 2f64.sqrt()).abs() < 5.0, "{t:?}");
        assert_eq!(v.limit_tripped, Some(LimitId::OscillationRmsN));
        let mut cfg = s.cfg;
        cfg.limits.oscillation_rms_n.action = Action::Stop;
        let mut s = Supervisor::new(cfg);
        let ring = play(&mut s, &mut smp, Phase::Disturbance, 72.0, 100.0);
        assert_eq!(ring[0].0, 249);
        assert_eq!(ring[0].1.trip.map(|t| t.action), Some(Action::Stop));
        // no watch for this run (a table trajectory): never
        cfg.oscillation_corner_hz = None;
        let mut s = Supervisor::new(cfg);
        assert!(play(&mut s, &mut smp, Phase::Disturbance, 72.0, 100.0).is_empty());
    }

    #[test]
    fn a_silent_device_trips_its_tpdo_watchdog() {
        let mut s = sup();
        let (smp, mut i) = healthy();
        s.supervise(&obs(0, Phase::Settle, &smp, &i));
        i.got[dev_index(Device::Force)] = false;
        let trips: Vec<_> = (1..=5)
            .map(|k| s.supervise(&obs(k, Phase::Settle, &smp, &i)).trip)
            .collect();
        assert!(trips[..4].iter().all(Option::is_none));
        let t = trips[4].unwrap();
        assert_eq!(
            t.cause,
            Cause::TpdoMissing {
                device: Device::Force
            }
        );
        assert_eq!(
            (t.action, t.value, t.bound),
            (Action::Estop, 5.0, Some(5.0))
        );
    }

    #[test]
    fn nan_readings_and_emcy_trip_even_outside_the_closed_loop() {
        let mut s = sup();
        let (mut smp, mut i) = healthy();
        smp.p_s_pa = f64::NAN;
        let t = s.supervise(&obs(3, Phase::Check, &smp, &i)).trip.unwrap();
        assert_eq!(
            t.cause,
            Cause::Implausible {
                reading: Reading::SupplyPressure
            }
        );
        // an EMCY during start-up is not lost
        let (smp, _) = healthy();
        i.emcy = Some(super::super::sample::EmcyEvent {
            device: Device::Supply,
            error_code: 0x3100,
            error_register: 0x01,
            fault_code: 3,
        });
        let t = sup()
            .supervise(&obs(0, Phase::Startup, &smp, &i))
            .trip
            .unwrap();
        assert_eq!(t.action, Action::Estop);
        assert!(matches!(
            t.cause,
            Cause::Emcy {
                device: Device::Supply,
                warning: false,
                ..
            }
        ));
        // a warning (error register 0: no error pending) only indicates, with its meaning
        i.emcy = Some(super::super::sample::EmcyEvent {
            device: Device::Force,
            error_code: 0x4210,
            error_register: 0,
            fault_code: 0,
        });
        let v = sup().supervise(&obs(0, Phase::Startup, &smp, &i));
        assert_eq!(v.trip, None);
        let w = v.device_indication.expect("indicated");
        assert_eq!(w.action, Action::Indicate);
        assert!(
            w.cause.to_string().contains("0x4210 temperature"),
            "{}",
            w.cause
        );
    }

    #[test]
    fn the_valve_command_limit_watches_the_commands() {
        let mut raw = bench_config::RawBench::shipped();
        raw.limits.valve_command_abs_v = Some(bench_config::RawLimit {
            max: Some(0.05),
            min: None,
            action: Some(Action::Estop),
        });
        let mut s = sup();
        s.cfg.limits = *raw.validate().unwrap().limits();
        let (smp, i) = healthy();
        let mut o = obs(10, Phase::Disturbance, &smp, &i);
        o.command_v = [0.04, -0.18];
        let v = s.supervise(&o);
        let t = v.trip.unwrap();
        assert_eq!(
            t.cause,
            Cause::Limit {
                detector: LimitId::ValveCommandAbsV
            }
        );
        assert_eq!((t.action, t.value), (Action::Estop, 0.18));
        assert_eq!(v.limit_tripped, Some(LimitId::ValveCommandAbsV));
    }

    #[test]
    fn a_nan_force_trips_the_force_limit_and_the_estop_request_beats_a_stop() {
        let mut s = sup();
        let (mut smp, i) = healthy();
        smp.force_n = f64::NAN;
        let mut o = obs(10, Phase::Disturbance, &smp, &i);
        o.requests.stop = Some(Requester::Signal { signal: 2 });
        let v = s.supervise(&o);
        assert_eq!(
            v.trip.unwrap().action,
            Action::Estop,
            "implausible beats the stop"
        );
        assert_eq!(v.limit_tripped, Some(LimitId::ForceAbsN));
    }

    #[test]
    fn overruns_trip_with_what_was_measured() {
        let mut s = sup();
        let (smp, i) = healthy();
        let mut o = obs(0, Phase::Disturbance, &smp, &i);
        o.overrun = true;
        for k in [100, 150] {
            o.cycle = k;
            assert!(s.supervise(&o).trip.is_none());
        }
        o.cycle = 190;
        let t = s.supervise(&o).trip.unwrap();
        assert_eq!(
            t.cause,
            Cause::OverrunBurst {
                overruns: 3,
                window_cycles: 91,
                limit: 3
            }
        );
    }
}
