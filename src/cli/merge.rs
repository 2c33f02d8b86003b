//! `merge --out DIR SHARD_DIR...`: a campaign's shards joined into one campaign folder.

use std::path::{Path, PathBuf};

use super::error::CliError;
use crate::output::table;
use crate::output::terminal::say;

pub fn merge(out: &Path, dirs: &[PathBuf]) -> Result<(), CliError> {
    let runs = crate::output::merge::merge(dirs, out).map_err(CliError::input)?;
    let rows: Vec<table::Row> = runs
        .into_iter()
        .filter_map(|r| serde_json::from_value(r).ok())
        .collect();
    say(&table::results_table(&rows));
    say(&table::variation_table(&rows));
    say(&format!(
        "merged {} shards into {}\n",
        dirs.len(),
        out.display()
    ));
    super::report::after(out, None);
    Ok(())
}
