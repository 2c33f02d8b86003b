//! The boot-up of every node before a run, in the manner of CiA 302: NMT reset, wait for
//! each node's boot-up message (an NMT reset-node to a node that stays silent, as some
//! devices send none until reset), check its identity against its EDS, then write the bench
//! configuration into it: heartbeat producer (0x1017) and, on the valves, consumer of the
//! controller's heartbeat (0x1016), SYNC COB-ID (0x1005) and counter (0x1019) where they
//! differ, TPDO/RPDO communication (0x1800/0x1400) and mapping (0x1A00/0x1600) from
//! `[pdo]`, every other PDO invalidated, a valve's device and control mode (0x6042/0x6043),
//! then the bench file's `devices.sdo` list, each value read back (a DCF's configured values
//! go first, except those the bench writes itself); it reads each valve's
//! spool scaling (0x6311). An SDO timeout, or a device that answers "busy", is asked again.
//! NMT start follows at cycle 0.
//! Outside the real-time cycle; every step has its node's timeout; nothing moves before it
//! succeeds. In lock-step on the emulator it takes no bench time, so logs stay bit-identical.

use drivers::Bus;
use drivers::canopen::{self, COB_HEARTBEAT, NmtCommand};
use drivers::devices::SUPPLY_SYNC_DIVIDER;
use drivers::nodes::{Device, PerDevice};
use drivers::sdo::{SdoClient, SdoError, transfer};
use drivers::socketcan_bus::monotonic_ns;

use crate::buses::devices::{DeviceError, description, verify_node};
use bench_config::BenchConfig;
use drivers::devices::SpoolScale;
use drivers::eds::DeviceDescription;

/// One object written at boot.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectWrite {
    pub index: u16,
    pub sub: u8,
    pub data: Vec<u8>,
    pub what: String,
}

fn w(index: u16, sub: u8, data: &[u8], what: impl Into<String>) -> ObjectWrite {
    ObjectWrite {
        index,
        sub,
        data: data.to_vec(),
        what: what.into(),
    }
}

/// Why a node did not boot.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BootError {
    #[error(
        "node {node} ({device}) on bus {bus}: no boot-up message or heartbeat within {timeout_s} s, even after {resets} NMT reset-node commands; is it powered, on that bus, with node ID {node} and the bus's bitrate? (devices.boot_timeout_s, devices.per_node)"
    )]
    NoBootUp {
        device: &'static str,
        node: u8,
        bus: usize,
        timeout_s: f64,
        resets: u32,
    },
    #[error("node {node} ({device}) refused {what}: {error}")]
    Refused {
        device: &'static str,
        node: u8,
        what: String,
        error: SdoError,
    },
    #[error(transparent)]
    Identity(#[from] DeviceError),
    #[error(
        "node {node} ({device}): {what}: wrote {wrote:02X?}, the device reads back {read:02X?}"
    )]
    ReadBack {
        device: &'static str,
        node: u8,
        what: String,
        wrote: Vec<u8>,
        read: Vec<u8>,
    },
    #[error("bus {bus}: {error}")]
    Bus { bus: usize, error: String },
    #[error("stopped by signal {signal} during the boot-up; nothing moved")]
    Stopped { signal: i32 },
}

/// Asks the shell whether a stop was requested (a signal number); checked between steps.
pub type StopCheck<'a> = &'a dyn Fn() -> Option<i32>;

fn ms(s: f64) -> u32 {
    (s * 1e3).round().clamp(0.0, 65535.0) as u32
}

/// What the boot read from a device before it wrote (its communication objects as they
/// are): writes keep the bits the device sets and skip what is already right.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Current {
    /// 0x1005, if the device answered.
    pub sync_cob: Option<u32>,
    /// 0x1019, if the device answered.
    pub sync_overflow: Option<u8>,
    /// Each PDO communication parameter's COB-ID (0x1400 + n:1, 0x1800 + n:1) as read.
    pub pdo_cobs: std::collections::BTreeMap<u16, u32>,
}

/// The PDO communication parameters a device may have (CiA 301: four of each by default).
const PDO_COMMS: [u16; 8] = [
    0x1400, 0x1401, 0x1402, 0x1403, 0x1800, 0x1801, 0x1802, 0x1803,
];

