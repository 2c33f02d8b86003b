//! The script as the controller's transport: the devices' frames handed out in their
//! segment once the controller has sent what preceded them; what it sends kept per segment.

use drivers::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use drivers::canopen::COB_SYNC;
use drivers::frame::Frame;

use super::script::Script;
use crate::rt::transport::Transport;

/// What the controller sent in one segment.
#[derive(Default, Clone)]
pub struct Sent {
    pub frames: Vec<(u8, Frame)>,
}

/// The script as the controller's transport.
pub struct ReplayTransport {
    script: Script,
    buses: usize,
    /// The segment the controller is in (0: the boot).
    seg: usize,
    next: usize,
    sent_here: u32,
    /// What the controller sent, per segment (beyond the log's end: counted only).
    pub sent: Vec<Sent>,
    pub sent_past_end: u64,
    /// Received frames the controller did not ask for before its next SYNC.
    pub unread: u64,
    /// The loop's records, drained at each SYNC (the cycle pushed them before it; lock-step
    /// on one thread, so the ring never fills).
    records: Option<rtrb::Consumer<crate::rt::record::CycleRecord>>,
    /// Asked to stop (as an operator would) when the log has no more cycles.
    stop_at_end: Option<std::sync::Arc<crate::rt::cycle::Flags>>,
    /// The first cycle the log has no recording of (the controller was asked to stop then).
    pub log_ended_at_cycle: Option<u64>,
}

impl ReplayTransport {
    pub fn new(script: Script, buses: usize) -> Self {
        let n = script.segments.len();
        Self {
            script,
            buses: buses.max(1),
            seg: 0,
            next: 0,
            sent_here: 0,
            sent: vec![Sent::default(); n],
            sent_past_end: 0,
            unread: 0,
            records: None,
            stop_at_end: None,
            log_ended_at_cycle: None,
        }
    }

    /// Asks the loop to stop through `flags` when the log's cycles are used up: what the
    /// controller does past the recording is not the recording's (no made-up watchdog trip).
    pub fn stop_at_end(&mut self, flags: std::sync::Arc<crate::rt::cycle::Flags>) {
        self.stop_at_end = Some(flags);
    }

    /// Drains the loop's records ring at each SYNC.
    pub fn drain(&mut self, records: rtrb::Consumer<crate::rt::record::CycleRecord>) {
        self.records = Some(records);
    }

    /// The script it plays.
    pub fn script(&self) -> &Script {
        &self.script
    }

    fn advance(&mut self) {
        if let Some(s) = self.script.segments.get(self.seg) {
            self.unread += s.entries[self.next.min(s.entries.len())..]
                .iter()
                .filter(|e| !e.master)
                .count() as u64;
        }
        self.seg += 1;
        self.next = 0;
        self.sent_here = 0;
        if self.seg == self.script.segments.len() {
            self.log_ended_at_cycle = Some(self.seg as u64 - 1);
            if let Some(f) = &self.stop_at_end {
                f.stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }
}

impl Bus for ReplayTransport {
    fn bus_count(&self) -> usize {
        self.buses
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        if bus == 0 && frame.id == COB_SYNC && !frame.extended {
            self.advance();
            if let Some(r) = self.records.as_mut() {
                while r.pop().is_ok() {}
            }
        }
        match self.sent.get_mut(self.seg) {
            Some(s) => s.frames.push((bus as u8, *frame)),
            None => self.sent_past_end += 1,
        }
        self.sent_here += 1;
        Ok(())
    }

    fn recv_until(&mut self, _deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        let Some(seg) = self.script.segments.get(self.seg) else {
            return Ok(None);
        };
        while let Some(e) = seg.entries.get(self.next) {
            if e.master {
                self.next += 1;
                continue;
            }
            if e.sent_before > self.sent_here {
                return Ok(None);
            }
            self.next += 1;
            let rx = RxFrame {
                frame: e.frame,
                timestamp_ns: None,
            };
            return Ok(Some((e.bus as usize, rx)));
        }
        Ok(None)
    }

    fn counters(&self, _bus: usize) -> BusCounters {
        BusCounters::default()
    }

    fn state(&self, _bus: usize) -> BusState {
        BusState::ErrorActive
    }
}

impl Transport for ReplayTransport {
    fn describe(&self) -> String {
        format!(
            "replay of a recorded log ({} cycles)",
            self.script.segments.len() - 1
        )
    }
}
