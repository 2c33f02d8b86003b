//! hivc-bench: the HIL bench controller as a library; `main.rs` is the command line.
//!
//! One folder is real time, every other one is not:
//! - `rt`: what the loop thread runs: the staged cycle and its pure stages. It takes one
//!   input (`rt::spec::LoopSpec`) and uses nothing of the other folders.
//! - `plan`: configuration, plant and profiles validated into a `RunPlan`, and each run's
//!   `LoopSpec`.
//! - `buses`: the buses of a run (SocketCAN, the in-process emulator) and the CANopen boot.
//! - `analysis`: metrics, frequency responses and the linearised bench.
//! - `output`: a campaign's folder and files, scoring, tables, shards.
//! - `campaign`: playing a campaign: loop and recorder threads, signals, progress.
//! - `report`: report.md / report.html and figures from a campaign's files.
//! - `replay`: a recorded CAN log fed back to the controller, its commands compared.
//! - `tui`: the operator's screen.
//! - `rig`: tools for the rig outside a campaign (tare, margin, loopbench).
//! - `cli`: the command line, one file per command (`main.rs` only dispatches).
//!
//! Each folder's `mod.rs` says what it owns and which folders it may use; a test holds the
//! imports to that and finds no import circle between modules.

pub mod analysis;
pub mod buses;
pub mod campaign;
pub mod cli;
pub mod identify;
pub mod output;
pub mod plan;
pub mod replay;
pub mod report;
pub mod rig;
pub mod rt;
#[cfg(test)]
mod test_alloc;
pub mod tui;
