//! The real-time side: everything the loop thread runs. Pure stages (control laws,
//! references, supervisors, the sequencer) and a thin shell (the cycle, the I/O stage, the
//! transports, the thread's real-time set-up). Nothing here allocates, locks or logs inside
//! the cycle; the only system calls are CAN I/O and the clock. Its one input is
//! `spec::LoopSpec`.
//!
//! May use: nothing of the other folders (only the bench-config and drivers crates).

pub mod control;
pub mod cycle;
pub mod io;
pub mod oscillation;
pub mod record;
pub mod reference;
pub mod sample;
pub mod sequencer;
pub mod spec;
pub mod stats;
pub mod supervisor;
pub mod thread;
pub mod transport;
pub mod trip;
pub mod watch;
