//! A recorded CAN log as a script of the bench (pure): segments that each begin with the
//! controller's SYNC on the first bus (the boot before the first one), every frame either
//! the master's (SYNC, NMT, RPDOs to the valves, SDO requests, the controller's heartbeat) or
//! one the controller received (the devices' and anything else on the bus). A received frame
//! is handed out (`transport`) only after the controller has sent, in its segment, as many
//! frames as the recording had sent before it: an SDO answer comes after its request, a
//! cycle's TPDOs after its SYNCs. Whatever the controller computes, the devices' frames are
//! the recorded ones (open loop).

use drivers::candump::Log;
use drivers::canopen::{COB_NMT, COB_SYNC};
use drivers::frame::Frame;
use drivers::nodes::{Device, NodeIds};

/// One recorded frame.
#[derive(Clone, Copy)]
pub struct Entry {
    pub bus: u8,
    pub frame: Frame,
    /// The log's line.
    pub line: u32,
    /// The controller sent it (by its CAN ID and place in its cycle).
    pub master: bool,
    /// Frames the master had sent in this segment before it.
    pub sent_before: u32,
}

/// The boot (segment 0) or one cycle (segment k + 1 is cycle k).
#[derive(Default, Clone)]
pub struct Segment {
    pub entries: Vec<Entry>,
}

impl Segment {
    /// The master's frames, in order.
    pub fn master(&self) -> impl Iterator<Item = &Entry> {
        self.entries.iter().filter(|e| e.master)
    }
}

/// What in a log could not be used as recorded, counted.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Unusable {
    /// Frames with a CAN ID neither the controller's nor one of this bench's devices'
    /// (handed to the controller as recorded; it rejects them as it did then).
    pub unknown_ids: u64,
    /// Jumps of the SYNC counter (frames left out of the log), and the cycles they skip.
    /// The first break in the SYNC counter (frames missing, repeated or out of order): the
    /// last cycle replayed (the one before the break is left out: it may have lost frames
    /// too), the log's line of the SYNC that breaks it, the counters before
    /// and at it. The replay stops there: the controller cannot skip cycles, and after a break
    /// every TPDO's SYNC echo would be another cycle's.
    pub sync_break: Option<SyncBreak>,
    /// Lines of the log after the break, not replayed.
    pub lines_after_break: u64,
    /// The log was cut inside its last cycle: that cycle is left out.
    pub cut_cycle_left_out: bool,
    /// Frames on interfaces the bench does not have (not handed over).
    pub other_interfaces: u64,
    /// A second SYNC on one bus, or a second command to one valve, in one cycle: another
    /// master on the bus (handed to the controller as received frames).
    pub second_master: u64,
}

/// A log as the controller's bench.
#[derive(Clone)]
pub struct Script {
    pub segments: Vec<Segment>,
    pub unusable: Unusable,
    /// The boot is in the log (the master's NMT reset before the first SYNC).
    pub has_boot: bool,
}

/// Where the SYNC counter breaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct SyncBreak {
    pub after_cycle: u64,
    pub line: u32,
    pub counter_before: u8,
    pub counter_at: u8,
}

/// A log this bench cannot replay.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    #[error("the log has no CAN frame ({lines} whole lines read{})", cut.map_or(String::new(), |l| format!("; line {l} is cut")))]
    Empty { lines: u64, cut: Option<u32> },
    #[error(
        "the log has no frame on the bench's interfaces ({bench}; the log has {log}): give the interfaces it was recorded on (--bus {log}, as `run --bus` was), or the bench file it was recorded with (--bench); else it is a log of another bench"
    )]
    Interfaces { bench: String, log: String },
    #[error(
        "the log has no SYNC (0x080) on the first bus ({iface}): not a log of a bench hivc-bench drives"
    )]
    NoSync { iface: String },
    #[error(
        "none of this bench's devices sends in the log (TPDO COB-IDs {tpdos}): a log from another bench (other node IDs), or give the bench file it was recorded with (--bench)"
    )]
    NoDevices { tpdos: String },
    #[error(
        "{unknown} of the {received} frames the controller would receive have CAN IDs of no device of this bench (most: {common}): a log from another bench (other node IDs or PDO COB-IDs), or give the bench file it was recorded with (--bench)"
    )]
    Foreign {
        unknown: u64,
        received: u64,
        common: String,
    },
}

