//! vcan-sim: the paper's two-cylinder HIVC bench as a deterministic plant emulator, and
//! every CAN device on it, speaking the `drivers` crate's CAN map.

pub mod emulator;
pub mod fastexp;
pub mod faults;
pub mod od;
pub mod params;
pub mod plant;
pub mod sensors;

pub use emulator::{Emulator, EmulatorConfig, Event};
pub use params::PlantParams;
