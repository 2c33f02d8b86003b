//! `hivc-bench replay`: a recorded CAN log as the bench. The log becomes a script of
//! segments, one per recorded cycle (`script`, pure); the script is the controller's
//! transport, handing out the devices' frames as recorded and keeping what the controller
//! sends (`transport`); what it sent is compared with the recording byte for byte and in
//! volts (`compare`, pure) and drawn (`plot`).
//!
//! May use: rt, plan, report.

pub mod compare;
pub mod plot;
pub mod script;
pub mod transport;
