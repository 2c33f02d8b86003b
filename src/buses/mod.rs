//! The buses of a run as the shell opens them, and the CANopen bring-up before the loop:
//! the in-process emulator as a transport (`sim`), opening SocketCAN or the emulator
//! (`open`), each device's identity and dictionary over SDO (`devices`) and the boot that
//! configures and starts them (`boot`).
//!
//! May use: rt, plan.

pub mod boot;
pub mod devices;
pub mod open;
pub mod sim;
pub mod tap;
