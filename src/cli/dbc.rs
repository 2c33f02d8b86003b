//! `dbc`: the CAN map for the configured node IDs and TPDO mappings, for candump + cantools.

use std::path::Path;

use super::error::CliError;
use crate::plan::inputs::Source;

/// On stdout, or into a new file (an existing one only with `replace`), saying what it wrote.
pub fn dbc(bench: &Source, out: Option<&Path>, replace: bool) -> Result<(), CliError> {
    let cfg = bench.bench(None).map_err(CliError::input)?;
    let text = drivers::dbc::dbc_with_layouts(&cfg.nodes(), &cfg.tpdo_layouts());
    let Some(p) = out else {
        crate::output::terminal::say(&text);
        return Ok(());
    };
    let exists = std::fs::symlink_metadata(p).is_ok();
    let written = if exists && replace {
        bench_config::fsio::write_atomic(p, text.as_bytes()).map_err(|e| e.to_string())
    } else if exists {
        return Err(CliError::Input(format!(
            "{} already exists; pass --replace to write over it, or choose another name",
            p.display()
        )));
    } else {
        crate::output::outdir::create_new(p)
            .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()))
            .map_err(|e| e.to_string())
    };
    written.map_err(|e| CliError::Input(format!("cannot write {}: {e}", p.display())))?;
    let messages = text.lines().filter(|l| l.starts_with("BO_ ")).count();
    crate::output::terminal::say(&format!(
        "{} {} ({messages} messages: the CAN map of {}); `candump -L can0 | python3 -m cantools decode {}` decodes a bus with it\n",
        if exists { "replaced" } else { "wrote" },
        p.display(),
        bench.path().display(),
        p.display()
    ));
    Ok(())
}
