//! The boot-up of every node before a run, in the manner of CiA 302: NMT reset, wait for
//! each node's boot-up message (an NMT reset-node to a node that stays silent, as some
//! devices send none until reset), check its identity against its EDS, then write the bench
//! configuration into it: heartbeat producer (0x1017) and, on the valves, consumer of the
//! controller's heartbeat (0x1016), SYNC COB-ID (0x1005), TPDO/RPDO communication
//! (0x1800/0x1400) and mapping (0x1A00/0x1600) from `[pdo]`. NMT start follows at cycle 0.
//! Outside the real-time cycle; every step has its node's timeout; nothing moves before it
//! succeeds. In lock-step on the emulator it takes no bench time, so logs stay bit-identical.

use drivers::Bus;
use drivers::canopen::{self, COB_HEARTBEAT, NmtCommand};
use drivers::devices::SUPPLY_SYNC_DIVIDER;
use drivers::nodes::{Device, PerDevice};
use drivers::sdo::{SdoClient, SdoError, transfer};
use drivers::socketcan_bus::monotonic_ns;

use crate::buses::devices::{DeviceError, verify_node};
use bench_config::BenchConfig;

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

/// What the boot writes into device `d`, in order (pure: a function of the configuration).
/// A PDO is invalidated (COB-ID bit 31) and its mapping cleared before it is remapped, as
/// CiA 301 requires, then made valid again.
pub fn writes(cfg: &BenchConfig, d: Device) -> Vec<ObjectWrite> {
    let n = cfg.nodes();
    let to = cfg.timeouts();
    let mut v = vec![w(
        0x1017,
        0,
        &(ms(to.device_heartbeat_period_s) as u16).to_le_bytes(),
        "the producer heartbeat time (0x1017)",
    )];
    if matches!(d, Device::ValveT | Device::ValveD) {
        let consumer = u32::from(n.controller) << 16 | ms(to.heartbeat_timeout_s);
        v.push(w(
            0x1016,
            1,
            &consumer.to_le_bytes(),
            "the consumer heartbeat time of the controller (0x1016:1)",
        ));
    }
    v.push(w(
        0x1005,
        0,
        &0x80u32.to_le_bytes(),
        "the SYNC COB-ID (0x1005)",
    ));
    let layout = cfg.tpdo_layouts()[crate::rt::sample::dev_index(d)];
    let every = if d == Device::Supply {
        SUPPLY_SYNC_DIVIDER as u8
    } else {
        1
    };
    let objects: Vec<u32> = layout.objects().map(|o| o.entry()).collect();
    v.extend(pdo_writes(
        0x1800,
        0x1A00,
        "TPDO1",
        n.tpdo(d),
        every,
        &objects,
    ));
    if matches!(d, Device::ValveT | Device::ValveD) {
        let rpdo = [0x6040_0010, 0x6300_0110];
        v.extend(pdo_writes(0x1400, 0x1600, "RPDO1", n.rpdo(d), 1, &rpdo));
    }
    v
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
        format!("{name} transmission type {every}, synchronous (0x{comm:04X}:2)"),
    ));
    v.push(w(
        comm,
        1,
        &cob.to_le_bytes(),
        format!("{name} COB-ID 0x{cob:03X}, valid (0x{comm:04X}:1)"),
    ));
    v
}

/// Resets every node, waits for each to boot, checks and configures it.
pub fn boot(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    progress: &mut dyn FnMut(&str),
    stop: StopCheck,
) -> Result<(), BootError> {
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
    for d in Device::ALL {
        if let Some(signal) = stop() {
            return Err(BootError::Stopped { signal });
        }
        if dv.check_identity {
            verify_node(cfg, buses, d)?;
        }
        if dv.configure {
            write_all(cfg, buses, d, &writes(cfg, d))?;
        }
    }
    Ok(())
}

/// Writes `list` into device `d`, each write asked again on a timeout.
pub fn write_all(
    cfg: &BenchConfig,
    buses: &mut dyn Bus,
    d: Device,
    list: &[ObjectWrite],
) -> Result<(), BootError> {
    let node = cfg.nodes().of(d);
    let bus = cfg.bus().map.fit(buses.bus_count()).of(d);
    let dv = cfg.devices();
    let timeout_ns = (dv.sdo_timeout_for(d) * 1e9) as u64;
    for o in list {
        let mut tries = 0;
        loop {
            tries += 1;
            let mut client = SdoClient::new(node, timeout_ns);
            let r = client
                .download(o.index, o.sub, &o.data, monotonic_ns())
                .and_then(|first| {
                    transfer(
                        buses,
                        bus,
                        &mut client,
                        first,
                        &monotonic_ns,
                        &mut |_, _| {},
                    )
                });
            match r {
                Ok(_) => break,
                Err(SdoError::Timeout { .. }) if tries <= dv.sdo_retries => continue,
                Err(error) => {
                    return Err(BootError::Refused {
                        device: d.name(),
                        node,
                        what: o.what.clone(),
                        error,
                    });
                }
            }
        }
    }
    Ok(())
}

/// The heartbeat (or boot-up) frame's node, if `f` is one.
fn heartbeat_node(f: &drivers::Frame) -> Option<u8> {
    let node = f.id.checked_sub(COB_HEARTBEAT)?;
    (f.len() == 1 && (1..128).contains(&node)).then_some(node as u8)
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
                if let Some(node) = heartbeat_node(&rx.frame) {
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
