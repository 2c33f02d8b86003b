//! A transport that passes every frame through and copies it, with its time and bus, into a
//! lock-free ring for a writer outside the loop (`run --candump`): the frames the controller
//! sends and the ones it receives, boot included, in the order the controller saw them.
//! In the loop it only copies a fixed-size record (no allocation, no lock, no syscall).

use drivers::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use drivers::devices::ValveState;
use drivers::frame::Frame;

use crate::rt::transport::Transport;

/// One frame as the tap saw it.
#[derive(Clone, Copy)]
pub struct TappedFrame {
    /// Lock-step: the bench time of the cycle (SYNCs sent × period), the same in every run of
    /// the same inputs; real time: CLOCK_REALTIME. Nanoseconds.
    pub t_ns: u64,
    pub bus: u8,
    /// Sent by the controller (false: received).
    pub tx: bool,
    pub frame: Frame,
}

/// Where the tap's times come from.
#[derive(Debug, Clone, Copy)]
pub enum TapClock {
    /// The cycle's bench time: SYNCs sent so far on the first bus, less one, times the
    /// period (cycle k's frames at k periods; the boot's at 0).
    BenchTime { period_ns: u64 },
    /// The wall clock (CLOCK_REALTIME, as candump writes it).
    Wall,
}

/// The transport with the tap on it.
pub struct Tap {
    inner: Box<dyn Transport>,
    frames: rtrb::Producer<TappedFrame>,
    clock: TapClock,
    syncs: u64,
    /// Frames the ring had no room for (real time; lock-step waits for the writer).
    pub dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl Tap {
    pub fn new(
        inner: Box<dyn Transport>,
        frames: rtrb::Producer<TappedFrame>,
        clock: TapClock,
    ) -> Self {
        Self {
            inner,
            frames,
            clock,
            syncs: 0,
            dropped: Default::default(),
        }
    }

    fn now_ns(&self) -> u64 {
        match self.clock {
            TapClock::BenchTime { period_ns } => self.syncs.saturating_sub(1) * period_ns,
            TapClock::Wall => std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64),
        }
    }

    fn copy(&mut self, bus: usize, tx: bool, frame: &Frame) {
        let rec = TappedFrame {
            t_ns: self.now_ns(),
            bus: bus as u8,
            tx,
            frame: *frame,
        };
        let mut rec = Some(rec);
        while let Some(r) = rec.take() {
            match self.frames.push(r) {
                Ok(()) => {}
                // lock-step: bench time waits for the writer, so the log is whole
                Err(rtrb::PushError::Full(r))
                    if matches!(self.clock, TapClock::BenchTime { .. }) =>
                {
                    if self.frames.is_abandoned() {
                        return;
                    }
                    std::thread::yield_now();
                    rec = Some(r);
                }
                // real time: the loop never waits; the loss is counted and said
                Err(_) => {
                    self.dropped
                        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            }
        }
    }
}

impl Bus for Tap {
    fn bus_count(&self) -> usize {
        self.inner.bus_count()
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        // one SYNC per cycle on the first bus (a second bus gets its own copy)
        if bus == 0 && frame.id == drivers::canopen::COB_SYNC && !frame.extended {
            self.syncs += 1;
        }
        let r = self.inner.send(bus, frame);
        if r.is_ok() {
            self.copy(bus, true, frame);
        }
        r
    }

    fn recv_until(&mut self, deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        let r = self.inner.recv_until(deadline_ns);
        if let Ok(Some((bus, rx))) = &r {
            let frame = rx.frame;
            self.copy(*bus, false, &frame);
        }
        r
    }

    fn counters(&self, bus: usize) -> BusCounters {
        self.inner.counters(bus)
    }

    fn state(&self, bus: usize) -> BusState {
        self.inner.state(bus)
    }
}

impl Transport for Tap {
    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn valve_states(&mut self) -> Option<[ValveState; 2]> {
        self.inner.valve_states()
    }
}
