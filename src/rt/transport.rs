//! The controller's buses as the loop sees them: `drivers::Bus` (one or two buses, absolute
//! CLOCK_MONOTONIC deadlines) plus what a run needs beyond the bus itself (a description for
//! the manifest, the valves' states after a panic where the bench can tell them). SocketCAN
//! implements it here; the in-process emulator is a transport outside `rt`
//! (`crate::buses::sim`), as any other bench would be.

use drivers::bus::Bus;
use drivers::devices::ValveState;
use drivers::socketcan_bus::SocketCanBuses;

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
