//! Everything hivc-bench and vcan-sim say to each other over CAN: frames, bus backends
//! (SocketCAN and an in-memory bus), the CANopen subset, the DBC-generated CAN map and the
//! typed device codecs. Both binaries depend on this crate, so they cannot disagree on a frame.

pub mod bus;
pub mod busload;
pub mod candump;
pub mod canopen;
pub mod cia408;
pub mod dbc;
pub mod devices;
pub mod eds;
pub mod frame;
pub mod iface;
pub mod mem_bus;
pub mod nodes;
pub mod pdo;
pub mod router;
pub mod sdo;
pub mod signal;
pub mod socketcan_bus;

/// The CAN map generated from `hivc-bench.dbc` at build time.
pub mod can_map {
    use crate::signal::MessageSpec;
    include!(concat!(env!("OUT_DIR"), "/can_map.rs"));
}

/// The DBC text itself, for tools that want to print or export it.
pub const DBC_TEXT: &str = include_str!("../hivc-bench.dbc");

pub use bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
pub use frame::Frame;
