//! `dbc`: the CAN map for the configured node IDs and TPDO mappings, for candump + cantools.

use std::path::Path;

use super::error::CliError;
use crate::plan::inputs::Source;

/// On stdout, or into a new file.
pub fn dbc(bench: &Source, out: Option<&Path>) -> Result<(), CliError> {
    let cfg = bench.bench(None).map_err(CliError::input)?;
    let text = drivers::dbc::dbc_with_layouts(&cfg.nodes(), &cfg.tpdo_layouts());
    match out {
        None => {
            crate::output::terminal::say(&text);
            Ok(())
        }
        Some(p) => crate::output::outdir::create_new(p)
            .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()))
            .map_err(|e| CliError::Input(format!("cannot write {}: {e}", p.display()))),
    }
}