/// How the log's interfaces map onto the bench's buses.
pub fn bus_of_iface(log: &Log, bench_ifaces: &[String]) -> Result<Vec<Option<u8>>, ScriptError> {
    let map: Vec<Option<u8>> = log
        .ifaces
        .iter()
        .map(|i| bench_ifaces.iter().position(|b| b == i).map(|b| b as u8))
        .collect();
    if log.frames.is_empty() {
        return Err(ScriptError::Empty {
            lines: log.lines,
            cut: log.cut_line,
        });
    }
    if map.iter().all(Option::is_none) {
        return Err(ScriptError::Interfaces {
            bench: bench_ifaces.join(", "),
            log: log.ifaces.join(","),
        });
    }
    Ok(map)
}

/// The master's frames by CAN ID.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MasterKind {
    Sync,
    Nmt,
    Command(usize),
    Heartbeat,
    SdoRequest,
}

fn master_kind(nodes: &NodeIds, f: &Frame) -> Option<MasterKind> {
    if f.extended {
        return None;
    }
    let valves = [Device::ValveT, Device::ValveD];
    match f.id {
        COB_SYNC => Some(MasterKind::Sync),
        COB_NMT => Some(MasterKind::Nmt),
        id if id == drivers::canopen::COB_HEARTBEAT + nodes.controller as u32 => {
            Some(MasterKind::Heartbeat)
        }
        id if valves.iter().any(|&v| nodes.rpdo(v) == id) => valves
            .iter()
            .position(|&v| nodes.rpdo(v) == id)
            .map(MasterKind::Command),
        id if Device::ALL
            .iter()
            .any(|&d| 0x600 + nodes.of(d) as u32 == id) =>
        {
            Some(MasterKind::SdoRequest)
        }
        _ => None,
    }
}

/// A device's frame (TPDO, SDO answer, heartbeat, EMCY).
fn device_frame(nodes: &NodeIds, f: &Frame) -> bool {
    !f.extended
        && Device::ALL.iter().any(|&d| {
            let id = f.id;
            id == nodes.tpdo(d)
                || id == 0x580 + nodes.of(d) as u32
                || id == nodes.heartbeat(d)
                || id == nodes.emcy(d)
        })
}

/// Builds the script of `log` for a bench with `nodes` on the buses `bus_of` maps to.
pub fn script(log: &Log, bus_of: &[Option<u8>], nodes: &NodeIds) -> Result<Script, ScriptError> {
    let mut b = Builder {
        segments: vec![Segment::default()],
        unusable: Unusable::default(),
        seen: Seen::default(),
        last_counter: None,
        has_boot: false,
        sent: 0,
    };
    let mut any_device = false;
    let mut unknown: Vec<(u32, u64)> = Vec::new();
    for f in &log.frames {
        let Some(bus) = bus_of.get(f.iface as usize).copied().flatten() else {
            b.unusable.other_interfaces += 1;
            continue;
        };
        if b.unusable.sync_break.is_some() {
            b.unusable.lines_after_break += 1;
            continue;
        }
        any_device |= Device::ALL.iter().any(|&d| f.frame.id == nodes.tpdo(d));
        if b.push(bus, f, nodes) {
            match unknown.iter_mut().find(|(id, _)| *id == f.frame.id) {
                Some(u) => u.1 += 1,
                None => unknown.push((f.frame.id, 1)),
            }
        }
    }
    if log.cut_line.is_some() && b.unusable.sync_break.is_none() && b.segments.len() > 2 {
        b.segments.pop();
        b.unusable.cut_cycle_left_out = true;
    }
    if b.segments.len() < 2 {
        let iface = bus_of
            .iter()
            .position(|b| *b == Some(0))
            .map_or("?".to_string(), |i| log.ifaces[i].clone());
        return Err(ScriptError::NoSync { iface });
    }
    if !any_device {
        let tpdos = Device::ALL
            .iter()
            .map(|&d| format!("0x{:03X}", nodes.tpdo(d)))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(ScriptError::NoDevices { tpdos });
    }
    let received = b
        .segments
        .iter()
        .flat_map(|s| &s.entries)
        .filter(|e| !e.master)
        .count() as u64;
    if b.unusable.unknown_ids * 2 > received {
        unknown.sort_by_key(|u| std::cmp::Reverse(u.1));
        let common = unknown
            .iter()
            .take(4)
            .map(|(id, n)| format!("0x{id:03X} x{n}"))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(ScriptError::Foreign {
            unknown: b.unusable.unknown_ids,
            received,
            common,
        });
    }
    Ok(Script {
        segments: b.segments,
        unusable: b.unusable,
        has_boot: b.has_boot,
    })
}

