//! Tools for the rig outside a campaign: zeroing the load cell (`tare`), the force loop's
//! stability margin (`margin`) and the real-time loop's own timing (`loopbench`).
//!
//! May use: rt, plan, buses, campaign, output, analysis.

pub mod loopbench;
pub mod margin;
pub mod tare;
