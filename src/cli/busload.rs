//! `busload`: the CAN map's load on the buses in use and the loop rates it allows.

use super::error::CliError;
use crate::output::terminal::{say, say_err};
use crate::plan::inputs::Source;

pub fn busload(bench: &Source, bus: Option<&str>) -> Result<(), CliError> {
    let cfg = bench.bench(bus).map_err(CliError::input)?;
    for w in cfg.warnings() {
        say_err(&format!("warning: {w}"));
    }
    say(&crate::output::table::busload_report(&cfg));
    Ok(())
}
