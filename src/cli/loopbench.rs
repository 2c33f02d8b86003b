//! `loopbench`: the real-time loop's lateness and compute time on the in-process emulator.

use std::path::Path;

use super::error::CliError;
use crate::plan::inputs::Source;

pub fn loopbench(
    bench: &Source,
    seconds: f64,
    trials: usize,
    cyclictest: bool,
    out: &Path,
) -> Result<(), CliError> {
    let cfg = bench.bench(None).map_err(CliError::input)?;
    let plant = vcan_sim::PlantParams::default();
    let r = crate::rig::loopbench::run(&cfg, seconds, trials, cyclictest, out, plant)
        .map_err(CliError::aborted)?;
    crate::output::terminal::say(&r);
    Ok(())
}