/// The device's objects that `writes` needs to read first (those its EDS has).
pub fn reads(desc: &DeviceDescription) -> Vec<(u16, u8)> {
    [(0x1005, 0), (0x1019, 0)]
        .into_iter()
        .chain(PDO_COMMS.iter().map(|&c| (c, 1)))
        .filter(|k| desc.objects.contains_key(k))
        .collect()
}

/// The size in bytes of an object as the device's EDS types it (`fallback` if it says none).
fn size_of(desc: &DeviceDescription, index: u16, sub: u8, fallback: usize) -> usize {
    desc.objects
        .get(&(index, sub))
        .and_then(|o| o.data_type.size())
        .unwrap_or(fallback)
}

/// What the boot writes into device `d`, in order (pure: a function of the configuration,
/// the device's description and what it reported). A PDO is invalidated (COB-ID bit 31)
/// and its mapping cleared before it is remapped, as CiA 301 requires, then made valid
/// again; the bits the device keeps in a COB-ID (30: no RTR) stay; PDOs the bench does not
/// use are invalidated; 0x1005 and 0x1019 are written only where they differ.
pub fn writes(
    cfg: &BenchConfig,
    d: Device,
    desc: &DeviceDescription,
    now: &Current,
) -> Vec<ObjectWrite> {
    let n = cfg.nodes();
    let to = cfg.timeouts();
    let valve = matches!(d, Device::ValveT | Device::ValveD);
    let mut v = vec![w(
        0x1017,
        0,
        &(ms(to.device_heartbeat_period_s) as u16).to_le_bytes(),
        "the producer heartbeat time (0x1017)",
    )];
    if valve {
        let consumer = u32::from(n.controller) << 16 | ms(to.heartbeat_timeout_s);
        v.push(w(
            0x1016,
            1,
            &consumer.to_le_bytes(),
            "the consumer heartbeat time of the controller (0x1016:1)",
        ));
    }
    if now.sync_cob.is_none_or(|c| c & 0x3FFF_FFFF != 0x80) {
        v.push(w(
            0x1005,
            0,
            &0x80u32.to_le_bytes(),
            "the SYNC COB-ID (0x1005)",
        ));
    }
    let overflow = cfg.bus().sync_counter;
    if desc.objects.contains_key(&(0x1019, 0)) && now.sync_overflow != Some(overflow) {
        v.push(w(
            0x1019,
            0,
            &[overflow],
            format!("the SYNC counter overflow value {overflow} (0x1019)"),
        ));
    }
    v.extend(pdo_set_up(cfg, d, desc, now));
    if valve {
        v.extend(valve_mode(cfg, desc));
    }
    v
}

/// Whether a DCF value for `index` is left to the bench: the communication objects the boot
/// writes from the bench file (SYNC, heartbeats, every PDO, so that no remap is out of
/// order), and the commands a write would trigger (0x1010 store, 0x1011 restore, 0x1F50..
/// program download and control).
fn dcf_leaves(index: u16) -> bool {
    matches!(index, 0x1005 | 0x1010 | 0x1011 | 0x1016 | 0x1017 | 0x1019)
        || (0x1400..=0x1BFF).contains(&index)
        || (0x1F50..=0x1F5F).contains(&index)
}

/// The values a DCF configures (`ParameterValue`, `[xxxxValue]`) into objects the device
/// lets be written, in index order, written before the bench's own (CiA 302's
/// configuration download); what the bench writes itself is left out (pure).
pub fn dcf_writes(desc: &DeviceDescription) -> Vec<ObjectWrite> {
    desc.configured_values()
        .into_iter()
        .filter(|c| !dcf_leaves(c.index))
        .filter(|c| {
            desc.objects
                .get(&(c.index, c.sub))
                .is_some_and(|o| o.access.writable())
        })
        .map(|c| {
            let what = format!("the DCF's value of 0x{:04X}:{:02X}", c.index, c.sub);
            w(c.index, c.sub, &c.bytes, what)
        })
        .collect()
}

