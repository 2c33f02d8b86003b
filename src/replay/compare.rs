//! What a replay found: the controller's frames per cycle against the recording's, byte for
//! byte, and its valve commands in volts (decoded with the valves' own scaling) beside the
//! recorded ones. Pure: the script and what the controller sent in, the comparison out.

use drivers::devices::{SpoolScale, ValveCommand};
use drivers::frame::Frame;
use drivers::nodes::{Device, NodeIds};
use serde::Serialize;

use super::script::Script;
use super::transport::Sent;

/// One valve's command in one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Command {
    pub control_word: u16,
    pub spool_v: f64,
}

/// One cycle of the comparison.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CycleDiff {
    pub cycle: u64,
    /// Tested and disturbance valve, as recorded and as computed now (None: no command).
    pub recorded: [Option<Command>; 2],
    pub replayed: [Option<Command>; 2],
    /// Every frame of the cycle the same bytes on the same bus, in the same order.
    pub identical: bool,
}

impl CycleDiff {
    /// Replayed less recorded spool command, volts (None where either has none).
    pub fn du_v(&self, valve: usize) -> Option<f64> {
        Some(self.replayed[valve]?.spool_v - self.recorded[valve]?.spool_v)
    }
}

/// Frames compared in a stretch of the log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FrameCount {
    pub recorded: u64,
    pub replayed: u64,
    /// Positions where the two differ (bus, ID or data), and frames one has and the other not.
    pub differing: u64,
}

/// The whole comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub boot: FrameCount,
    pub cycles: FrameCount,
    /// Cycles in the log, and those whose frames are all the same.
    pub cycles_recorded: u64,
    pub cycles_identical: u64,
    /// The first cycle whose frames differ, and the log line of its first recorded frame.
    pub first_difference: Option<(u64, u32)>,
    /// Largest and rms |replayed − recorded| spool command, tested and disturbance valve, V.
    pub max_abs_du_v: [f64; 2],
    pub rms_du_v: [f64; 2],
    /// Cycles with a command on one side and none on the other.
    pub command_missing: u64,
    /// Every frame the controller sent, boot and cycles, is the recorded bytes.
    pub bit_identical: bool,
    #[serde(skip)]
    pub per_cycle: Vec<CycleDiff>,
}

/// Compares `sent` (what the controller sent, per segment) with `script`.
pub fn compare(
    script: &Script,
    sent: &[Sent],
    nodes: &NodeIds,
    spool: &[SpoolScale; 2],
) -> Comparison {
    let empty = Sent::default();
    let recorded = |i: usize| -> Vec<(u8, Frame)> {
        script.segments[i]
            .master()
            .map(|e| (e.bus, e.frame))
            .collect()
    };
    // a log without its boot has nothing to compare the controller's NMT start with
    let boot = if script.has_boot {
        count(&recorded(0), &sent.first().unwrap_or(&empty).frames)
    } else {
        FrameCount::default()
    };
    let mut cycles = FrameCount::default();
    let mut per_cycle = Vec::with_capacity(script.segments.len().saturating_sub(1));
    let mut first_difference = None;
    for i in 1..script.segments.len() {
        let (rec, now) = (recorded(i), &sent.get(i).unwrap_or(&empty).frames);
        let c = count(&rec, now);
        cycles.recorded += c.recorded;
        cycles.replayed += c.replayed;
        cycles.differing += c.differing;
        let cycle = (i - 1) as u64;
        if c.differing > 0 && first_difference.is_none() {
            let line = script.segments[i].entries.first().map_or(0, |e| e.line);
            first_difference = Some((cycle, line));
        }
        per_cycle.push(CycleDiff {
            cycle,
            recorded: commands(&rec, nodes, spool),
            replayed: commands(now, nodes, spool),
            identical: c.differing == 0,
        });
    }
    let (max_abs_du_v, rms_du_v, command_missing) = command_stats(&per_cycle);
    Comparison {
        boot,
        cycles,
        cycles_recorded: per_cycle.len() as u64,
        cycles_identical: per_cycle.iter().filter(|c| c.identical).count() as u64,
        first_difference,
        max_abs_du_v,
        rms_du_v,
        command_missing,
        bit_identical: boot.differing == 0 && cycles.differing == 0,
        per_cycle,
    }
}

