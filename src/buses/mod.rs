//! The buses of a run as the shell opens them: the in-process emulator as a transport
//! (`sim`), SocketCAN, and the CANopen boot that brings the devices up before the loop.
//! May use `rt` (the transport trait), `plan`, the emulator and the drivers.

pub mod sim;