/// TPDO1 (and RPDO1 of a valve) as the bench maps them; every other PDO the device has
/// invalidated.
fn pdo_set_up(
    cfg: &BenchConfig,
    d: Device,
    desc: &DeviceDescription,
    now: &Current,
) -> Vec<ObjectWrite> {
    let n = cfg.nodes();
    let kept = |comm: u16, cob: u32| now.pdo_cobs.get(&comm).map_or(0, |c| c & 0x4000_0000) | cob;
    let layout = cfg.tpdo_layouts()[d];
    let every = if d == Device::Supply {
        SUPPLY_SYNC_DIVIDER as u8
    } else {
        1
    };
    let objects: Vec<u32> = layout.objects().map(|o| o.entry()).collect();
    let mut v = pdo_writes(
        0x1800,
        0x1A00,
        "TPDO1",
        kept(0x1800, n.tpdo(d)),
        every,
        &objects,
    );
    let valve = matches!(d, Device::ValveT | Device::ValveD);
    if valve {
        let rpdo = [0x6040_0010, 0x6300_0110];
        let cob = kept(0x1400, n.rpdo(d));
        let timing = cfg.raw().pdo.valve_rpdo.transmission_type();
        v.extend(pdo_writes(0x1400, 0x1600, "RPDO1", cob, timing, &rpdo));
    }
    for comm in PDO_COMMS {
        let used = comm == 0x1800 || (valve && comm == 0x1400);
        let Some(&cob) = now.pdo_cobs.get(&comm) else {
            continue;
        };
        if !used && cob & 0x8000_0000 == 0 && desc.objects.contains_key(&(comm, 1)) {
            let name = format!(
                "{}PDO{}",
                if comm >= 0x1800 { "T" } else { "R" },
                comm % 0x100 + 1
            );
            v.push(w(
                comm,
                1,
                &(cob | 0x8000_0000).to_le_bytes(),
                format!("{name} invalid, the bench does not use it (0x{comm:04X}:1)"),
            ));
        }
    }
    v
}

/// A CiA 408 valve takes its set-point from the bus (0x6042 = 1) in the bench's control
/// mode (0x6043), each written in the size its EDS gives.
fn valve_mode(cfg: &BenchConfig, desc: &DeviceDescription) -> Vec<ObjectWrite> {
    let mode = cfg.devices().valve_control_mode;
    let n6042 = size_of(desc, 0x6042, 0, 1);
    let n6043 = size_of(desc, 0x6043, 0, 1);
    vec![
        w(
            0x6042,
            0,
            &1i64.to_le_bytes()[..n6042.min(8)],
            "the device mode: set-point via the bus (0x6042 = 1)",
        ),
        w(
            0x6043,
            0,
            &mode.to_le_bytes()[..n6043.min(8)],
            format!("the control mode {mode} (0x6043)"),
        ),
    ]
}

/// One PDO's communication and mapping writes.
fn pdo_writes(
    comm: u16,
    map: u16,
    name: &str,
    cob: u32,
    every: u8,
    objects: &[u32],
) -> Vec<ObjectWrite> {
    let mut v = vec![
        w(
            comm,
            1,
            &(cob | 0x8000_0000).to_le_bytes(),
            format!("{name} COB-ID 0x{cob:03X}, invalid while mapping (0x{comm:04X}:1)"),
        ),
        w(
            map,
            0,
            &[0],
            format!("{name} mapping cleared (0x{map:04X}:0 = 0)"),
        ),
    ];
    for (k, e) in objects.iter().enumerate() {
        let o = drivers::pdo::MappedObject::from_entry(*e);
        v.push(w(
            map,
            k as u8 + 1,
            &e.to_le_bytes(),
            format!(
                "{name} mapped object {} = {o} (0x{map:04X}:{})",
                k + 1,
                k + 1
            ),
        ));
    }
    v.push(w(
        map,
        0,
        &[objects.len() as u8],
        format!(
            "{name} mapping of {} objects (0x{map:04X}:0)",
            objects.len()
        ),
    ));
    v.push(w(
        comm,
        2,
        &[every],
        format!(
            "{name} transmission type {every}, {} (0x{comm:04X}:2)",
            if every >= 254 {
                "asynchronous: acted on at receipt"
            } else {
                "synchronous"
            }
        ),
    ));
    v.push(w(
        comm,
        1,
        &cob.to_le_bytes(),
        format!("{name} COB-ID 0x{cob:03X}, valid (0x{comm:04X}:1)"),
    ));
    v
}