/// The master's frames seen in the current cycle (a second one is another master's).
#[derive(Default)]
struct Seen {
    sync: [bool; 8],
    command: [bool; 2],
}

struct Builder {
    segments: Vec<Segment>,
    unusable: Unusable,
    seen: Seen,
    last_counter: Option<u8>,
    has_boot: bool,
    sent: u32,
}

impl Builder {
    /// Adds one frame; true when its ID is of no device of this bench.
    fn push(&mut self, bus: u8, f: &drivers::candump::LoggedFrame, nodes: &NodeIds) -> bool {
        let frame = f.frame;
        let kind = master_kind(nodes, &frame);
        let booting = self.segments.len() == 1;
        let mut foreign = false;
        let master = match kind {
            Some(MasterKind::Sync) if bus == 0 => {
                if !self.next_cycle(&frame, f.line) {
                    self.unusable.lines_after_break += 1;
                    return false;
                }
                true
            }
            Some(MasterKind::Sync) => {
                !std::mem::replace(&mut self.seen.sync[bus as usize % 8], true)
            }
            Some(MasterKind::Command(v)) if !booting => {
                !std::mem::replace(&mut self.seen.command[v], true)
            }
            Some(MasterKind::Nmt) if booting => {
                self.has_boot = true;
                true
            }
            Some(_) => true,
            None => {
                foreign = !device_frame(nodes, &frame);
                self.unusable.unknown_ids += foreign as u64;
                false
            }
        };
        if !master && matches!(kind, Some(MasterKind::Sync | MasterKind::Command(_))) {
            self.unusable.second_master += 1;
        }
        let seg = self.segments.last_mut().expect("one segment at least");
        seg.entries.push(Entry {
            bus,
            frame,
            line: f.line,
            master,
            sent_before: self.sent,
        });
        self.sent += master as u32;
        foreign
    }

    /// The master's SYNC on the first bus: a new cycle, unless its counter breaks the
    /// sequence (false: the replay stops before it).
    fn next_cycle(&mut self, sync: &Frame, line: u32) -> bool {
        if let Some(c) = drivers::canopen::parse_sync_any(sync).flatten() {
            if let Some(last) = self.last_counter
                && drivers::canopen::next_sync_counter(last) != c
            {
                // the cycle before the break may have lost frames too: left out
                if self.segments.len() > 2 {
                    self.segments.pop();
                }
                self.unusable.sync_break = Some(SyncBreak {
                    after_cycle: self.segments.len().saturating_sub(2) as u64,
                    line,
                    counter_before: last,
                    counter_at: c,
                });
                return false;
            }
            self.last_counter = Some(c);
        }
        self.segments.push(Segment::default());
        self.seen = Seen::default();
        self.seen.sync[0] = true;
        self.sent = 0;
        true
    }
}
