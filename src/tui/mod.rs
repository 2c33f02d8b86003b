//! `hivc-bench tui`: the operator's screen. It runs the campaign exactly as `run` does (same
//! loop, logs and outputs) on a background thread and is only another consumer of the
//! telemetry; it never touches the loop but through the operator's request flags.
//!
//! May use: rt, plan, campaign, output, analysis.

pub mod app;
pub mod replay;
pub mod state;
pub mod view;

#[cfg(test)]
mod tests;
