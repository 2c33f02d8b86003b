//! `completions SHELL` and `man`: made from the same clap definition the command line is
//! parsed with, so that neither can drift from the flags.

use std::path::Path;

use clap::CommandFactory;

use super::args::Cli;
use super::error::CliError;

/// The completion script for `shell` on stdout.
pub fn completions(shell: clap_complete::Shell) -> Result<(), CliError> {
    let mut cmd = Cli::command();
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut cmd, "hivc-bench", &mut script);
    let mut text = String::from_utf8_lossy(&script).into_owned();
    if shell == clap_complete::Shell::Bash {
        text = bash_hyphen_fix(&text);
    }
    crate::output::terminal::say(&text);
    Ok(())
}

/// clap_complete's bash script never completes a command's options when the program's name
/// has a hyphen (clap-rs/clap#6421, open): its loop names the state `hivc__bench__subcmd__run`
/// and its case arms `hivc__subcmd__bench__subcmd__run`. The arms are spelt as the loop
/// spells them (a test has bash complete `run --cs`).
fn bash_hyphen_fix(script: &str) -> String {
    script.replace("hivc__subcmd__bench", "hivc__bench")
}

/// Every manual page: `hivc-bench.1` first, then `hivc-bench-<command>.1` per command.
pub fn pages() -> Result<Vec<(String, Vec<u8>)>, CliError> {
    let cmd = Cli::command();
    let render = |c: clap::Command| -> Result<Vec<u8>, CliError> {
        let mut page = Vec::new();
        clap_mangen::Man::new(c)
            .render(&mut page)
            .map_err(|e| CliError::Input(format!("cannot render a manual page: {e}")))?;
        Ok(page)
    };
    let mut out = vec![("hivc-bench.1".to_string(), render(cmd.clone())?)];
    // every command and every command of a command (`sdo read`) gets its page
    let mut stack: Vec<(Vec<String>, clap::Command)> = cmd
        .get_subcommands()
        .map(|s| (vec![s.get_name().to_string()], s.clone()))
        .collect();
    while let Some((path, sub)) = stack.pop() {
        if path.last().is_some_and(|n| n == "help") {
            continue;
        }
        for inner in sub.get_subcommands() {
            let mut p = path.clone();
            p.push(inner.get_name().to_string());
            stack.push((p, inner.clone()));
        }
        let name = format!("hivc-bench-{}", path.join("-"));
        // the page's title is the command as typed, its synopsis `hivc-bench <command> …`
        let page = sub
            .display_name(name.clone())
            .bin_name(format!("hivc-bench {}", path.join(" ")));
        out.push((format!("{name}.1"), render(page)?));
    }
    out[1..].sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

/// The main page on stdout, or every page into `out` (made if absent).
pub fn man(out: Option<&Path>) -> Result<(), CliError> {
    let pages = pages()?;
    let Some(dir) = out else {
        crate::output::terminal::say(&String::from_utf8_lossy(&pages[0].1));
        return Ok(());
    };
    if std::fs::symlink_metadata(dir).is_ok_and(|m| !m.is_dir()) {
        return Err(CliError::Input(format!(
            "--out {}: is a file, not a folder; give a folder for the pages",
            dir.display()
        )));
    }
    bench_config::fsio::create_dirs(dir)
        .map_err(|e| CliError::Input(format!("cannot make {}: {e}", dir.display())))?;
    for (name, page) in &pages {
        bench_config::fsio::write_atomic(&dir.join(name), page).map_err(|e| {
            CliError::Input(format!("cannot write {}: {e}", dir.join(name).display()))
        })?;
    }
    crate::output::terminal::say(&format!(
        "wrote {} manual pages into {} (`man -l {}`; or copy them to /usr/local/share/man/man1/)\n",
        pages.len(),
        dir.display(),
        dir.join("hivc-bench.1").display()
    ));
    Ok(())
}
