//! The emulated bench: the plant plus every CAN device, reacting to frames per the CAN map
//! (CANopen synchronous semantics: TPDOs sampled at SYNC, RPDOs applied at the next SYNC).
//! It is a state machine fed with frames and time; the shell (in-process transport or the
//! `vcan-sim` binary) moves frames between it and a bus.

use crate::od::{DeviceDictionary, ObjectDictionary};
use drivers::canopen::{self, Emcy, NmtCommand, NmtState, emcy_code};
use drivers::devices::{
    ForceSample, PositionSample, SpoolScale, StatusWord, SupplySample, ValveCommand, ValveState,
    ValveStatus,
};
use drivers::frame::Frame;
use drivers::nodes::{BusMap, Device, NodeIds, PerDevice};
use drivers::pdo::{Kind, PdoLayout};
use drivers::router::{DeviceRouter, RejectCounters, ToDevices};

use crate::faults::FaultSchedule;
use crate::params::PlantParams;
use crate::plant::{self, Inputs, State};
use crate::sensors::{Readings, SensorModel};
use bench_config::faults::{FLOOD_MAX_FRAMES, FaultKind};

/// How the emulator is wired and timed.
#[derive(Debug, Clone, Copy)]
pub struct EmulatorConfig {
    pub nodes: NodeIds,
    pub bus_map: BusMap,
    /// Control period: the plant advances exactly this much per SYNC in lock-step.
    pub period_s: f64,
    pub heartbeat_period_s: f64,
    /// The valves go to HOLD when the controller's heartbeat is older than this.
    pub controller_heartbeat_timeout_s: f64,
    pub lockstep: bool,
    /// Lock-step: when after the SYNC each valve's command (tested, disturbance) arrives, as
    /// the bus carries the cycle's frames (`drivers::busload::command_arrival_s`). It acts
    /// then on a valve whose RPDO is asynchronous (0x1400:2 = 254/255, applied on receipt);
    /// a synchronous one takes it at the next SYNC whatever this says.
    pub command_arrival_s: [f64; 2],
}

impl EmulatorConfig {
    /// The emulator wired as `bench.toml` says, on `buses` buses.
    pub fn from_bench(b: &bench_config::BenchConfig, buses: usize, lockstep: bool) -> Self {
        Self {
            nodes: b.nodes(),
            bus_map: b.bus().map.fit(buses),
            period_s: b.period_s(),
            heartbeat_period_s: b.timeouts().device_heartbeat_period_s,
            controller_heartbeat_timeout_s: b.timeouts().heartbeat_timeout_s,
            lockstep,
            command_arrival_s: b.command_arrival_s(buses),
        }
    }
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            nodes: NodeIds::default(),
            bus_map: BusMap::default(),
            period_s: 1e-3,
            heartbeat_period_s: 0.1,
            controller_heartbeat_timeout_s: 0.35,
            lockstep: true,
            command_arrival_s: [0.0; 2],
        }
    }
}

/// A state change worth a line of output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    Nmt(Device, NmtState),
    Valve(Device, ValveState),
    Emcy(Device, u16),
    FaultStarted(FaultKind),
}

/// One emulated valve amplifier: the CiA 408 device state machine as the vendors run it
/// (`drivers::cia408`), the set-point acting only when ACTIVE and taken from the bus
/// (0x6042 = 1) in spool position control (0x6043 = 2).
#[derive(Debug, Clone, Copy)]
struct ValveAmp {
    state: ValveState,
    /// The command received since the last SYNC, applied at the next.
    pending: Option<ValveCommand>,
    /// Lock-step, an RPDO applied on receipt: the command received since the last SYNC,
    /// acting from its arrival instant (`EmulatorConfig::command_arrival_s`).
    on_receipt: Option<ValveCommand>,
    /// The command in force.
    active_cmd_v: f64,
    last_control: u16,
}

impl ValveAmp {
    fn new() -> Self {
        Self {
            state: ValveState::NotReady,
            pending: None,
            on_receipt: None,
            active_cmd_v: 0.0,
            last_control: 0,
        }
    }

    /// The voltage the spool sees: the bus set-point only when ACTIVE (and taken from the
    /// bus), the hold or fail-safe position (0 V) otherwise.
    fn spool_input_v(&self, via_bus: bool) -> f64 {
        if self.state == ValveState::Active && via_bus {
            self.active_cmd_v
        } else {
            0.0
        }
    }

    /// At SYNC: a fault reaction ends in FAULT_HOLD; the pending RPDO's control word steps
    /// the state machine.
    fn apply_pending(&mut self) {
        if self.state == ValveState::FaultReaction {
            self.state = ValveState::FaultHold;
        }
        if let Some(cmd) = self.pending.take() {
            self.apply(cmd);
        }
    }

    /// A command takes effect: its control word steps the state machine, its set-point acts.
    fn apply(&mut self, cmd: ValveCommand) {
        self.state = self.state.next(cmd.control, self.last_control);
        self.active_cmd_v = cmd.spool_cmd_v;
        self.last_control = cmd.control;
    }
}

/// Outgoing frames, preallocated so the cycle does not allocate.
const OUTBOX_CAPACITY: usize = 512;
const LATE_RING: usize = 16;

/// The emulated bench.
pub struct Emulator {
    cfg: EmulatorConfig,
    params: PlantParams,
    router: DeviceRouter,
    state: State,
    t_s: f64,
    sensors: SensorModel,
    valves: [ValveAmp; 2],
    nmt: PerDevice<NmtState>,
    sync_counter: Option<u8>,
    sync_done: [bool; 2],
    readings: Readings,
    heartbeat_due: PerDevice<bool>,
    reset_seen: [bool; 2],
    seed: u64,
    syncs: u64,
    last_sync_s: f64,
    last_controller_hb_s: Option<f64>,
    next_heartbeat_s: PerDevice<f64>,
    outbox: Vec<(usize, Frame)>,
    events: Vec<Event>,
    faults: FaultSchedule,
    fault_started: Vec<bool>,
    stuck: PerDevice<Option<Readings>>,
    late: PerDevice<[Option<Frame>; LATE_RING]>,
    /// Frames the devices received that were not for them or were malformed.
    pub rejects: RejectCounters,
    /// Each device's object dictionary (from its EDS) and SDO server (`Device::ALL` order).
    od: Vec<ObjectDictionary>,
    /// The dictionaries a reset-node restores (the EDS defaults plus the stored heartbeat
    /// settings of a commissioned device).
    power_on: Vec<ObjectDictionary>,
    sdo: Vec<drivers::sdo::SdoServer>,
    /// What the dictionaries say about heartbeats and the TPDO, per device.
    comm: PerDevice<Comm>,
    /// The device ignores this cycle's SYNC (its length is not what 0x1019 says).
    sync_ignored: PerDevice<bool>,
    /// Lock-step with a valve on receipt: bench time not yet played (one period per cycle,
    /// played at the next SYNC, once that cycle's commands are in).
    owed_s: f64,
    /// Lock-step with a valve on receipt over two buses: each bus's SYNC (its counter) held
    /// until the other's is in.
    sync_waiting: [Option<Option<u8>>; 2],
}