/// What the boot learned of the bench that the loop needs: each valve's spool scaling
/// (0x6311:1, with its unit and prefix 0x6311:2/3 for the manifest), tested valve first.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BootReport {
    pub spool: [SpoolScale; 2],
    pub spool_unit_prefix: [Option<(u8, i8)>; 2],
}

/// Resets every node, waits for each to boot, checks and configures it; reads what the loop
/// needs of the valves.
pub fn boot(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    progress: &mut dyn FnMut(&str),
    stop: StopCheck,
) -> Result<BootReport, BootError> {
    // what is already queued (heartbeats from before the reset) says nothing of the boot
    for _ in 0..100_000 {
        if !matches!(buses.recv_until(0), Ok(Some(_))) {
            break;
        }
    }
    for b in 0..buses.bus_count() {
        buses
            .send(b, &canopen::nmt_frame(NmtCommand::ResetNode, 0))
            .map_err(|e| BootError::Bus {
                bus: b,
                error: e.to_string(),
            })?;
    }
    wait_for_boot(cfg, buses, progress, stop)?;
    let dv = cfg.devices();
    let mut report = BootReport::default();
    for d in Device::ALL {
        if let Some(signal) = stop() {
            return Err(BootError::Stopped { signal });
        }
        if dv.check_identity {
            verify_node(cfg, buses, d)?;
        }
        if dv.configure {
            configure(cfg, buses, d)?;
        }
        if let Some(i) = [Device::ValveT, Device::ValveD]
            .iter()
            .position(|&v| v == d)
        {
            let (scale, unit) = spool_scale(cfg, buses, d)?;
            report.spool[i] = scale;
            report.spool_unit_prefix[i] = unit;
        }
    }
    Ok(report)
}

/// Reads what `writes` needs, writes the bench's configuration, then the bench file's own
/// `devices.sdo` list with each value read back.
fn configure(cfg: &BenchConfig, buses: &mut dyn Bus, d: Device) -> Result<(), BootError> {
    let (_, desc) = description(cfg, d).map_err(DeviceError::from)?;
    let mut now = Current::default();
    for (index, sub) in reads(&desc) {
        let Ok(v) = upload(cfg, buses, d, index, sub) else {
            continue; // an object the device does not have after all is not written either
        };
        let u = u32_of(&v);
        match index {
            0x1005 => now.sync_cob = Some(u),
            0x1019 => now.sync_overflow = Some(u as u8),
            _ => {
                now.pdo_cobs.insert(index, u);
            }
        }
    }
    let mut all = dcf_writes(&desc);
    all.extend(writes(cfg, d, &desc, &now));
    write_all(cfg, buses, d, &all)?;
    for c in cfg.sdo_writes(d) {
        let what = format!("devices.sdo 0x{:04X}:{:02X}", c.index, c.sub);
        write_all(cfg, buses, d, &[w(c.index, c.sub, &c.bytes, what.clone())])?;
        let back =
            upload(cfg, buses, d, c.index, c.sub).map_err(|error| refused(cfg, d, &what, error))?;
        if back.get(..c.bytes.len()) != Some(&c.bytes[..]) {
            return Err(BootError::ReadBack {
                device: d.name(),
                node: cfg.nodes().of(d),
                what,
                wrote: c.bytes.clone(),
                read: back,
            });
        }
    }
    Ok(())
}

