//! The controller's buses: `drivers::Bus` (one or two buses, absolute CLOCK_MONOTONIC
//! deadlines) on SocketCAN or on the in-process emulator, plus what a run needs beyond the
//! bus itself (a description for the manifest, the emulated valves' states after a panic).

use drivers::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use drivers::devices::ValveState;
use drivers::frame::Frame;
use drivers::mem_bus::MemBus;
use drivers::socketcan_bus::SocketCanBuses;
use vcan_sim::Emulator;

/// The buses of one run.
pub trait Transport: Bus + Send {
    /// A short description for the manifest.
    fn describe(&self) -> String;
    /// The valves' states as the bench itself knows them, after it has acted on everything
    /// sent so far (the in-process emulator only; a real bench's are not read back).
    fn valve_states(&mut self) -> Option<[ValveState; 2]> {
        None
    }
}

impl Transport for SocketCanBuses {
    fn describe(&self) -> String {
        SocketCanBuses::describe(self)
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

    /// The emulated bench (tests look into its devices' dictionaries).
    pub fn emulator(&self) -> &Emulator {
        &self.emu
    }

    /// Delivers the controller's frames to the emulator and the emulator's back (also what
    /// it had queued on its own, its power-on boot-up messages); false when nothing moved.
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
            any = true;
        }
        self.emu.drain_events().for_each(drop);
        any
    }
}

impl Bus for SimTransport {
    fn bus_count(&self) -> usize {
        self.buses.len()
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        match self.buses.get_mut(bus) {
            Some(b) => b.send(CONTROLLER, frame),
            None => Err(TxError::Unsupported),
        }
    }

    /// Never waits on the wall clock: the emulator answers at once or not at all.
    fn recv_until(&mut self, _deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        loop {
            for (b, bus) in self.buses.iter_mut().enumerate() {
                if let Some(frame) = bus.recv(CONTROLLER) {
                    let rx = RxFrame {
                        frame,
                        timestamp_ns: None,
                    };
                    return Ok(Some((b, rx)));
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
}

impl Transport for SimTransport {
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