/// A device's communication set-up as its object dictionary has it now.
#[derive(Debug, Clone, Copy)]
struct Comm {
    /// COB-ID, every how many SYNCs, layout; none while the TPDO is invalid.
    tpdo: Option<(u32, u8, PdoLayout)>,
    /// Producer heartbeat period (0x1017); 0 = none.
    heartbeat_s: f64,
    /// How old the controller's heartbeat may get (0x1016:1 naming the controller); valves.
    consumer_timeout_s: Option<f64>,
    /// A second TPDO (the valves ship one valid, as vendors do); none while invalid.
    tpdo2: Option<(u32, u8, PdoLayout)>,
    /// Valves: the set-point comes from the bus (0x6042 = 1) in spool position closed loop
    /// (0x6043 = 2), the only control the emulated valve models.
    setpoint_via_bus: bool,
    /// Valves: increments per 100 % (0x6311:1).
    spool: SpoolScale,
    /// The SYNC counter overflow value the device expects (0x1019; 0: SYNC without data).
    sync_overflow: u8,
    /// Valves: RPDO1 is asynchronous (0x1400:2 = 254 or 255, CiA 301): the command acts on
    /// receipt, not at the next SYNC.
    rpdo_on_receipt: bool,
}

impl Comm {
    fn of(od: &ObjectDictionary, d: Device, controller: u8) -> Self {
        let consumer = od
            .unsigned(0x1016, 1)
            .filter(|v| (v >> 16) & 0x7F == u32::from(controller) && v & 0xFFFF != 0);
        let valve = Kind::of(d) == Kind::Valve;
        Self {
            tpdo: od.tpdo(Kind::of(d)),
            heartbeat_s: f64::from(od.unsigned(0x1017, 0).unwrap_or(0) as u16) / 1000.0,
            consumer_timeout_s: consumer.map(|v| f64::from(v as u16) / 1000.0),
            tpdo2: od.tpdo_n(Kind::of(d), 1),
            setpoint_via_bus: valve
                && od.unsigned(0x6042, 0) == Some(1)
                && od.unsigned(0x6043, 0) == Some(2),
            spool: SpoolScale {
                reference: od.signed16(0x6311, 1).unwrap_or(16384),
                ..SpoolScale::default()
            },
            sync_overflow: od.unsigned(0x1019, 0).unwrap_or(0) as u8,
            rpdo_on_receipt: valve && od.unsigned(0x1400, 2).is_some_and(|t| t >= 254),
        }
    }
}

/// Device `d`'s dictionary at power-on: its EDS, with the bench's heartbeat settings stored.
fn power_on_od(d: Device, cfg: &EmulatorConfig) -> ObjectDictionary {
    let mut od = ObjectDictionary::for_device(d, cfg.nodes.of(d));
    let ms = |s: f64| (s * 1e3).round().clamp(0.0, 65535.0) as u32;
    od.set(
        0x1017,
        0,
        &(ms(cfg.heartbeat_period_s) as u16).to_le_bytes(),
    );
    if valve_index(d).is_some() {
        let consumer =
            u32::from(cfg.nodes.controller) << 16 | ms(cfg.controller_heartbeat_timeout_s);
        od.set(0x1016, 1, &consumer.to_le_bytes());
    }
    od
}

fn dev_index(d: Device) -> usize {
    Device::ALL.iter().position(|&x| x == d).expect("device")
}

impl Emulator {
    /// A bench at rest: centred rods, every device booting (boot-up heartbeats queued).
    pub fn new(params: PlantParams, cfg: EmulatorConfig, seed: u64, faults: FaultSchedule) -> Self {
        let n = faults.faults.len();
        let mut e = Self {
            cfg,
            params,
            router: DeviceRouter {
                nodes: cfg.nodes,
                spool: [SpoolScale::default(); 2],
            },
            state: plant::initial_state(&params),
            t_s: 0.0,
            sensors: SensorModel::new(seed),
            valves: [ValveAmp::new(); 2],
            nmt: PerDevice::splat(NmtState::BootUp),
            sync_counter: None,
            sync_done: [false; 2],
            readings: Readings::default(),
            heartbeat_due: PerDevice::splat(false),
            reset_seen: [false; 2],
            seed,
            syncs: 0,
            last_sync_s: 0.0,
            last_controller_hb_s: None,
            next_heartbeat_s: PerDevice::splat(0.0),
            outbox: Vec::with_capacity(OUTBOX_CAPACITY),
            events: Vec::with_capacity(64),
            faults,
            fault_started: vec![false; n],
            stuck: PerDevice::splat(None),
            late: PerDevice::splat([None; LATE_RING]),
            rejects: RejectCounters::default(),
            od: Vec::new(),
            power_on: Device::ALL.iter().map(|&d| power_on_od(d, &cfg)).collect(),
            sdo: Device::ALL
                .iter()
                .map(|&d| drivers::sdo::SdoServer::new(cfg.nodes.of(d)))
                .collect(),
            comm: PerDevice::splat(Comm {
                tpdo: None,
                heartbeat_s: 0.0,
                consumer_timeout_s: None,
                tpdo2: None,
                setpoint_via_bus: false,
                spool: SpoolScale::default(),
                sync_overflow: 0,
                rpdo_on_receipt: false,
            }),
            sync_ignored: PerDevice::splat(false),
            owed_s: 0.0,
            sync_waiting: [None; 2],
        };
        e.od = e.power_on.clone();
        for i in 0..6 {
            e.refresh_comm(i);
            e.next_heartbeat_s[i] = e.comm[i].heartbeat_s;
        }
        for d in Device::ALL {
            e.set_nmt(d, NmtState::BootUp);
            e.set_nmt(d, NmtState::PreOperational);
        }
        e
    }

    /// Bench time (s).
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// The plant state (for tests and the in-process calibration).
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The plant parameters in use.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The control period (s).
    pub fn period_s(&self) -> f64 {
        self.cfg.period_s
    }

    /// The number of SYNCs acted on.
    pub fn syncs(&self) -> u64 {
        self.syncs
    }