/// A valve's spool scaling: 0x6311:1 (increments per 100 %), 0x6311:2/3 (unit, prefix); the
/// CiA 408 default where the device has no 0x6311.
fn spool_scale(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    d: Device,
) -> Result<(SpoolScale, Option<(u8, i8)>), BootError> {
    let Ok(v) = upload(cfg, buses, d, 0x6311, 1) else {
        return Ok((SpoolScale::default(), None));
    };
    let reference = i16::from_le_bytes([
        v.first().copied().unwrap_or(0),
        v.get(1).copied().unwrap_or(0),
    ]);
    if reference <= 0 {
        return Err(BootError::ReadBack {
            device: d.name(),
            node: cfg.nodes().of(d),
            what: "the spool reference value 0x6311:1 (increments per 100 %) must be positive"
                .into(),
            wrote: Vec::new(),
            read: v,
        });
    }
    let unit = upload(cfg, buses, d, 0x6311, 2)
        .ok()
        .and_then(|u| u.first().copied());
    let prefix = upload(cfg, buses, d, 0x6311, 3)
        .ok()
        .and_then(|p| p.first().map(|&b| b as i8));
    Ok((
        SpoolScale {
            reference,
            ..SpoolScale::default()
        },
        unit.zip(prefix),
    ))
}

fn u32_of(v: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    for (d, s) in b.iter_mut().zip(v) {
        *d = *s;
    }
    u32::from_le_bytes(b)
}

fn refused(cfg: &BenchConfig, d: Device, what: &str, error: SdoError) -> BootError {
    BootError::Refused {
        device: d.name(),
        node: cfg.nodes().of(d),
        what: what.to_string(),
        error,
    }
}

/// One SDO transfer to device `d`, asked again on a timeout (`devices.sdo_retries` times)
/// and, after a pause that doubles, when the device answers "busy" (an abort that means try
/// again later).
fn transfer_to(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    d: Device,
    start: &dyn Fn(&mut SdoClient) -> Result<drivers::Frame, SdoError>,
) -> Result<Vec<u8>, SdoError> {
    let node = cfg.nodes().of(d);
    let bus = cfg.bus().map.fit(buses.bus_count()).of(d);
    let dv = cfg.devices();
    let timeout_ns = (dv.sdo_timeout_for(d) * 1e9) as u64;
    let mut tries = 0;
    loop {
        let mut client = SdoClient::new(node, timeout_ns);
        let r = start(&mut client).and_then(|first| {
            transfer(
                buses,
                bus,
                &mut client,
                first,
                &monotonic_ns,
                &mut |_, _| {},
            )
        });
        let again = match &r {
            Err(SdoError::Timeout { .. }) => Some(0),
            Err(SdoError::Aborted { code, .. }) if code.is_busy() => {
                Some(drivers::sdo::retry_delay_ns(tries))
            }
            _ => None,
        };
        match again {
            Some(pause_ns) if tries < dv.sdo_retries => {
                tries += 1;
                std::thread::sleep(std::time::Duration::from_nanos(pause_ns));
            }
            _ => return r,
        }
    }
}

fn upload(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    d: Device,
    index: u16,
    sub: u8,
) -> Result<Vec<u8>, SdoError> {
    transfer_to(cfg, buses, d, &|c| c.upload(index, sub, monotonic_ns()))
}

/// Writes `list` into device `d`, each write asked again on a timeout or a busy answer.
pub fn write_all(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    d: Device,
    list: &[ObjectWrite],
) -> Result<(), BootError> {
    for o in list {
        transfer_to(cfg, buses, d, &|c| {
            c.download(o.index, o.sub, &o.data, monotonic_ns())
        })
        .map_err(|error| refused(cfg, d, &o.what, error))?;
    }
    Ok(())
}

/// The node of a boot-up message (a heartbeat with state 0x00), if `f` is one: after the
/// reset only a boot-up counts (a heartbeat in flight from before the reset says nothing).
fn boot_up_node(f: &drivers::Frame) -> Option<u8> {
    let node = f.id.checked_sub(COB_HEARTBEAT)?;
    (f.len() == 1 && f.data()[0] == 0 && (1..128).contains(&node)).then_some(node as u8)
}

/// The boot-up wait's state per node (`Device::ALL` order).
struct BootWait<'a> {
    cfg: &'a BenchConfig,
    map: drivers::nodes::BusMap,
    timeout_ns: PerDevice<u64>,
    deadline: PerDevice<u64>,
    waiting_since: PerDevice<u64>,
    seen: PerDevice<bool>,
    resets: PerDevice<u32>,
}

