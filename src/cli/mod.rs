//! The command line: the arguments (`args`), one file per command, and the typed error whose
//! kind is the exit code (`error`). `main.rs` only parses, dispatches and exits.
//!
//! May use: rt, plan, buses, campaign, output, analysis, report, tui, rig, replay, identify.

pub mod args;
pub mod browse;
pub mod busload;
pub mod dbc;
pub mod devices;
pub mod dispatch;
pub mod eds;
pub mod error;
pub mod identify;
pub mod loopbench;
pub mod manual;
pub mod margin;
pub mod merge;
pub mod replay;
pub mod report;
pub mod run;
pub mod schema;
pub mod sdo;
pub mod tare;
