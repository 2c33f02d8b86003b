//! hivc-bench: the HIL bench controller as a library (configuration, profiles, control laws,
//! the real-time loop, transports, outputs, the operator's screen); `main.rs` is the CLI.

pub mod campaign;
pub mod config;
pub mod control;
pub mod loopbench;
pub mod metrics;
pub mod profile;
pub mod record;
pub mod reference;
pub mod rt;
pub mod run;
pub mod safety;
pub mod stats;
pub mod table;
pub mod telemetry;
#[cfg(test)]
mod test_alloc;
pub mod transport;
pub mod tui;
pub mod watch;
