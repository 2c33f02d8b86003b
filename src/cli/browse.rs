//! `ls [DIR]` and `show DIR`: past campaigns from their own files (manifest.json and
//! summary.json, read as the report reads them), nothing written.

use std::path::{Path, PathBuf};

use serde_json::Value;

use super::error::CliError;
use crate::output::table;
use crate::output::terminal::say;
use crate::report::campaign::{Campaign, load};

/// One campaign folder's line in `ls`.
struct Listed {
    started_utc: String,
    folder: String,
    profile: String,
    runs: usize,
    valid: usize,
    outcome: String,
    note: String,
}

fn listed(folder: String, c: &Campaign) -> Listed {
    let m = &c.manifest;
    let text = |v: &Value| printable(v.as_str().unwrap_or(""));
    let outcome = match (m["outcome"].as_str(), m["reason_text"].as_str()) {
        (Some("running"), _) => "running or killed".to_string(),
        (Some(o), Some(r)) if o != "completed" => printable(&format!("{o}: {r}")),
        (Some(o), _) => printable(o),
        (None, _) => "?".into(),
    };
    Listed {
        started_utc: text(&m["start_utc"]),
        folder,
        profile: text(&m["profile"]),
        runs: c.runs.len(),
        valid: c.runs.iter().filter(|r| r["valid"] == true).count(),
        outcome,
        note: text(&m["note"]),
    }
}

/// `s` without control characters (a file edited to hold terminal escapes prints them as
/// `?`), on one line.
fn printable(s: &str) -> String {
    s.chars()
        .map(|c| match c {
            '\n' | '\t' => ' ',
            c if crate::output::terminal::hides_text(c) => '?',
            c => c,
        })
        .collect()
}

/// At most `n` characters of `s` on one line, `…` where it was cut.
fn clip(s: &str, n: usize) -> String {
    let one_line = printable(s);
    if one_line.chars().count() <= n {
        return one_line;
    }
    one_line.chars().take(n - 1).collect::<String>() + "…"
}

/// Every campaign folder directly in `dir` (default `runs/`), oldest first; folders that
/// are not campaigns are counted, links are not followed.
pub fn ls(dir: Option<&Path>) -> Result<(), CliError> {
    let dir = dir.map_or_else(|| PathBuf::from("runs"), Path::to_path_buf);
    let entries = std::fs::read_dir(&dir)
        .map_err(|e| CliError::Input(format!("{}: cannot list: {e}", dir.display())))?;
    let mut found = Vec::new();
    let (mut others, mut links, mut broken) = (0, 0, Vec::new());
    for e in entries.flatten() {
        let meta = std::fs::symlink_metadata(e.path());
        let name = printable(&e.file_name().to_string_lossy());
        if meta.as_ref().is_ok_and(|m| m.file_type().is_symlink()) {
            links += 1;
            continue;
        }
        if !meta.is_ok_and(|m| m.is_dir()) {
            others += 1;
            continue;
        }
        match load(&e.path()) {
            Ok(c) => found.push(listed(name, &c)),
            // a folder with a manifest that cannot be read is a damaged campaign: said
            Err(err) if std::fs::symlink_metadata(e.path().join("manifest.json")).is_ok() => {
                broken.push(format!("{name}: {}", printable(&err.to_string())));
            }
            Err(_) => others += 1,
        }
    }
    found.sort_by(|a, b| (&a.started_utc, &a.folder).cmp(&(&b.started_utc, &b.folder)));
    let mut tail = String::new();
    for b in &broken {
        tail += &format!("damaged: {}\n", clip(b, 160));
    }
    if links > 0 {
        tail += &format!("({links} links in {} not followed)\n", dir.display());
    }
    if found.is_empty() {
        say(&format!("no campaign folders in {}\n{tail}", dir.display()));
        return Ok(());
    }
    let mut out = format!(
        "{:<20}  {:<44}  {:<22}  {:>5}  {:>5}  {}\n",
        "started (UTC)", "folder", "profile", "runs", "valid", "outcome"
    );
    for l in &found {
        out += &format!(
            "{:<20}  {:<44}  {:<22}  {:>5}  {:>5}  {}\n",
            l.started_utc,
            clip(&l.folder, 44),
            clip(&l.profile, 22),
            l.runs,
            l.valid,
            clip(&l.outcome, 60)
        );
        if !l.note.is_empty() {
            out += &format!("{:<20}  note: {}\n", "", clip(&l.note, 100));
        }
    }
    out += &tail;
    if others > 0 {
        out += &format!(
            "({others} other entries in {} are not campaign folders)\n",
            dir.display()
        );
    }
    say(&out);
    Ok(())
}

/// A campaign's outcome, inputs and results table, and where its report is.
pub fn show(dir: &Path) -> Result<(), CliError> {
    let c = load(dir).map_err(CliError::input)?;
    let m = &c.manifest;
    let text = |v: &Value| match v {
        Value::Null => "-".to_string(),
        Value::String(s) => printable(s),
        other => printable(&other.to_string()),
    };
    let l = listed(dir.display().to_string(), &c);
    let mut out = format!(
        "campaign {} ({}): {}\n",
        dir.display(),
        text(&m["profile"]),
        text(&m["description"])
    );
    out += &format!("outcome   {}\n", l.outcome);
    out += &format!(
        "time      {} to {} (UTC), {} clock, {} jobs, bus {}\n",
        text(&m["start_utc"]),
        text(&m["end_utc"]),
        text(&m["clock"]),
        text(&m["jobs"]),
        text(&m["bus"])
    );
    let trajectories: Vec<String> = m["inputs"]
        .as_array()
        .map(|v| {
            v.iter()
                .filter(|i| i["role"] == "trajectory")
                .map(|i| text(&i["source"]))
                .collect()
        })
        .unwrap_or_default();
    let tables = if trajectories.is_empty() {
        String::new()
    } else {
        format!(", trajectories {}", trajectories.join(", "))
    };
    out += &format!(
        "inputs    profile {}, bench {}, plant {}{tables} (sha256 of all: {})\n",
        text(&m["profile_file"]),
        text(&m["bench_file"]),
        text(&m["plant_file"]),
        text(&m["config_sha256"])
    );
    out += &format!(
        "build     hivc-bench {} ({}), host {}, kernel {}\n",
        text(&m["version"]),
        text(&m["git_commit"]),
        text(&m["host"]),
        text(&m["kernel"])
    );
    if !l.note.is_empty() {
        out += &format!("note      {}\n", l.note);
    }
    out += &format!("runs      {} ({} valid)\n\n", l.runs, l.valid);
    let rows: Vec<table::Row> = c
        .runs
        .iter()
        .filter_map(|r| serde_json::from_value(r.clone()).ok())
        .collect();
    out += &table::results_table(&rows);
    out += &table::variation_table(&rows);
    for f in ["report.html", "report.md", "results.csv", "summary.json"] {
        if dir.join(f).is_file() {
            out += &format!("{:<13} {}\n", f, dir.join(f).display());
        }
    }
    say(&out);
    Ok(())
}
