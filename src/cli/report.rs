//! `report DIR` (again from the folder's files) and `compare A B --out DIR`.

use std::path::Path;

use super::error::CliError;
use crate::output::terminal::{say, say_err};

/// `report DIR`, or `compare A B` into `dir`.
pub fn report(dir: &Path, compare: Option<(&Path, &Path)>) -> Result<(), CliError> {
    let w = match compare {
        None => crate::report::make::write(dir),
        Some((a, b)) => crate::report::compare::write(a, b, dir),
    }
    .map_err(CliError::input)?;
    say(&format!(
        "{} and {}\n",
        w.markdown.display(),
        w.html.display()
    ));
    Ok(())
}

/// The report of a campaign that has ended, drawn on `threads` threads (the campaign's jobs;
/// every core when none); a report that cannot be made is a warning (the campaign's own
/// files are complete without it, and `report DIR` can try again).
pub fn after(dir: &Path, threads: Option<usize>) {
    let made = match threads {
        Some(n) => crate::report::make::write_with(dir, n),
        None => crate::report::make::write(dir),
    };
    if let Err(e) = made {
        say_err(&format!(
            "warning: no report: {e} (try again with `hivc-bench report {}`)",
            dir.display()
        ));
    }
}
