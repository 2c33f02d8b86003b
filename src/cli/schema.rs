//! `schema`: the configuration reference on stdout (docs/reference.md is its output).

use super::error::CliError;

pub fn schema() -> Result<(), CliError> {
    crate::output::terminal::say(&crate::plan::reference::reference());
    Ok(())
}
