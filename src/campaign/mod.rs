//! Playing a campaign: runs one after another (or on workers), each on its real-time loop
//! thread with a recorder thread beside it (`play`); the recorder and its telemetry to the
//! screen; progress and ETA; signals and the panic hook that make a stop safe.
//!
//! May use: rt, plan, buses, output, analysis.

pub mod candump;
pub mod play;
pub mod progress;
pub mod recorder;
pub mod safety;
pub mod signals;
pub mod telemetry;

#[cfg(test)]
mod hold_tests;