/// Position by position.
fn count(recorded: &[(u8, Frame)], replayed: &[(u8, Frame)]) -> FrameCount {
    let same = recorded
        .iter()
        .zip(replayed)
        .filter(|(a, b)| a == b)
        .count();
    FrameCount {
        recorded: recorded.len() as u64,
        replayed: replayed.len() as u64,
        differing: (recorded.len().max(replayed.len()) - same) as u64,
    }
}

/// Each valve's first command of a cycle, decoded.
fn commands(
    frames: &[(u8, Frame)],
    nodes: &NodeIds,
    spool: &[SpoolScale; 2],
) -> [Option<Command>; 2] {
    [(0, Device::ValveT), (1, Device::ValveD)].map(|(i, d)| {
        let f = frames
            .iter()
            .find(|(_, f)| f.id == nodes.rpdo(d) && !f.extended)?;
        let c = ValveCommand::decode(&f.1, &spool[i]).ok()?;
        Some(Command {
            control_word: c.control,
            spool_v: c.spool_cmd_v,
        })
    })
}

fn command_stats(per_cycle: &[CycleDiff]) -> ([f64; 2], [f64; 2], u64) {
    let mut max = [0.0f64; 2];
    let mut sum_sq = [0.0f64; 2];
    let mut n = [0u64; 2];
    let mut missing = 0;
    for c in per_cycle {
        for v in 0..2 {
            match c.du_v(v) {
                Some(d) => {
                    max[v] = max[v].max(d.abs());
                    sum_sq[v] += d * d;
                    n[v] += 1;
                }
                None if c.recorded[v].is_some() != c.replayed[v].is_some() => missing += 1,
                None => {}
            }
        }
    }
    let rms = [0, 1].map(|v| {
        if n[v] > 0 {
            (sum_sq[v] / n[v] as f64).sqrt()
        } else {
            0.0
        }
    });
    (max, rms, missing)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::script::{Entry, Segment, Unusable};
    use drivers::canopen;

    fn entry(frame: Frame, master: bool) -> Entry {
        Entry {
            bus: 0,
            frame,
            line: 1,
            master,
            sent_before: 0,
        }
    }

    fn command(nodes: &NodeIds, d: Device, v: f64) -> Frame {
        ValveCommand {
            control: 0x0F,
            spool_cmd_v: v,
        }
        .encode(nodes.rpdo(d), &SpoolScale::default())
        .unwrap()
    }

    /// A command 0.5 V off in one cycle of two: one cycle differs, by 0.5 V (to the
    /// scaling's resolution), rms 0.5 / sqrt 2.
    #[test]
    fn a_changed_command_is_found_in_its_cycle_in_volts() {
        let nodes = bench_config::BenchConfig::shipped().nodes();
        let sync = canopen::sync_frame_of(Some(1));
        let cycle = |v: f64| Segment {
            entries: vec![
                entry(sync, true),
                entry(command(&nodes, Device::ValveT, v), true),
                entry(command(&nodes, Device::ValveD, 0.0), true),
            ],
        };
        let script = Script {
            segments: vec![Segment::default(), cycle(1.0), cycle(2.0)],
            unusable: Unusable::default(),
            has_boot: false,
        };
        let sent_of = |seg: &Segment| Sent {
            frames: seg.entries.iter().map(|e| (e.bus, e.frame)).collect(),
        };
        let mut sent: Vec<Sent> = script.segments.iter().map(sent_of).collect();
        let spool = [SpoolScale::default(); 2];
        let same = compare(&script, &sent, &nodes, &spool);
        assert!(same.bit_identical);
        assert_eq!(same.cycles_identical, 2);
        assert_eq!(same.max_abs_du_v, [0.0, 0.0]);
        sent[2] = sent_of(&cycle(2.5));
        let diff = compare(&script, &sent, &nodes, &spool);
        assert!(!diff.bit_identical);
        assert_eq!(diff.first_difference.map(|d| d.0), Some(1));
        assert_eq!(diff.cycles.differing, 1);
        assert!(
            (diff.max_abs_du_v[0] - 0.5).abs() < 2e-3,
            "{:?}",
            diff.max_abs_du_v
        );
        assert!((diff.rms_du_v[0] - 0.5 / 2f64.sqrt()).abs() < 2e-3);
        // a cycle the controller sent nothing in: all its frames differ, its commands missing
        sent[1] = Sent::default();
        let gone = compare(&script, &sent, &nodes, &spool);
        assert_eq!(gone.cycles.differing, 4);
        assert_eq!(gone.command_missing, 2);
    }
}
