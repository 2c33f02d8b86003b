//! An in-memory CAN bus with N nodes and real CAN semantics: every node sees every frame but
//! its own, in one global order. Deterministic; all storage is allocated at creation. It is
//! for the in-process emulator and for tests, not a stand-in where SocketCAN can run.

use crate::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use crate::frame::Frame;

/// The shared medium: a ring of the last `capacity` frames in global order.
pub struct MemBus {
    ring: Vec<(usize, Frame)>,
    /// Sequence number of the next frame to be written.
    head: u64,
    cursors: Vec<u64>,
    counters: Vec<BusCounters>,
    fd: bool,
    /// Frames the "transceiver" takes before it refuses (emulates a tx queue that drains at once).
    capacity: usize,
}

impl MemBus {
    /// A bus for `nodes` nodes that keeps the last `capacity` frames for slow readers.
    pub fn new(nodes: usize, capacity: usize, fd: bool) -> Self {
        assert!(capacity > 0 && nodes > 0);
        Self {
            ring: vec![(usize::MAX, Frame::raw(0, false, false, false, &[])); capacity],
            head: 0,
            cursors: vec![0; nodes],
            counters: vec![BusCounters::default(); nodes],
            fd,
            capacity,
        }
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.cursors.len()
    }

    /// Puts `frame` on the bus as sent by `node`.
    pub fn send(&mut self, node: usize, frame: &Frame) -> Result<(), TxError> {
        if frame.fd && !self.fd {
            return Err(TxError::Unsupported);
        }
        let slot = (self.head % self.capacity as u64) as usize;
        self.ring[slot] = (node, *frame);
        self.head += 1;
        self.counters[node].tx_frames += 1;
        self.counters[node].bits += crate::busload::classic_frame_bits(frame.len());
        Ok(())
    }

    /// The next frame `node` has not yet seen (not its own), or `None`.
    pub fn recv(&mut self, node: usize) -> Option<Frame> {
        let oldest = self.head.saturating_sub(self.capacity as u64);
        if self.cursors[node] < oldest {
            self.counters[node].rx_overrun += oldest - self.cursors[node];
            self.cursors[node] = oldest;
        }
        while self.cursors[node] < self.head {
            let (from, frame) = self.ring[(self.cursors[node] % self.capacity as u64) as usize];
            self.cursors[node] += 1;
            if from != node {
                self.counters[node].rx_frames += 1;
                self.counters[node].bits += crate::busload::classic_frame_bits(frame.len());
                return Some(frame);
            }
        }
        None
    }

    /// Whether `node` has a frame waiting.
    pub fn pending(&self, node: usize) -> bool {
        let mut c = self.cursors[node].max(self.head.saturating_sub(self.capacity as u64));
        while c < self.head {
            if self.ring[(c % self.capacity as u64) as usize].0 != node {
                return true;
            }
            c += 1;
        }
        false
    }

    /// The counters of `node`.
    pub fn counters(&self, node: usize) -> BusCounters {
        self.counters[node]
    }

    /// A `Bus` view of this medium for one node.
    pub fn port(&mut self, node: usize) -> MemPort<'_> {
        MemPort { bus: self, node }
    }

    /// Whether FD frames are allowed.
    pub fn fd(&self) -> bool {
        self.fd
    }
}

/// One node's view of a `MemBus`.
pub struct MemPort<'a> {
    bus: &'a mut MemBus,
    node: usize,
}

impl Bus for MemPort<'_> {
    fn bus_count(&self) -> usize {
        1
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        if bus != 0 {
            return Err(TxError::Unsupported);
        }
        self.bus.send(self.node, frame)
    }

    /// Never waits: a single-threaded medium has nothing to wait for.
    fn recv_until(&mut self, _deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        Ok(self.bus.recv(self.node).map(|frame| {
            (
                0,
                RxFrame {
                    frame,
                    timestamp_ns: None,
                },
            )
        }))
    }

    fn counters(&self, _bus: usize) -> BusCounters {
        self.bus.counters(self.node)
    }

    fn state(&self, _bus: usize) -> BusState {
        BusState::ErrorActive
    }
}

/// Buses on which nobody answers: every receive waits out its deadline (sleeping, not
/// spinning) and finds nothing. For what a missing bench does to SDO, boot-up and scans.
#[derive(Debug, Clone, Copy)]
pub struct SilentBuses {
    pub buses: usize,
}

impl crate::Bus for SilentBuses {
    fn bus_count(&self) -> usize {
        self.buses
    }
    fn send(&mut self, _bus: usize, _frame: &Frame) -> Result<(), crate::TxError> {
        Ok(())
    }
    fn recv_until(
        &mut self,
        deadline_ns: u64,
    ) -> Result<Option<(usize, crate::RxFrame)>, crate::BusError> {
        loop {
            let now = crate::socketcan_bus::monotonic_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            std::thread::sleep(std::time::Duration::from_nanos(
                (deadline_ns - now).min(1_000_000),
            ));
        }
    }
    fn counters(&self, _bus: usize) -> crate::BusCounters {
        crate::BusCounters::default()
    }
    fn state(&self, _bus: usize) -> crate::BusState {
        crate::BusState::ErrorActive
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(id: u32) -> Frame {
        Frame::classic(id, &[id as u8]).unwrap()
    }

    #[test]
    fn every_node_sees_every_frame_but_its_own_in_one_order() {
        let mut bus = MemBus::new(3, 16, false);
        bus.send(0, &f(1)).unwrap();
        bus.send(1, &f(2)).unwrap();
        bus.send(2, &f(3)).unwrap();
        bus.send(0, &f(4)).unwrap();
        let seen = |bus: &mut MemBus, n| {
            std::iter::from_fn(|| bus.recv(n))
                .map(|x| x.id)
                .collect::<Vec<_>>()
        };
        assert_eq!(seen(&mut bus, 0), vec![2, 3]);
        assert_eq!(seen(&mut bus, 1), vec![1, 3, 4]);
        assert_eq!(seen(&mut bus, 2), vec![1, 2, 4]);
        assert_eq!(bus.counters(0).tx_frames, 2);
        assert_eq!(bus.counters(1).rx_frames, 3);
    }

    #[test]
    fn a_slow_reader_loses_the_oldest_frames_and_counts_them() {
        let mut bus = MemBus::new(2, 4, false);
        for id in 0..10 {
            bus.send(0, &f(id)).unwrap();
        }
        assert!(bus.pending(1));
        let got: Vec<u32> = std::iter::from_fn(|| bus.recv(1)).map(|x| x.id).collect();
        assert_eq!(got, vec![6, 7, 8, 9]);
        assert_eq!(bus.counters(1).rx_overrun, 6);
        assert!(!bus.pending(1));
    }

    #[test]
    fn fd_frames_are_refused_on_a_classic_bus() {
        let mut bus = MemBus::new(2, 4, false);
        let fd = Frame::fd(0x10, &[0; 12]).unwrap();
        assert_eq!(bus.port(0).send(0, &fd), Err(TxError::Unsupported));
        let mut fdbus = MemBus::new(2, 4, true);
        fdbus.port(0).send(0, &fd).unwrap();
        assert_eq!(fdbus.port(1).recv_until(0).unwrap().unwrap().1.frame, fd);
        assert_eq!(
            fdbus.port(0).send(1, &fd),
            Err(TxError::Unsupported),
            "one bus only"
        );
    }
}
