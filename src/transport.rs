//! The controller's view of its buses: one or two, SocketCAN or the in-process emulator.

use std::time::Instant;

use drivers::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use drivers::frame::Frame;
use drivers::mem_bus::MemBus;
use drivers::socketcan_bus::{RxFilter, SocketCanBus, wait_readable};
use vcan_sim::Emulator;

/// Every bus the controller uses.
pub trait Transport: Send {
    /// Number of buses.
    fn bus_count(&self) -> usize;
    /// Non-blocking send on bus `bus`.
    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError>;
    /// The next frame from any bus, waiting at most until `deadline`.
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<(usize, RxFrame)>, BusError>;
    /// Counters of bus `bus`.
    fn counters(&self, bus: usize) -> BusCounters;
    /// Error state of bus `bus`.
    fn state(&self, bus: usize) -> BusState;
    /// A short description for the manifest.
    fn describe(&self) -> String;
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
            buses: (0..n).map(|_| MemBus::new(2, 4096, fd)).collect(),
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
        self.buses[bus].send(CONTROLLER, frame)
    }

    fn recv_until(&mut self, _deadline: Instant) -> Result<Option<(usize, RxFrame)>, BusError> {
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
        self.buses[bus].counters(CONTROLLER)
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
}

/// One or two SocketCAN interfaces.
pub struct SocketTransport {
    buses: Vec<SocketCanBus>,
    next: usize,
}

impl SocketTransport {
    /// Opens the interfaces with kernel filters for the controller's function codes.
    pub fn open(ifaces: &[String], fd: bool, filter: RxFilter) -> std::io::Result<Self> {
        let buses = ifaces
            .iter()
            .map(|i| SocketCanBus::open(i, fd, &filter))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { buses, next: 0 })
    }
}

impl Transport for SocketTransport {
    fn bus_count(&self) -> usize {
        self.buses.len()
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        self.buses[bus].send(frame)
    }

    fn recv_until(&mut self, deadline: Instant) -> Result<Option<(usize, RxFrame)>, BusError> {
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
            if !wait_readable(&fds[..n], deadline)? {
                return Ok(None);
            }
        }
    }

    fn counters(&self, bus: usize) -> BusCounters {
        self.buses[bus].counters()
    }

    fn state(&self, bus: usize) -> BusState {
        self.buses[bus].state()
    }

    fn describe(&self) -> String {
        self.buses
            .iter()
            .map(|b| b.iface().to_string())
            .collect::<Vec<_>>()
            .join(",")
    }
}