impl BootWait<'_> {
    /// A node past its deadline gets an NMT reset-node of its own, or is refused when it
    /// has had all of them.
    fn reset_late(
        &mut self,
        now: u64,
        buses: &mut dyn Bus,
        progress: &mut dyn FnMut(&str),
    ) -> Result<(), BootError> {
        let dv = self.cfg.devices();
        for (i, d) in Device::ALL.into_iter().enumerate() {
            if self.seen[i] || now < self.deadline[i] {
                continue;
            }
            let (node, bus) = (self.cfg.nodes().of(d), self.map.of(d));
            if self.resets[i] >= dv.boot_resets {
                return Err(BootError::NoBootUp {
                    device: d.name(),
                    node,
                    bus,
                    timeout_s: dv.boot_timeout_for(d),
                    resets: self.resets[i],
                });
            }
            self.resets[i] += 1;
            let _ = buses.send(bus, &canopen::nmt_frame(NmtCommand::ResetNode, node));
            progress(&format!(
                "node {node} ({}) on bus {bus}: no boot-up message within {} s; NMT reset-node sent ({} of {})",
                d.name(),
                dv.boot_timeout_for(d),
                self.resets[i],
                dv.boot_resets
            ));
            self.deadline[i] = now + self.timeout_ns[i];
            self.waiting_since[i] = now;
        }
        Ok(())
    }

    /// One line per node still waited for.
    fn note(&self, now: u64, progress: &mut dyn FnMut(&str)) {
        for (i, d) in Device::ALL.into_iter().enumerate() {
            if !self.seen[i] {
                progress(&format!(
                    "node {} ({}) on bus {}: waiting for its boot-up message or heartbeat ({:.1} s of {} s)",
                    self.cfg.nodes().of(d),
                    d.name(),
                    self.map.of(d),
                    (now - self.waiting_since[i]) as f64 * 1e-9,
                    self.cfg.devices().boot_timeout_for(d)
                ));
            }
        }
    }

    /// A heartbeat (boot-up or any state) from `node` on `bus`.
    fn heard(&mut self, node: u8, bus: usize, buses: usize) {
        for (i, d) in Device::ALL.into_iter().enumerate() {
            if self.cfg.nodes().of(d) == node && (buses < 2 || self.map.of(d) == bus) {
                self.seen[i] = true;
            }
        }
    }

    /// The earliest deadline of a node still waited for.
    fn next_deadline(&self) -> u64 {
        (0..6)
            .filter(|&i| !self.seen[i])
            .map(|i| self.deadline[i])
            .min()
            .unwrap_or(0)
    }
}

/// Waits until every node has sent its boot-up message (or any heartbeat), resetting a
/// silent one up to `boot_resets` times; a line to `progress` each second it waits.
fn wait_for_boot(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    progress: &mut dyn FnMut(&str),
    stop: StopCheck,
) -> Result<(), BootError> {
    let start = monotonic_ns();
    let timeout_ns = PerDevice::from_fn(|d| (cfg.devices().boot_timeout_for(d) * 1e9) as u64);
    let mut w = BootWait {
        cfg,
        map: cfg.bus().map.fit(buses.bus_count()),
        timeout_ns,
        deadline: timeout_ns.map(|t| start + t),
        waiting_since: PerDevice::splat(start),
        seen: PerDevice::splat(false),
        resets: PerDevice::splat(0),
    };
    let mut next_note = start + 1_000_000_000;
    while w.seen.iter().any(|s| !s) {
        if let Some(signal) = stop() {
            return Err(BootError::Stopped { signal });
        }
        let now = monotonic_ns();
        w.reset_late(now, buses, progress)?;
        if now >= next_note {
            next_note += 1_000_000_000;
            w.note(now, progress);
        }
        let until = w.next_deadline().min(next_note).min(now + 100_000_000);
        match buses.recv_until(until) {
            Ok(Some((b, rx))) => {
                if let Some(node) = boot_up_node(&rx.frame) {
                    w.heard(node, b, buses.bus_count());
                }
            }
            // the in-process emulator answers at once or not at all: do not spin
            Ok(None) => std::thread::sleep(std::time::Duration::from_millis(1)),
            Err(e) => {
                return Err(BootError::Bus {
                    bus: 0,
                    error: e.to_string(),
                });
            }
        }
    }
    Ok(())
}
