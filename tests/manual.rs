//! `completions` and `man`: bash runs the completion script (the completion it offers is
//! bash's own doing), and the manual pages list every command and every option `--help`
//! lists, rendered by man(1) where it is installed.

use crate::common::*;

/// What bash completes for the words `line` (the last one being completed).
fn bash_completes(line: &[&str]) -> Vec<String> {
    let script = hivc(&["completions", "bash"]);
    assert!(script.status.success());
    let path = tmp("completion.bash");
    std::fs::write(&path, &script.stdout).unwrap();
    let words = line.join(" ");
    let cword = line.len() - 1;
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!(
            "source {}; COMP_WORDS=({words}); COMP_CWORD={cword}; COMP_LINE='{words}'; COMP_POINT=${{#COMP_LINE}}; \
             _hivc__bench hivc-bench '{}' '{}'; printf '%s\\n' \"${{COMPREPLY[@]}}\"",
            path.display(),
            line[cword],
            line[cword.saturating_sub(1)]
        ))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(str::to_string)
        .filter(|l| !l.is_empty())
        .collect()
}

#[test]
fn bash_completes_commands_and_their_flags() {
    let commands = bash_completes(&["hivc-bench", "re"]);
    assert_eq!(commands, ["report", "replay"], "{commands:?}");
    let flags = bash_completes(&["hivc-bench", "run", "--cs"]);
    assert_eq!(flags, ["--csv"], "{flags:?}");
    let values = bash_completes(&["hivc-bench", "completions", "z"]);
    assert_eq!(values, ["zsh"], "{values:?}");
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let o = hivc(&["completions", shell]);
        assert!(o.status.success() && o.stdout.len() > 1000, "{shell}");
    }
    let o = hivc(&["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn the_manual_has_a_page_per_command_with_every_option() {
    let dir = tmp("man-pages");
    let _ = std::fs::remove_dir_all(&dir);
    let o = hivc(&["man", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let main = std::fs::read_to_string(dir.join("hivc-bench.1")).unwrap();
    assert!(
        main.starts_with(".ie") && main.contains(".TH hivc-bench 1"),
        "{main}"
    );
    // the commands `--help` lists, each with its page, each page with the command's options
    let help = String::from_utf8_lossy(&hivc(&["--help"]).stdout).to_string();
    let commands: Vec<&str> = help
        .split("Commands:")
        .nth(1)
        .unwrap()
        .split("Options:")
        .next()
        .unwrap()
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.len() >= 15, "{commands:?}");
    for c in &commands {
        let page = std::fs::read_to_string(dir.join(format!("hivc-bench-{c}.1")))
            .unwrap_or_else(|e| panic!("{c}: {e}"));
        assert!(
            main.contains(&c.replace('-', "\\-")),
            "{c} not in the main page"
        );
        let sub_help = String::from_utf8_lossy(&hivc(&[c, "--help"]).stdout).to_string();
        for flag in sub_help
            .split_whitespace()
            .filter(|w| w.starts_with("--") && w.len() > 3)
            .map(|w| w.trim_end_matches([',', '.', ')']))
            .filter(|w| {
                w.chars()
                    .skip(2)
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '-')
            })
        {
            assert!(
                page.contains(&flag.replace('-', "\\-")),
                "{c}: {flag} not in its page"
            );
        }
    }
    // a command's commands have pages too, with their options
    let read = std::fs::read_to_string(dir.join("hivc-bench-sdo-read.1")).unwrap();
    assert!(
        read.contains("\\-\\-sdo\\-timeout\\-ms") && read.contains("hivc\\-bench sdo read"),
        "{read}"
    );
    // man(1) renders a page, where it is installed
    if let Ok(o) = std::process::Command::new("man")
        .arg("-l")
        .arg(dir.join("hivc-bench-run.1"))
        .env("MANWIDTH", "80")
        .output()
    {
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success() && text.contains("SYNOPSIS"), "{text}");
        assert!(
            text.contains("--lockstep") || text.contains("‐‐lockstep"),
            "{text}"
        );
    }
    // without --out the main page on stdout
    let o = hivc(&["man"]);
    assert!(o.status.success());
    assert_eq!(String::from_utf8_lossy(&o.stdout), main);
    // --out on a file: said as such, the file kept
    let file = dir.join("hivc-bench.1");
    let o = hivc(&["man", "--out", file.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("is a file, not a folder"), "{err}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), main);
}

/// The screen's help says what the screen does: real time by default, one run at a time
/// (no --jobs offered, and refused when given, before anything is made).
#[test]
fn tui_help_says_the_screens_defaults() {
    let help = String::from_utf8_lossy(&hivc(&["tui", "--help"]).stdout).to_string();
    assert!(
        help.contains("the screen's default is real-time pacing"),
        "{help}"
    );
    assert!(!help.contains("--jobs"), "{help}");
    assert!(
        !help.contains("the default on the in-process emulator"),
        "{help}"
    );
    let out = tmp("tui-jobs");
    let _ = std::fs::remove_dir_all(&out);
    let o = hivc(&[
        "tui",
        repo("bench-profiles/smoke.toml").to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--jobs is for `run`"));
    assert!(!out.exists(), "nothing made");
}