    /// Frames to put on the buses (bus index, frame), oldest first.
    pub fn drain_outbox(&mut self) -> std::vec::Drain<'_, (usize, Frame)> {
        self.outbox.drain(..)
    }

    /// State changes since the last call.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, Event> {
        self.events.drain(..)
    }

    fn push(&mut self, bus: usize, f: Frame) {
        if self.outbox.len() < OUTBOX_CAPACITY {
            self.outbox.push((bus, f));
        }
    }

    fn event(&mut self, e: Event) {
        if self.events.len() < self.events.capacity() {
            self.events.push(e);
        }
    }

    fn set_nmt(&mut self, d: Device, s: NmtState) {
        self.set_nmt_announced(d, s, true);
    }

    /// The NMT state change, with its heartbeat frame if `announce` (a device without a
    /// boot-up message changes state unseen).
    fn set_nmt_announced(&mut self, d: Device, s: NmtState, announce: bool) {
        let i = dev_index(d);
        self.nmt[i] = s;
        self.event(Event::Nmt(d, s));
        if announce && (s == NmtState::BootUp || !self.silent(d)) {
            let hb = canopen::heartbeat_frame(self.cfg.nodes.of(d), s);
            self.push(self.cfg.bus_map.of(d), hb);
        }
        if let Some(v) = valve_index(d) {
            let now = self.valves[v].state;
            // NMT moves communication, not the device state machine: it only finishes the
            // initialisation after a boot-up, and an ACTIVE valve that loses its RPDOs holds
            let new = match (s, now) {
                (NmtState::BootUp, _) => ValveState::NotReady,
                (_, ValveState::NotReady) => ValveState::Init,
                (NmtState::PreOperational | NmtState::Stopped, ValveState::Active) => {
                    ValveState::Hold
                }
                _ => now,
            };
            self.set_valve(d, new);
        }
    }

    fn set_valve(&mut self, d: Device, s: ValveState) {
        let v = valve_index(d).expect("valve");
        if self.valves[v].state != s {
            self.valves[v].state = s;
            self.event(Event::Valve(d, s));
        }
    }

    fn silent(&self, d: Device) -> bool {
        self.faults
            .active(FaultKind::Dropout, Some(d), self.t_s)
            .is_some()
    }

    /// The device an SDO request on `bus` is for (CiA 301: SDO works in pre-operational and
    /// operational, not in stopped).
    fn sdo_device(&self, bus: usize, frame: &Frame) -> Option<usize> {
        let node = frame.id.checked_sub(drivers::sdo::SDO_RX_BASE)?;
        let d = Device::ALL
            .into_iter()
            .find(|&d| u32::from(self.cfg.nodes.of(d)) == node)?;
        (self.on_bus(d, bus) && self.nmt[dev_index(d)] != NmtState::Stopped).then(|| dev_index(d))
    }

    /// A device's object dictionary (what SDO reads and writes).
    pub fn object_dictionary(&self, d: Device) -> &ObjectDictionary {
        &self.od[dev_index(d)]
    }

    /// Re-reads device `i`'s communication set-up from its dictionary; a new heartbeat
    /// period restarts the producer (CiA 301).
    fn refresh_comm(&mut self, i: usize) {
        let new = Comm::of(&self.od[i], Device::ALL[i], self.cfg.nodes.controller);
        if let Some(v) = valve_index(Device::ALL[i]) {
            self.router.spool[v] = new.spool;
        }
        if new.heartbeat_s != self.comm[i].heartbeat_s {
            self.next_heartbeat_s[i] = self.t_s + new.heartbeat_s;
        }
        self.comm[i] = new;
    }

    /// A reset-node: the device's dictionary back to its power-on values.
    fn reset_dictionary(&mut self, i: usize) {
        self.od[i] = self.power_on[i].clone();
        self.sdo[i] = drivers::sdo::SdoServer::new(self.cfg.nodes.of(Device::ALL[i]));
        self.refresh_comm(i);
        self.next_heartbeat_s[i] = self.t_s + self.comm[i].heartbeat_s;
    }

    /// Handles one frame received on `bus`.
    pub fn on_frame(&mut self, bus: usize, frame: &Frame) {
        if let Some(i) = self.sdo_device(bus, frame) {
            let mut dict = DeviceDictionary {
                od: &mut self.od[i],
                kind: Kind::of(Device::ALL[i]),
            };
            if let Some(answer) = self.sdo[i].on_frame(frame, &mut dict) {
                self.push(bus, answer);
            }
            self.refresh_comm(i);
            return;
        }
        match self.router.decode(frame) {
            Ok(ToDevices::Nmt(cmd, node)) => self.on_nmt(bus, cmd, node),
            Ok(ToDevices::Sync(c)) => {
                self.check_sync_length(bus, c.is_some());
                self.on_sync_frame(bus, c)
            }
            Ok(ToDevices::ValveCommand(d, cmd)) => {
                let v = valve_index(d).expect("valve");
                if self.nmt[dev_index(d)] == NmtState::Operational {
                    self.on_valve_command(d, v, cmd);
                }
            }
            Ok(ToDevices::ControllerHeartbeat(_)) => self.last_controller_hb_s = Some(self.t_s),
            Err(drivers::router::RejectReason::UnknownId) => {} // other devices' traffic
            Err(r) => self.rejects.count(r),
        }
    }

    /// A valve's RPDO: taken at the next SYNC (synchronous), or on receipt: at once in real
    /// time, at its arrival instant in lock-step (the plant catches up to it at the next SYNC).
    fn on_valve_command(&mut self, d: Device, v: usize, cmd: ValveCommand) {
        if !self.comm[d].rpdo_on_receipt {
            self.valves[v].pending = Some(cmd);
        } else if self.cfg.lockstep {
            self.valves[v].on_receipt = Some(cmd);
        } else {
            self.apply_now(d, v, cmd);
        }
    }

    /// `cmd` takes effect on valve `v` now (a state change is an event).
    fn apply_now(&mut self, d: Device, v: usize, cmd: ValveCommand) {
        let before = self.valves[v].state;
        self.valves[v].apply(cmd);
        if self.valves[v].state != before {
            self.event(Event::Valve(d, self.valves[v].state));
        }
    }

    /// Whether a valve takes its commands on receipt (the lock-step plant then advances
    /// when the next cycle begins, through the commands' arrival instants).
    fn any_on_receipt(&self) -> bool {
        self.comm[Device::ValveT].rpdo_on_receipt || self.comm[Device::ValveD].rpdo_on_receipt
    }

    /// Lock-step with a valve on receipt: the period since the last SYNC, played now that
    /// every command of that cycle is in: up to each arrival instant with the command before
    /// it, then with the new one.
    fn catch_up(&mut self) {
        let owed = std::mem::take(&mut self.owed_s);
        if owed <= 0.0 {
            return;
        }
        let arrival = self.cfg.command_arrival_s;
        let order = if arrival[0] <= arrival[1] {
            [0, 1]
        } else {
            [1, 0]
        };
        let mut done = 0.0;
        for v in order {
            let Some(cmd) = self.valves[v].on_receipt.take() else {
                continue;
            };
            let at = arrival[v].clamp(0.0, owed);
            if at > done {
                self.advance(at - done);
                done = at;
            }
            self.apply_now([Device::ValveT, Device::ValveD][v], v, cmd);
        }
        if owed > done {
            self.advance(owed - done);
        }
    }

    /// NMT received on `bus` reaches the devices on that bus. A reset-node to all nodes,
    /// once it has arrived on every bus, also power-cycles the emulated bench: plant at rest,
    /// bench time 0, noise reseeded, faults re-armed (the start of every run).
    fn on_nmt(&mut self, bus: usize, cmd: NmtCommand, node: u8) {
        let buses = self.cfg.bus_map.bus_count().min(2);
        for d in Device::ALL {
            if (node != 0 && node != self.cfg.nodes.of(d))
                || (buses > 1 && self.cfg.bus_map.of(d) != bus)
            {
                continue;
            }
            match cmd {
                NmtCommand::Start => self.set_nmt(d, NmtState::Operational),
                NmtCommand::Stop => self.set_nmt(d, NmtState::Stopped),
                NmtCommand::PreOperational => self.set_nmt(d, NmtState::PreOperational),
                NmtCommand::ResetNode | NmtCommand::ResetCommunication => {
                    // a device with the `no_boot_up` fault is seen booting only when reset
                    // on its own
                    let announce = node != 0
                        || self
                            .faults
                            .active(FaultKind::NoBootUp, Some(d), self.t_s)
                            .is_none();
                    self.reset_dictionary(dev_index(d));
                    self.set_nmt_announced(d, NmtState::BootUp, announce);
                    self.set_nmt_announced(d, NmtState::PreOperational, announce);
                }
            }
        }
        if cmd == NmtCommand::ResetNode && node == 0 && bus < 2 {
            // One reset event reaches every bus; the first of its frames power-cycles.
            if self.reset_seen[bus] || !self.reset_seen.iter().any(|&r| r) {
                self.reset_seen = [false; 2];
                self.power_cycle();
            }
            self.reset_seen[bus] = true;
            if self.reset_seen[..buses].iter().all(|&r| r) {
                self.reset_seen = [false; 2];
            }
        }
    }

    /// Back to the state of a freshly built emulator, but for the devices' NMT states.
    fn power_cycle(&mut self) {
        self.sync_counter = None;
        self.sync_done = [false; 2];
        self.state = plant::initial_state(&self.params);
        self.t_s = 0.0;
        self.owed_s = 0.0;
        self.sync_waiting = [None; 2];
        self.syncs = 0;
        self.last_sync_s = 0.0;
        self.last_controller_hb_s = None;
        self.next_heartbeat_s = self.comm.map(|c| c.heartbeat_s);
        self.sensors = SensorModel::new(self.seed);
        self.fault_started.iter_mut().for_each(|f| *f = false);
        self.stuck = PerDevice::splat(None);
        self.late = PerDevice::splat([None; LATE_RING]);
        for v in &mut self.valves {
            v.pending = None;
            v.on_receipt = None;
            v.active_cmd_v = 0.0;
            v.last_control = 0;
        }
    }

    /// SYNC on `bus`. The first SYNC of a cycle (whichever bus brings it) samples every
    /// sensor once; each bus's devices then apply their RPDOs and send their TPDOs when their
    /// own bus's SYNC arrives, as real devices do. In lock-step the plant advances one period
    /// once the SYNC has arrived on every bus: by then every RPDO of the previous cycle is in
    /// (frames keep their order per bus), whatever the interleaving of the buses.
    fn on_sync_frame(&mut self, bus: usize, counter: Option<u8>) {
        let buses = self.cfg.bus_map.bus_count().min(2);
        if bus >= buses {
            return;
        }
        // lock-step with a valve on receipt over two buses: the cycle begins once its SYNC is
        // in on both, so that both valves' commands (each sent before its bus's SYNC) are in
        // before the plant catches up through them, whatever order the buses deliver in
        if self.cfg.lockstep && buses > 1 && self.any_on_receipt() {
            if self.sync_waiting[bus].is_some() {
                return; // a repeated SYNC on this bus
            }
            self.sync_waiting[bus] = Some(counter);
            if self.sync_waiting[..buses].iter().any(Option::is_none) {
                return;
            }
            for b in 0..buses {
                let c = self.sync_waiting[b].take().flatten();
                self.sync_on_bus(b, c);
            }
            return;
        }
        self.sync_on_bus(bus, counter);
    }

    /// The SYNC on `bus` as the devices there act on it.
    fn sync_on_bus(&mut self, bus: usize, counter: Option<u8>) {
        let buses = self.cfg.bus_map.bus_count().min(2);
        // a SYNC without a counter is the next cycle's once this bus had the current one's
        let counter = counter.unwrap_or_else(|| match self.sync_counter {
            Some(c) if !self.sync_done[bus] => c,
            Some(c) => canopen::next_sync_counter(c),
            None => 1,
        });
        if self.sync_counter != Some(counter) {
            self.catch_up();
            self.begin_sync(counter);
        }
        if self.sync_done[bus] {
            return; // a repeated SYNC on this bus
        }
        self.sync_done[bus] = true;
        for (i, d) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
            if self.on_bus(d, bus)
                && self.nmt[dev_index(d)] == NmtState::Operational
                && !self.sync_ignored[d]
            {
                let before = self.valves[i].state;
                self.valves[i].apply_pending();
                if self.valves[i].state != before {
                    self.event(Event::Valve(d, self.valves[i].state));
                }
            }
        }
        if bus == 0 {
            self.watchdog();
        }
        self.send_tpdos(bus, counter);
        if self.heartbeat_due.iter().any(|&d| d) {
            for d in Device::ALL {
                if !self.heartbeat_due[dev_index(d)] {
                    continue;
                }
                let hb_lost = self
                    .faults
                    .active(FaultKind::HeartbeatLoss, Some(d), self.t_s)
                    .is_some();
                if self.on_bus(d, bus) && !self.silent(d) && !hb_lost {
                    let hb = canopen::heartbeat_frame(self.cfg.nodes.of(d), self.nmt[dev_index(d)]);
                    self.push(bus, hb);
                }
            }
        }
        if self.sync_done[..buses].iter().all(|&d| d) && self.cfg.lockstep {
            if self.any_on_receipt() {
                self.owed_s += self.cfg.period_s;
            } else {
                self.advance(self.cfg.period_s);
            }
        }
    }

    /// CiA 301: a device whose 0x1019 is 0 expects a SYNC without data, one with a counter
    /// overflow value a SYNC with a counter; another length is a protocol error (EMCY 0x8240,
    /// "unexpected SYNC data length", once until it is right again), and the device ignores
    /// that SYNC (CANopenNode does the same).
    fn check_sync_length(&mut self, bus: usize, has_counter: bool) {
        for d in Device::ALL {
            if !self.on_bus(d, bus) || self.nmt[d] == NmtState::Stopped {
                continue;
            }
            let wrong = has_counter != (self.comm[d].sync_overflow > 0);
            if wrong && !self.sync_ignored[d] {
                self.emcy(
                    d,
                    Emcy {
                        error_code: emcy_code::SYNC_LENGTH,
                        error_register: 0x11,
                        fault_code: 0,
                    },
                );
            }
            self.sync_ignored[d] = wrong;
        }
    }

    /// Whether `d` sits on `bus` (with one bus, everything does).
    fn on_bus(&self, d: Device, bus: usize) -> bool {
        self.cfg.bus_map.bus_count() < 2 || self.cfg.bus_map.of(d) == bus
    }

    /// The first SYNC of a cycle: faults, the one sensor sample of this SYNC, heartbeat timing.
    fn begin_sync(&mut self, counter: u8) {
        self.sync_counter = Some(counter);
        self.sync_done = [false; 2];
        self.syncs += 1;
        self.last_sync_s = self.t_s;
        self.start_faults();
        let p = self.params;
        let truth = Readings::of_state(&self.state, &p, self.supply_pa());
        let scale = self
            .faults
            .active(FaultKind::NoiseBurst, None, self.t_s)
            .map_or(1.0, |f| f.value.unwrap_or(50.0));
        self.readings = self.sensors.sample(&truth, &p, scale);
        for i in 0..6 {
            let period = self.comm[i].heartbeat_s;
            self.heartbeat_due[i] = period > 0.0 && self.t_s + 1e-12 >= self.next_heartbeat_s[i];
            if self.heartbeat_due[i] {
                self.next_heartbeat_s[i] += period;
            }
        }
        self.send_flood();
    }

    fn start_faults(&mut self) {
        for i in 0..self.faults.faults.len() {
            let f = self.faults.faults[i];
            if !self.fault_started[i] && f.active(self.t_s) {
                self.fault_started[i] = true;
                self.event(Event::FaultStarted(f.kind));
                if f.kind == FaultKind::ValveFault {
                    for d in [Device::ValveT, Device::ValveD] {
                        if f.hits(d) {
                            self.set_valve(d, ValveState::FaultReaction);
                            self.emcy(
                                d,
                                Emcy {
                                    error_code: emcy_code::HARDWARE,
                                    error_register: 0x01,
                                    fault_code: 1,
                                },
                            );
                        }
                    }
                }
                if f.kind == FaultKind::Reboot {
                    for d in Device::ALL.into_iter().filter(|&d| f.hits(d)) {
                        self.reset_dictionary(dev_index(d));
                        self.set_nmt(d, NmtState::BootUp);
                        self.set_nmt(d, NmtState::PreOperational);
                    }
                }
                if f.kind == FaultKind::SupplyLoss {
                    self.emcy(
                        Device::Supply,
                        Emcy {
                            error_code: emcy_code::PRESSURE,
                            error_register: 0x01,
                            fault_code: 3,
                        },
                    );
                }
            }
        }
    }

    fn emcy(&mut self, d: Device, e: Emcy) {
        self.event(Event::Emcy(d, e.error_code));
        if !self.silent(d) {
            let f = e.frame(self.cfg.nodes.of(d));
            self.push(self.cfg.bus_map.of(d), f);
        }
    }

    /// The valves' own watchdog: without the controller's heartbeat they hold, fail-safe.
    /// Each valve consumes the controller's heartbeat with the time its 0x1016:1 gives.
    fn watchdog(&mut self) {
        for (i, d) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
            let timeout = self.comm[dev_index(d)].consumer_timeout_s;
            let stale = self
                .last_controller_hb_s
                .zip(timeout)
                .is_some_and(|(t, to)| self.t_s - t > to);
            if stale {
                self.valve_communication_lost(i);
            }
        }
    }

    /// SYNC or heartbeat lost (the shell calls this on a wall-clock SYNC timeout): every
    /// enabled valve goes to HOLD with the fail-safe spool command and sends EMCY.
    pub fn communication_lost(&mut self) {
        for i in 0..2 {
            self.valve_communication_lost(i);
        }
    }

    fn valve_communication_lost(&mut self, i: usize) {
        let d = [Device::ValveT, Device::ValveD][i];
        if matches!(self.valves[i].state, ValveState::Active) {
            // the fault reaction of a valve that lost its master: FAULT_HOLD, reset needed
            self.set_valve(d, ValveState::FaultReaction);
            self.emcy(
                d,
                Emcy {
                    error_code: emcy_code::COMMUNICATION,
                    error_register: 0x11,
                    fault_code: 2,
                },
            );
        }
    }

    /// Supply pressure available now (a supply-loss or -sag fault ramps it down over 50 ms).
    fn supply_pa(&self) -> f64 {
        let nominal = self.params.fluid.p_s_pa;
        let fault = self
            .faults
            .active(FaultKind::SupplyLoss, None, self.t_s)
            .map(|f| (f, 2e6))
            .or_else(|| {
                self.faults
                    .active(FaultKind::SupplySag, None, self.t_s)
                    .map(|f| (f, 6e6))
            });
        match fault {
            Some((f, default_pa)) => {
                let floor = (self.params.fluid.p_0_pa + 1e5).min(nominal);
                let low = f.value.unwrap_or(default_pa).min(nominal).max(floor);
                let k = ((self.t_s - f.at_s) / 0.05).clamp(0.0, 1.0);
                nominal + k * (low - nominal)
            }
            None => nominal,
        }
    }

    /// The TPDOs of the devices on `bus`, from this SYNC's sample. The supply unit sends on
    /// every 10th SYNC counter (1, 11, 21, ...), so a lost SYNC does not shift its cycle.
    fn send_tpdos(&mut self, bus: usize, sync: u8) {
        let rs = self.readings_per_device();
        self.send_valve_status(bus, sync, &rs);
        self.send_sensor_samples(bus, sync, &rs);
    }

    /// This SYNC's readings as each device reports them: a stuck sensor keeps answering
    /// every SYNC with the value it had when it stuck.
    fn readings_per_device(&mut self) -> PerDevice<Readings> {
        let mut rs = PerDevice::splat(self.readings);
        for (i, d) in Device::ALL.into_iter().enumerate() {
            if self
                .faults
                .active(FaultKind::Stuck, Some(d), self.t_s)
                .is_some()
            {
                rs[i] = *self.stuck[i].get_or_insert(self.readings);
            } else {
                self.stuck[i] = None;
            }
        }
        rs
    }

    /// The valve amplifiers' status TPDOs on `bus`.
    fn send_valve_status(&mut self, bus: usize, sync: u8, rs: &PerDevice<Readings>) {
        for (i, d) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
            if !self.on_bus(d, bus) {
                continue;
            }
            let side = if i == 0 {
                &self.params.tested
            } else {
                &self.params.disturbance
            };
            let r = rs[dev_index(d)];
            let (spool, pa, pb) = if i == 0 {
                (r.spool_t_v, r.p_a_t_pa, r.p_b_t_pa)
            } else {
                (r.spool_d_v, r.p_a_d_pa, r.p_b_d_pa)
            };
            let v = &self.valves[i];
            let comm = self.comm[d];
            let cmd = v.spool_input_v(comm.setpoint_via_bus);
            let s = ValveStatus {
                // CiA 408: bit 10 when the set-point limit (0x6320/0x6321, ±100 %) clamps the
                // set-point; bit 11 when the spool is further from its set-point than the
                // monitoring window (here 10 % of full scale: a stuck or broken spool)
                status: StatusWord {
                    limit_touched: v.active_cmd_v.abs() >= comm.spool.full_scale_v,
                    control_deviation: (spool - side.valve.limited_input_v(cmd)).abs()
                        > 0.1 * comm.spool.full_scale_v,
                    ..StatusWord::of(v.state)
                },
                sync: Some(sync),
                spool_v: spool,
                p_a_pa: pa,
                p_b_pa: pb,
            };
            if let Some((cob, l)) = self.tpdo_due(d, sync) {
                self.emit(d, s.encode(&l, cob, &comm.spool));
            }
            if let Some((cob, every, l)) = comm.tpdo2
                && u64::from(sync - 1).is_multiple_of(u64::from(every.max(1)))
                && self.nmt[d] == NmtState::Operational
                && !self.silent(d)
                && !self.sync_ignored[d]
                && let Ok(f) = s.encode(&l, cob, &comm.spool)
            {
                self.push(self.cfg.bus_map.of(d), f);
            }
        }
    }

    /// A CiA 404 input's status byte: not valid while a `sensor_invalid` fault is on it.
    fn ai_status(&self, d: Device) -> u8 {
        let invalid = self
            .faults
            .active(FaultKind::SensorInvalid, Some(d), self.t_s);
        if invalid.is_some() {
            drivers::devices::ai_status::NOT_VALID
        } else {
            0
        }
    }

    /// The load cell's, the position sensors' and (every 10th SYNC) the supply's TPDOs.
    fn send_sensor_samples(&mut self, bus: usize, sync: u8, rs: &PerDevice<Readings>) {
        let r = |d: Device| rs[dev_index(d)];
        if self.on_bus(Device::Force, bus)
            && let Some((cob, l)) = self.tpdo_due(Device::Force, sync)
        {
            let f = ForceSample {
                force_n: r(Device::Force).force_n + self.params.sensors.force_zero_offset_n,
                status: self.ai_status(Device::Force),
                sync: Some(sync),
            };
            self.emit(Device::Force, f.encode(&l, cob));
        }
        for (d, pos_m, speed_m_s) in [
            (
                Device::PositionT,
                r(Device::PositionT).pos_t_m,
                r(Device::PositionT).speed_t_m_s,
            ),
            (
                Device::PositionD,
                r(Device::PositionD).pos_d_m,
                r(Device::PositionD).speed_d_m_s,
            ),
        ] {
            if self.on_bus(d, bus)
                && let Some((cob, l)) = self.tpdo_due(d, sync)
            {
                let p = PositionSample {
                    pos_m,
                    speed_m_s,
                    status: 0,
                    sync: Some(sync),
                };
                self.emit(d, p.encode(&l, cob));
            }
        }
        if self.on_bus(Device::Supply, bus)
            && let Some((cob, l)) = self.tpdo_due(Device::Supply, sync)
        {
            let fl = self.params.fluid;
            let s = SupplySample {
                p_supply_pa: r(Device::Supply).p_supply_pa,
                p_return_pa: fl.p_0_pa,
                oil_temp_c: fl.oil_temp_c,
                status: self.ai_status(Device::Supply),
                sync: Some(sync),
            };
            self.emit(Device::Supply, s.encode(&l, cob));
        }
    }

    /// Device `d`'s TPDO COB-ID and layout if it sends at SYNC counter `sync`: synchronous
    /// transmission type n sends on every n-th counter (1, 1 + n, ...), so a lost SYNC does
    /// not shift its cycle.
    fn tpdo_due(&self, d: Device, sync: u8) -> Option<(u32, PdoLayout)> {
        if self.sync_ignored[d] {
            return None;
        }
        let (cob, every, layout) = self.comm[dev_index(d)].tpdo?;
        u64::from(sync - 1)
            .is_multiple_of(u64::from(every.max(1)))
            .then_some((cob, layout))
    }

    /// Sends a device's TPDO through the fault filters (dropout, stuck, late, wrong DLC).
    fn emit(&mut self, d: Device, frame: Result<Frame, drivers::devices::CodecError>) {
        let i = dev_index(d);
        if self.nmt[i] != NmtState::Operational || self.silent(d) {
            return;
        }
        let Ok(mut f) = frame else { return };
        let t = self.t_s;
        let slot = (self.syncs % LATE_RING as u64) as usize;
        self.late[i][slot] = Some(f);
        if let Some(late) = self.faults.active(FaultKind::LateTpdo, Some(d), t) {
            let k = (late.value.unwrap_or(3.0) as u64).min(LATE_RING as u64 - 1);
            let old = ((self.syncs + LATE_RING as u64 - k) % LATE_RING as u64) as usize;
            match self.late[i][old] {
                Some(x) => f = x,
                None => return,
            }
        }
        if self
            .faults
            .active(FaultKind::WrongDlc, Some(d), t)
            .is_some()
        {
            f = Frame::classic(f.id, &f.data()[..f.len().saturating_sub(1)])
                .expect("shorter frame");
        }
        self.push(self.cfg.bus_map.of(d), f);
    }

    fn send_flood(&mut self) {
        if let Some(f) = self.faults.active(FaultKind::UnknownFlood, None, self.t_s) {
            let n = (f.value.unwrap_or(20.0) as usize).min(FLOOD_MAX_FRAMES);
            for k in 0..n {
                let id = 0x600 + (k as u32 % 0x7F);
                let frame = Frame::classic(id, &[k as u8; 8]).expect("flood frame");
                self.push(k % self.cfg.bus_map.bus_count(), frame);
            }
        }
    }

    /// Advances the plant by `dt_s` in equal RK4 steps of at most `max_step_s`, inputs held.
    pub fn advance(&mut self, dt_s: f64) {
        let p = &self.params;
        let substeps = p.substeps(dt_s);
        let h = dt_s / substeps as f64;
        let mut inp = Inputs {
            u_t_v: self.valves[0].spool_input_v(self.comm[Device::ValveT].setpoint_via_bus),
            u_d_v: self.valves[1].spool_input_v(self.comm[Device::ValveD].setpoint_via_bus),
            p_s_pa: self.supply_pa(),
            x_d_imposed_m: 0.0,
            v_d_imposed_m_s: 0.0,
        };
        // Paper mode: the disturbance axis is an ideal velocity source, unloaded by the force.
        if p.paper_mode {
            let (v, c) = (&p.disturbance.valve, &p.disturbance.cylinder);
            let u = v.limited_input_v(inp.u_d_v);
            let dp = (0.5 * (inp.p_s_pa - p.fluid.p_0_pa)).max(0.0);
            inp.v_d_imposed_m_s = u * v.k_sv_m_per_v * v.k_d * dp.sqrt() / c.a_p_m2;
        }
        let tau = p.sensors.anti_alias_tau_s;
        let mut held = inp.held(p);
        for _ in 0..substeps {
            held.x_d_imposed_m = self.state[plant::D + plant::X] + held.v_d_imposed_m_s * h;
            self.state = plant::rk4_step(&self.state, &held, &self.params, h);
            if tau > 0.0 {
                let truth = Readings::of_state(&self.state, &self.params, held.p_s_pa);
                self.sensors.track(&truth, h, tau);
            }
        }
        self.t_s += dt_s;
    }

    /// Whether a bus-off fault holds bus `bus` now.
    pub fn bus_off(&self, bus: usize) -> bool {
        self.faults
            .active(FaultKind::BusOff, None, self.t_s)
            .is_some_and(|f| f.value.unwrap_or(0.0) as usize == bus)
    }

    /// The valve states (tested, disturbance).
    pub fn valve_states(&self) -> [ValveState; 2] {
        [self.valves[0].state, self.valves[1].state]
    }
}

