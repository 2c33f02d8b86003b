//! hivc-bench: the HIL bench controller as a library; `main.rs` is the CLI.
//!
//! - `plan`: configuration, plant and profiles validated into a `RunPlan` (non-real-time).
//! - `rt`: what the loop thread runs: the staged cycle and its pure stages (real-time).
//! - `host`: the non-real-time shell: campaigns, recorder, output folders, signals, tables,
//!   the operator's screen.

pub mod buses;
pub mod host;
pub mod plan;
pub mod rt;
#[cfg(test)]
mod test_alloc;
