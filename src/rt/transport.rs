//! The controller's view of its buses: one or two, SocketCAN or the in-process emulator.
//! Deadlines are absolute CLOCK_MONOTONIC nanoseconds, the loop's own clock.

use drivers::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use drivers::devices::ValveState;
use drivers::frame::Frame;
use drivers::mem_bus::MemBus;
use drivers::socketcan_bus::{RxFilter, SocketCanBus, wait_readable_ns};
use vcan_sim::Emulator;

/// Every bus the controller uses.
pub trait Transport: Send {
    /// Number of buses.
    fn bus_count(&self) -> usize;
    /// Non-blocking send on bus `bus`.
    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError>;
    /// The next frame from any bus, waiting at most until `deadline_ns` (CLOCK_MONOTONIC).
    fn recv_until(&mut self, deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError>;
    /// Counters of bus `bus`.
    fn counters(&self, bus: usize) -> BusCounters;
    /// Error state of bus `bus`.
    fn state(&self, bus: usize) -> BusState;
    /// A short description for the manifest.
    fn describe(&self) -> String;
    /// The valves' states as the bench itself knows them, after it has acted on everything
    /// sent so far (the in-process emulator only).
    fn valve_states(&mut self) -> Option<[ValveState; 2]> {
        None
    }
}

const CONTROLLER: usize = 0;
const EMULATOR: usize = 1;

/// The in-process bench: in-memory buses with the emulator as the second node. The emulator
/// runs when the controller waits for frames, so the exchange is deterministic.
pub struct SimTransport {
    buses: Vec<MemBus>,
    emu: Emulator,
}

impl SimTransport {
    /// Wraps an emulator on `n` in-memory buses.
    pub fn new(emu: Emulator, n: usize, fd: bool) -> Self {
        Self {
            buses: (0..n.max(1)).map(|_| MemBus::new(2, 4096, fd)).collect(),
            emu,
        }
    }

    fn pump(&mut self) -> bool {
        let mut any = false;
        for b in 0..self.buses.len() {
            while let Some(f) = self.buses[b].recv(EMULATOR) {
                self.emu.on_frame(b, &f);
                any = true;
            }
        }
        let n = self.buses.len();
        for (b, f) in self.emu.drain_outbox() {
            let _ = self.buses[b.min(n - 1)].send(EMULATOR, &f);
        }
        self.emu.drain_events().for_each(drop);
        any
    }
}

impl Transport for SimTransport {
    fn bus_count(&self) -> usize {
        self.buses.len()
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        match self.buses.get_mut(bus) {
            Some(b) => b.send(CONTROLLER, frame),
            None => Err(TxError::Unsupported),
        }
    }

    fn recv_until(&mut self, _deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        loop {
            for (b, bus) in self.buses.iter_mut().enumerate() {
                if let Some(frame) = bus.recv(CONTROLLER) {
                    return Ok(Some((
                        b,
                        RxFrame {
                            frame,
                            timestamp_ns: None,
                        },
                    )));
                }
            }
            if !self.pump() {
                return Ok(None);
            }
        }
    }

    fn counters(&self, bus: usize) -> BusCounters {
        self.buses
            .get(bus)
            .map(|b| b.counters(CONTROLLER))
            .unwrap_or_default()
    }

    fn state(&self, bus: usize) -> BusState {
        if self.emu.bus_off(bus) {
            BusState::BusOff
        } else {
            BusState::ErrorActive
        }
    }

    fn describe(&self) -> String {
        format!(
            "sim ({} in-memory bus{})",
            self.buses.len(),
            if self.buses.len() > 1 { "es" } else { "" }
        )
    }

    fn valve_states(&mut self) -> Option<[ValveState; 2]> {
        while self.pump() {}
        Some(self.emu.valve_states())
    }
}

/// One or two SocketCAN interfaces.
pub struct SocketTransport {
    buses: Vec<SocketCanBus>,
    next: usize,
}

/// An interface that cannot be opened.
#[derive(Debug, thiserror::Error)]
#[error("cannot open CAN interface `{iface}`: {source}")]
pub struct OpenError {
    pub iface: String,
    #[source]
    pub source: std::io::Error,
}

impl SocketTransport {
    /// Opens the interfaces with kernel filters for the controller's function codes.
    pub fn open(ifaces: &[String], fd: bool, filter: RxFilter) -> Result<Self, OpenError> {
        let buses = ifaces
            .iter()
            .map(|i| {
                SocketCanBus::open(i, fd, &filter).map_err(|source| OpenError {
                    iface: i.clone(),
                    source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { buses, next: 0 })
    }
}

impl Transport for SocketTransport {
    fn bus_count(&self) -> usize {
        self.buses.len()
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        match self.buses.get_mut(bus) {
            Some(b) => b.send(frame),
            None => Err(TxError::Unsupported),
        }
    }

    fn recv_until(&mut self, deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        let mut fds = [0; 2];
        let n = self.buses.len().min(2);
        loop {
            // Round-robin so one busy bus cannot starve the other.
            for k in 0..n {
                let b = (self.next + k) % n;
                if let Some(f) = self.buses[b].try_recv()? {
                    self.next = (b + 1) % n;
                    return Ok(Some((b, f)));
                }
            }
            for (fd, bus) in fds.iter_mut().zip(&self.buses) {
                *fd = bus.raw_fd();
            }
            if !wait_readable_ns(&fds[..n], deadline_ns)? {
                return Ok(None);
            }
        }
    }

    fn counters(&self, bus: usize) -> BusCounters {
        self.buses
            .get(bus)
            .map(|b| b.counters())
            .unwrap_or_default()
    }

    fn state(&self, bus: usize) -> BusState {
        self.buses.get(bus).map_or(BusState::BusOff, |b| b.state())
    }

    fn describe(&self) -> String {
        self.buses
            .iter()
            .map(|b| b.iface().to_string())
            .collect::<Vec<_>>()
            .join(",")
    }
}