fn valve_index(d: Device) -> Option<usize> {
    match d {
        Device::ValveT => Some(0),
        Device::ValveD => Some(1),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bench_config::faults::Fault;
    use drivers::canopen::{heartbeat_frame, nmt_frame, sync_frame};
    use drivers::devices::control_word;
    use drivers::router::{ControllerRouter, ToController};

    fn emu(faults: Vec<Fault>) -> Emulator {
        Emulator::new(
            PlantParams::default(),
            EmulatorConfig::default(),
            3,
            FaultSchedule { faults },
        )
    }

    fn both(e: &mut Emulator, f: &Frame) {
        e.on_frame(0, f);
        e.on_frame(1, f);
    }

    /// Writes `v` into `index:0` of every device over SDO (as the boot does).
    fn write_all_devices(e: &mut Emulator, index: u16, v: &[u8]) {
        let n = NodeIds::default();
        let map = EmulatorConfig::default().bus_map;
        for d in Device::ALL {
            let mut c = drivers::sdo::SdoClient::new(n.of(d), 1_000_000);
            let f = c.download(index, 0, v, 0).unwrap();
            e.on_frame(map.of(d), &f);
        }
    }

    /// Sets every device's SYNC counter (0x1019 = 240, as the boot does), starts every node
    /// and returns the frames of the first SYNC.
    fn started(e: &mut Emulator) -> Vec<(usize, Frame)> {
        write_all_devices(e, 0x1019, &[240]);
        e.drain_outbox().for_each(drop);
        both(e, &nmt_frame(NmtCommand::Start, 0));
        both(e, &sync_frame(1));
        e.drain_outbox().collect()
    }

    fn decoded(frames: &[(usize, Frame)], sync: u8) -> Vec<ToController> {
        let r = ControllerRouter::hivc(NodeIds::default());
        frames
            .iter()
            .filter_map(|(_, f)| r.decode(f, sync).ok())
            .collect()
    }

    fn command(e: &mut Emulator, control: u16, v: f64) {
        let n = NodeIds::default();
        e.on_frame(
            0,
            &ValveCommand {
                control,
                spool_cmd_v: v,
            }
            .encode(n.rpdo(Device::ValveT), &SpoolScale::default())
            .unwrap(),
        );
        e.on_frame(
            1,
            &ValveCommand {
                control,
                spool_cmd_v: 0.0,
            }
            .encode(n.rpdo(Device::ValveD), &SpoolScale::default())
            .unwrap(),
        );
        both(e, &heartbeat_frame(n.controller, NmtState::Operational));
    }

    /// Both valves take their set-point from the bus (0x6042 = 1) in spool position closed
    /// loop (0x6043 = 2), written over SDO as the boot does.
    fn setpoint_via_bus(e: &mut Emulator) {
        let n = NodeIds::default();
        for (d, bus) in [(Device::ValveT, 0), (Device::ValveD, 1)] {
            for (index, v) in [(0x6042u16, vec![1u8]), (0x6043, vec![2, 0])] {
                let mut c = drivers::sdo::SdoClient::new(n.of(d), 1_000_000);
                let f = c.download(index, 0, &v, 0).unwrap();
                e.on_frame(bus, &f);
            }
        }
        let answers: Vec<_> = e
            .drain_outbox()
            .filter(|(_, f)| (0x580..0x600).contains(&f.id))
            .collect();
        assert!(
            answers.len() == 4 && answers.iter().all(|(_, f)| f.data()[0] == 0x60),
            "written: {answers:?}"
        );
    }

    /// The enable sequence of the CiA 408 state machine: DISABLED, HOLD, ACTIVE.
    fn activate(e: &mut Emulator, mut counter: u8) -> u8 {
        for cw in [
            control_word::DISABLED,
            control_word::HOLD,
            control_word::ACTIVE,
        ] {
            command(e, cw, 0.0);
            both(e, &sync_frame(counter));
            counter += 1;
        }
        counter
    }

    #[test]
    fn devices_boot_then_answer_sync_with_one_tpdo_each_on_their_bus() {
        let mut e = emu(vec![]);
        let boot: Vec<_> = e.drain_outbox().collect();
        assert!(
            boot.iter()
                .filter(|(_, f)| f.id == 0x710 && f.data() == [0])
                .count()
                == 1,
            "boot-up heartbeat"
        );
        let frames = started(&mut e);
        let msgs = decoded(&frames, 1);
        let tpdos = |kind: fn(&ToController) -> bool| msgs.iter().filter(|m| kind(m)).count();
        assert_eq!(tpdos(|m| matches!(m, ToController::Valve(..))), 2);
        assert_eq!(tpdos(|m| matches!(m, ToController::Force(_))), 1);
        assert_eq!(tpdos(|m| matches!(m, ToController::Position(..))), 2);
        assert_eq!(
            tpdos(|m| matches!(m, ToController::Supply(_))),
            1,
            "SYNC counter 1 carries the supply TPDO"
        );
        // each on its own bus: the tested side on 0, the disturbance side and supply on 1
        for (bus, f) in &frames {
            match f.id {
                0x190 | 0x1A0 | 0x1B0 => assert_eq!(*bus, 0),
                0x191 | 0x1B1 | 0x1C0 => assert_eq!(*bus, 1),
                _ => {}
            }
        }
        both(&mut e, &sync_frame(2));
        let f2: Vec<_> = e.drain_outbox().collect();
        assert!(
            !decoded(&f2, 2)
                .iter()
                .any(|m| matches!(m, ToController::Supply(_))),
            "no supply TPDO on counter 2"
        );
    }

    #[test]
    fn the_plant_waits_for_sync_on_every_bus() {
        let mut e = emu(vec![]);
        started(&mut e);
        let t = e.time_s();
        e.on_frame(0, &sync_frame(2));
        assert_eq!(e.time_s(), t, "only bus 0 has seen SYNC 2");
        e.on_frame(1, &sync_frame(2));
        assert!((e.time_s() - t - 1e-3).abs() < 1e-12);
        e.on_frame(1, &sync_frame(2));
        assert!(
            (e.time_s() - t - 1e-3).abs() < 1e-12,
            "a repeated SYNC does nothing"
        );
    }

    #[test]
    fn the_valve_steps_disabled_hold_active_and_applies_rpdos_at_the_next_sync() {
        let mut e = emu(vec![]);
        started(&mut e);
        setpoint_via_bus(&mut e);
        assert_eq!(e.valve_states(), [ValveState::Init; 2]);
        // CiA 402's enable (bit 0) only disables a CiA 408 valve: it never becomes active
        command(&mut e, 0x0001, 0.2);
        both(&mut e, &sync_frame(2));
        assert_eq!(e.valve_states()[0], ValveState::Disabled);
        command(&mut e, control_word::HOLD, 0.2);
        both(&mut e, &sync_frame(3));
        assert_eq!(e.valve_states()[0], ValveState::Hold);
        command(&mut e, control_word::ACTIVE, 0.2);
        assert_eq!(e.valve_states()[0], ValveState::Hold, "not before the SYNC");
        let spool_before = e.state()[plant::T + plant::XV];
        both(&mut e, &sync_frame(4));
        assert_eq!(e.valve_states()[0], ValveState::Active);
        assert!(
            e.state()[plant::T + plant::XV] > spool_before + 1e-6,
            "the spool moves once the command is in force"
        );
        // DISABLED: through HOLD to DISABLED at once, the spool returns
        command(&mut e, control_word::DISABLED, 0.2);
        both(&mut e, &sync_frame(5));
        assert_eq!(e.valve_states()[0], ValveState::Disabled);
    }

    /// RPDO1 asynchronous (0x1400:2 = 255): in lock-step the command acts from its arrival
    /// instant after the SYNC, not at the next SYNC. The expectation is the valve's own
    /// second-order lag (model notes §2: ω = 628 rad/s, ζ = 0.77, K_sv) from rest over the
    /// rest of the period, written out: x_v(τ) = K_sv·u·(1 − e^{−ζωτ}(cos ω_d τ +
    /// ζ/√(1−ζ²)·sin ω_d τ)). Two buses deliver in any order: bus 1's SYNC before bus 0's
    /// command changes nothing.
    #[test]
    fn an_rpdo_on_receipt_acts_from_its_arrival_instant() {
        let arrival_s = 0.6e-3;
        let cfg = EmulatorConfig {
            command_arrival_s: [arrival_s; 2],
            ..EmulatorConfig::default()
        };
        let mut e = Emulator::new(PlantParams::default(), cfg, 3, FaultSchedule::default());
        started(&mut e);
        setpoint_via_bus(&mut e);
        let n = NodeIds::default();
        for (d, bus) in [(Device::ValveT, 0), (Device::ValveD, 1)] {
            let mut c = drivers::sdo::SdoClient::new(n.of(d), 1_000_000);
            e.on_frame(bus, &c.download(0x1400, 2, &[255], 0).unwrap());
        }
        let acks = e
            .drain_outbox()
            .filter(|(_, f)| f.data()[0] == 0x60)
            .count();
        assert_eq!(acks, 2, "both valves take transmission type 255");
        let c = activate(&mut e, 2);
        assert_eq!(e.valve_states(), [ValveState::Active; 2]);
        let rest = e.state()[plant::T + plant::XV];
        assert!(rest.abs() < 1e-12);
        let u = 0.05; // below the input limit's knee (0.09 V): the lag is linear
        // bus 1's SYNC first, then the tested valve's command and SYNC on bus 0
        e.on_frame(
            1,
            &ValveCommand {
                control: control_word::ACTIVE,
                spool_cmd_v: 0.0,
            }
            .encode(n.rpdo(Device::ValveD), &SpoolScale::default())
            .unwrap(),
        );
        e.on_frame(1, &sync_frame(c));
        e.on_frame(
            0,
            &ValveCommand {
                control: control_word::ACTIVE,
                spool_cmd_v: u,
            }
            .encode(n.rpdo(Device::ValveT), &SpoolScale::default())
            .unwrap(),
        );
        e.on_frame(0, &sync_frame(c));
        let v = PlantParams::default().tested.valve;
        let (w, z) = (v.omega_rad_s, v.zeta);
        let tau = 1e-3 - arrival_s;
        let wd = w * (1.0 - z * z).sqrt();
        let want = v.k_sv_m_per_v
            * u
            * (1.0
                - (-z * w * tau).exp()
                    * ((wd * tau).cos() + z / (1.0 - z * z).sqrt() * (wd * tau).sin()));
        let got = e.state()[plant::T + plant::XV];
        assert!(
            (got / want - 1.0).abs() < 0.01,
            "spool {got:e} m after {tau} s, the lag says {want:e}"
        );
    }

    /// Out of the box the set-point comes locally (0x6042 = 2): ACTIVE, the bus command does
    /// not move the spool until the device mode says "via the bus".
    #[test]
    fn a_bus_set_point_acts_only_in_device_mode_bus() {
        let mut e = emu(vec![]);
        started(&mut e);
        let c = activate(&mut e, 2);
        assert_eq!(e.valve_states()[0], ValveState::Active);
        let before = e.state()[plant::T + plant::XV];
        command(&mut e, control_word::ACTIVE, 0.2);
        both(&mut e, &sync_frame(c));
        both(&mut e, &sync_frame(c + 1));
        assert!((e.state()[plant::T + plant::XV] - before).abs() < 1e-9);
        setpoint_via_bus(&mut e);
        command(&mut e, control_word::ACTIVE, 0.2);
        both(&mut e, &sync_frame(c + 2));
        both(&mut e, &sync_frame(c + 3));
        assert!(e.state()[plant::T + plant::XV] > before + 1e-6);
    }

    #[test]
    fn without_the_controller_heartbeat_the_valves_go_to_fault_hold_and_send_emcy() {
        let mut e = emu(vec![]);
        started(&mut e);
        let c = activate(&mut e, 2);
        assert_eq!(e.valve_states(), [ValveState::Active; 2]);
        e.drain_outbox().for_each(drop);
        let mut emcy = Vec::new();
        for k in 0..400u64 {
            // the controller keeps sending RPDOs and SYNC but no heartbeat
            let n = NodeIds::default();
            e.on_frame(
                0,
                &ValveCommand {
                    control: control_word::ACTIVE,
                    spool_cmd_v: 0.0,
                }
                .encode(n.rpdo(Device::ValveT), &SpoolScale::default())
                .unwrap(),
            );
            both(&mut e, &sync_frame(canopen::sync_counter(k + c as u64)));
            emcy.extend(
                e.drain_outbox()
                    .filter(|(_, f)| f.id == 0x090)
                    .map(|(_, f)| f),
            );
        }
        assert_eq!(
            e.valve_states(),
            [ValveState::FaultHold; 2],
            "the amplifiers' own fault reaction"
        );
        let first = Emcy::parse(emcy.first().expect("EMCY sent").data()).unwrap();
        assert_eq!(first.error_code, emcy_code::COMMUNICATION);
        // a fault is latched: ACTIVE does not release it, a rising reset bit does
        command(&mut e, control_word::ACTIVE, 0.0);
        both(&mut e, &sync_frame(200));
        assert_eq!(e.valve_states()[0], ValveState::FaultHold);
        command(&mut e, control_word::HOLD | control_word::R, 0.0);
        both(&mut e, &sync_frame(201));
        assert_eq!(e.valve_states()[0], ValveState::Hold);
        command(&mut e, control_word::ACTIVE, 0.0);
        both(&mut e, &sync_frame(202));
        assert_eq!(e.valve_states()[0], ValveState::Active);
    }

    /// CiA 301: a device whose 0x1019 is 0 takes a SYNC without data; a SYNC with a counter
    /// is a protocol error (EMCY 0x8240) and is ignored until 0x1019 says otherwise.
    #[test]
    fn a_sync_of_the_wrong_length_is_an_emcy_and_ignored() {
        let mut e = emu(vec![]);
        e.drain_outbox().for_each(drop);
        both(&mut e, &nmt_frame(NmtCommand::Start, 0));
        both(&mut e, &sync_frame(1));
        let frames: Vec<_> = e.drain_outbox().collect();
        let tpdos = |f: &[(usize, Frame)]| {
            f.iter()
                .filter(|(_, f)| (0x180..0x300).contains(&f.id))
                .count()
        };
        assert_eq!(tpdos(&frames), 0, "no TPDO answers the SYNC");
        let emcy: Vec<u16> = frames
            .iter()
            .filter(|(_, f)| (0x81..0x100).contains(&f.id))
            .filter_map(|(_, f)| Emcy::parse(f.data()).map(|x| x.error_code))
            .collect();
        assert_eq!(emcy, [emcy_code::SYNC_LENGTH; 6], "one EMCY per device");
        both(&mut e, &sync_frame(2));
        assert!(
            e.drain_outbox()
                .all(|(_, f)| !(0x81..0x100).contains(&f.id)),
            "reported once"
        );
        // without data it is right for 0x1019 = 0
        both(&mut e, &canopen::sync_frame_of(None));
        let frames: Vec<_> = e.drain_outbox().collect();
        // TPDO1 of each but the supply (every 10th SYNC: this is the third), the valves' TPDO2s
        assert_eq!(tpdos(&frames), 5 + 2);
    }

    #[test]
    fn a_valve_fault_needs_a_rising_reset_bit() {
        let mut e = emu(vec![Fault {
            kind: FaultKind::ValveFault,
            device: Some(Device::ValveT),
            at_s: 0.0,
            duration_s: None,
            value: None,
        }]);
        let frames = started(&mut e);
        assert!(frames.iter().any(|(_, f)| f.id == 0x090
            && Emcy::parse(f.data()).unwrap().error_code == emcy_code::HARDWARE));
        assert!(e.valve_states()[0].is_fault());
        command(&mut e, control_word::ACTIVE, 0.1);
        both(&mut e, &sync_frame(2));
        assert_eq!(
            e.valve_states()[0],
            ValveState::FaultHold,
            "ACTIVE alone does not clear a fault"
        );
        // CiA 402's fault reset (bit 7) is not CiA 408's (bit 3)
        command(&mut e, control_word::HOLD | 0x0080, 0.0);
        both(&mut e, &sync_frame(3));
        assert_eq!(e.valve_states()[0], ValveState::FaultHold);
        command(&mut e, control_word::HOLD | control_word::R, 0.0);
        both(&mut e, &sync_frame(4));
        assert_eq!(e.valve_states()[0], ValveState::Hold);
    }

    #[test]
    fn same_seed_same_frames_bit_for_bit() {
        let run = || {
            let mut e = emu(vec![]);
            let mut out = Vec::new();
            started(&mut e);
            for k in 0..300u64 {
                command(
                    &mut e,
                    control_word::ACTIVE,
                    0.05 * ((k as f64) * 0.05).sin(),
                );
                both(&mut e, &sync_frame(canopen::sync_counter(k + 1)));
                out.extend(e.drain_outbox().map(|(b, f)| (b, f.id, f.data().to_vec())));
            }
            out
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn a_reset_to_all_nodes_power_cycles_the_bench() {
        let mut e = emu(vec![]);
        started(&mut e);
        setpoint_via_bus(&mut e);
        let c = activate(&mut e, 2);
        command(&mut e, control_word::ACTIVE, 0.2);
        for k in c..50 {
            both(&mut e, &sync_frame(k));
        }
        assert!(e.state()[plant::T + plant::X].abs() > 1e-6 && e.time_s() > 0.04);
        both(&mut e, &nmt_frame(NmtCommand::ResetNode, 0));
        assert_eq!(e.time_s(), 0.0);
        assert_eq!(*e.state(), plant::initial_state(e.params()));
        assert_eq!(e.valve_states(), [ValveState::Init; 2]);
    }

    #[test]
    fn dropout_silences_a_device_and_late_tpdos_carry_an_old_sync() {
        let late = Fault {
            kind: FaultKind::LateTpdo,
            device: Some(Device::Force),
            at_s: 0.0,
            duration_s: None,
            value: Some(2.0),
        };
        let drop = Fault {
            kind: FaultKind::Dropout,
            device: Some(Device::PositionD),
            at_s: 0.0,
            duration_s: None,
            value: None,
        };
        let mut e = emu(vec![late, drop]);
        started(&mut e);
        for k in 2..=5u8 {
            both(&mut e, &sync_frame(k));
            let frames: Vec<_> = e.drain_outbox().collect();
            assert!(
                !frames.iter().any(|(_, f)| f.id == 0x1B1 || f.id == 0x731),
                "position_d is silent"
            );
            let force = frames
                .iter()
                .find(|(_, f)| f.id == 0x1A0)
                .map(|(_, f)| ForceSample::decode(&PdoLayout::hivc(Device::Force), f).unwrap());
            if k >= 3 {
                assert_eq!(
                    force.expect("a force TPDO").sync,
                    Some(k - 2),
                    "two cycles late"
                );
            }
        }
    }
}
