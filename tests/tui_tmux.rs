//! The operator's screen end to end: the real binary in tmux on the in-process emulator.
//! Start the campaign, see the ratio table gain its first row, press `e`, see the safe stop,
//! find the manifest's reason `e-stop`. Needs tmux (`apt-get install tmux`).

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

/// `tmux` on the server of `session` alone: each session has its own server (`-L`), so a
/// test that kills its last session does not take down the server another test is
/// starting a session on ("server exited unexpectedly" in CI once).
fn tmux_on(session: &str) -> Command {
    let mut c = Command::new("tmux");
    c.args(["-L", session]);
    c
}

fn tmux(session: &str, args: &[&str]) -> String {
    let o = tmux_on(session)
        .args(args)
        .output()
        .expect("tmux must be installed (apt-get install tmux)");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn wait_for(session: &str, what: &str, pred: impl Fn(&str) -> bool, secs: u64) -> String {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        let screen = tmux(session, &["capture-pane", "-p", "-t", session]);
        if pred(&screen) {
            return screen;
        }
        if Instant::now() > end {
            let _ = tmux_on(session)
                .args(["kill-session", "-t", session])
                .status();
            panic!("timed out waiting for {what}; the screen was:\n{screen}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A detached tmux session `session` of `width`×`height` running the shell command `cmd`.
fn new_session(session: &str, width: u16, height: u16, cmd: &str) {
    let (w, h) = (width.to_string(), height.to_string());
    let st = tmux_on(session)
        .args(["new-session", "-d", "-s", session, "-x", &w, "-y", &h, cmd])
        .status()
        .expect("tmux");
    assert!(st.success(), "tmux new-session failed");
}

/// Starts `hivc-bench tui bench-profiles/smoke.toml` in a detached tmux session of
/// `width`×`height` (session and out folder named after `tag` and this process) and waits
/// for the start prompt; the session and the out folder.
fn start_tui(tag: &str, width: u16, height: u16) -> (String, PathBuf) {
    let session = format!("hivc-tui-{tag}-{}", std::process::id());
    let out = std::env::temp_dir().join(format!("hivc-tui-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let cmd = format!(
        "cd {} && {} tui bench-profiles/smoke.toml --out {}; sleep 30",
        env!("CARGO_MANIFEST_DIR"),
        env!("CARGO_BIN_EXE_hivc-bench"),
        out.display()
    );
    new_session(&session, width, height, &cmd);
    wait_for(
        &session,
        "the start prompt",
        |s| s.contains("Press space to start"),
        20,
    );
    (session, out)
}

/// A table cell like `61.0/6.0`: a digit, a slash, a digit.
fn has_ratio(line: &str) -> bool {
    let c: Vec<char> = line.chars().collect();
    c.windows(3)
        .any(|w| w[0].is_ascii_digit() && w[1] == '/' && (w[2].is_ascii_digit() || w[2] == '-'))
}

#[test]
fn operator_starts_sees_a_ratio_and_e_stops() {
    let (session, out) = start_tui("main", 100, 30);
    tmux(&session, &["send-keys", "-t", &session, "Space"]);
    // the first ratio appears when the sine's compound run (run 2) has finished
    let first = wait_for(
        &session,
        "the first ratio row",
        |s| {
            s.lines()
                .any(|l| l.trim_start_matches('│').starts_with("sine-2mm-1hz ") && has_ratio(l))
        },
        60,
    );
    println!("{first}");
    tmux(&session, &["send-keys", "-t", &session, "e"]);
    let stopped = wait_for(
        &session,
        "the e-stop banner and the end of the campaign",
        |s| s.contains("E-STOP") && s.contains("valves fail-safe"),
        30,
    );
    println!("{stopped}");
    // the end state as what it is, and only the keys that still act
    let ended_screen = wait_for(
        &session,
        "the e-stopped header",
        |s| s.contains("campaign e-stopped"),
        30,
    );
    let footer = ended_screen
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap();
    assert!(
        footer.contains("quit") && !footer.contains("skip") && !footer.contains("start"),
        "{ended_screen}"
    );
    assert!(!ended_screen.contains("ETA"), "{ended_screen}");
    tmux(&session, &["send-keys", "-t", &session, "q"]);
    // the terminal then gets what `run` prints: the table, the folder, the reason
    let last_words = wait_for(
        &session,
        "the terminal's last words",
        |s| s.contains("outputs: ") && s.contains("aborted: "),
        30,
    );
    assert!(last_words.contains("condition"), "{last_words}");
    assert!(
        last_words.contains("e-stop by the operator"),
        "{last_words}"
    );
    // and the folder what `run` writes, report included
    for f in ["report.md", "report.html", "results.csv", "summary.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let manifest = out.join("manifest.json");
    let end = Instant::now() + Duration::from_secs(20);
    // the manifest is written at the start (`running`) and again at the end
    let ended = || {
        std::fs::read_to_string(&manifest)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|m| m["outcome"] != "running")
    };
    while !ended() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = tmux_on(&session)
        .args(["kill-session", "-t", &session])
        .status();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).expect("manifest written"))
            .unwrap();
    assert_eq!(m["outcome"], "aborted");
    let reason = m["reason_text"].as_str().unwrap();
    assert!(reason.contains("e-stop by the operator"), "{reason}");
    assert_eq!(
        m["reason"]["trip"]["cause"],
        serde_json::json!({ "kind": "estop", "by": "operator" })
    );
    let runs = m["runs"].as_array().unwrap();
    assert!(runs.len() >= 3, "two runs finished before the e-stop");
    assert_eq!(runs[0]["outcome"], "completed");
    let last = runs.last().unwrap();
    assert_eq!(last["trip"]["cause"]["kind"], "estop");
    assert_eq!(last["trip"]["action"], "estop");
    let csv: PathBuf = out.join(last["csv"].as_str().unwrap());
    let text = std::fs::read_to_string(csv).unwrap();
    assert!(
        text.lines().last().unwrap().contains(",done,"),
        "the log runs to the safe state"
    );
}

/// Closing the operator's window (tmux kill-session: SIGHUP and a hung-up terminal) stops
/// the campaign safely, writes the manifest with the reason and ends the process. It used
/// to spin inside the terminal library for ever.
#[test]
fn closing_the_window_stops_the_campaign_and_ends_the_process() {
    let (session, out) = start_tui("hup", 100, 30);
    tmux(&session, &["send-keys", "-t", &session, "Space"]);
    wait_for(
        &session,
        "the disturbance",
        |s| s.contains("Disturbance"),
        30,
    );
    let _ = tmux_on(&session)
        .args(["kill-session", "-t", &session])
        .status();
    let manifest = out.join("manifest.json");
    let end = Instant::now() + Duration::from_secs(20);
    let alive = || {
        Command::new("pgrep")
            .args([
                "-f",
                "--",
                &format!("tui bench-profiles/smoke.toml --out {}", out.display()),
            ])
            .output()
            .is_ok_and(|o| !o.stdout.is_empty())
    };
    while alive() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(!alive(), "the process ended after its window was closed");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    assert_eq!(m["outcome"], "aborted");
    assert!(
        m["reason_text"]
            .as_str()
            .unwrap()
            .contains("stop requested by SIGHUP"),
        "{}",
        m["reason_text"]
    );
}

/// The operator's default, a real-time campaign on the in-process emulator, runs every run to
/// the end (issue #13: it used to abort on overruns or stop making progress after run 1), and
/// the header shows the campaign's bench time and ETA while it runs.
#[test]
fn the_real_time_campaign_completes_every_run() {
    let (session, out) = start_tui("all", 140, 40);
    tmux(&session, &["send-keys", "-t", &session, "Space"]);
    wait_for(&session, "the ETA", |s| s.contains("ETA "), 30);
    // smoke.toml: four runs, 11.9 s of bench time in real time
    let screen = wait_for(
        &session,
        "the campaign's end",
        |s| s.contains("campaign completed"),
        90,
    );
    assert!(!screen.contains("ETA"), "no ETA once it is over: {screen}");
    tmux(&session, &["send-keys", "-t", &session, "q"]);
    let last_words = wait_for(
        &session,
        "the terminal's last words",
        |s| s.contains("completed: every run (4)"),
        30,
    );
    assert!(last_words.contains("outputs: "), "{last_words}");
    for f in [
        "report.md",
        "report.html",
        "results.csv",
        "frequency_response.csv",
        "plots/bode.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let manifest = out.join("manifest.json");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    let _ = tmux_on(&session)
        .args(["kill-session", "-t", &session])
        .status();
    assert_eq!(m["outcome"], "completed", "{screen}");
    assert_eq!(m["runs"].as_array().unwrap().len(), 4);
    for r in m["runs"].as_array().unwrap() {
        assert_eq!(r["outcome"], "completed", "{r}");
        let csv = out.join(r["csv"].as_str().unwrap());
        assert!(
            std::fs::metadata(&csv).unwrap().len() > 1000,
            "{}",
            csv.display()
        );
    }
}

/// `tui --replay DIR` plays a past campaign on the screen: every run in turn, the ratio table
/// filled with the results summary.json recorded, the end said as the manifest says it;
/// `q` quits with 0 and the folder is left as it was (nothing written). A profile beside
/// `--replay` is refused.
#[test]
fn a_past_campaign_replays_on_the_screen_with_its_recorded_results() {
    let out = std::env::temp_dir().join(format!("hivc-tui-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let bin = env!("CARGO_BIN_EXE_hivc-bench");
    let root = env!("CARGO_MANIFEST_DIR");
    let o = Command::new(bin)
        .current_dir(root)
        .args([
            "run",
            "bench-profiles/smoke.toml",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let listing = |d: &PathBuf| -> Vec<(String, u64, std::time::SystemTime)> {
        let mut v: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| {
                let m = e.metadata().unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    m.len(),
                    m.modified().unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let before = listing(&out);
    // the recorded ratio of the compound step run, as the screen rounds it
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let want = summary["runs"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|r| r["mean_enhancement_pct"].as_f64())
        .map(|v| (format!("{v:.1}/"), format!(" {}/", v.round() as i64)))
        .collect::<Vec<_>>();
    assert!(!want.is_empty());
    let session = format!("hivc-tui-replay-{}", std::process::id());
    let cmd = format!(
        "{bin} tui --replay {} --speed 50; echo EXIT $?; sleep 30",
        out.display()
    );
    new_session(&session, 140, 40, &cmd);
    let playing = wait_for(&session, "a replayed run", |s| s.contains("replay ×50"), 20);
    assert!(playing.contains("run "), "{playing}");
    let end = wait_for(
        &session,
        "the replay's end",
        |s| s.contains("REPLAY ended"),
        60,
    );
    assert!(end.contains("the campaign completed"), "{end}");
    // the cells as the screen writes them (one decimal, or whole numbers when narrow)
    for (wide, narrow) in &want {
        assert!(
            end.contains(wide.as_str()) || end.contains(narrow.as_str()),
            "{wide} missing from:\n{end}"
        );
    }
    tmux(&session, &["send-keys", "-t", &session, "q"]);
    let exit = wait_for(&session, "the exit", |s| s.contains("EXIT "), 10);
    assert!(exit.contains("EXIT 0"), "{exit}");
    let _ = tmux_on(&session)
        .args(["kill-session", "-t", &session])
        .status();
    assert_eq!(listing(&out), before, "a replay writes nothing");
    // the ratios shown are the recorded ones: a summary edited to say 12.34 / 43.21 for a
    // run shows that, not a ratio computed again from its |e|
    let mut edited = summary.clone();
    let k = edited["runs"]
        .as_array()
        .unwrap()
        .iter()
        .position(|r| r["mean_enhancement_pct"].is_f64())
        .unwrap();
    edited["runs"][k]["mean_enhancement_pct"] = 12.34.into();
    edited["runs"][k]["peak_enhancement_pct"] = 43.21.into();
    std::fs::write(out.join("summary.json"), edited.to_string()).unwrap();
    let session2 = format!("{session}-edited");
    let cmd = format!("{bin} tui --replay {} --speed 50; sleep 30", out.display());
    new_session(&session2, 140, 40, &cmd);
    let end = wait_for(
        &session2,
        "the edited replay's end",
        |s| s.contains("REPLAY ended"),
        60,
    );
    assert!(end.contains("12.3/43.2") || end.contains(" 12/43"), "{end}");
    let _ = tmux_on(&session2)
        .args(["kill-session", "-t", &session2])
        .status();
    let o = Command::new(bin)
        .current_dir(root)
        .args([
            "tui",
            "bench-profiles/smoke.toml",
            "--replay",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not both"));
    let o = Command::new(bin)
        .args([
            "tui",
            "--replay",
            out.to_str().unwrap(),
            "--out",
            "elsewhere",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("takes only --speed, not --out"));
    let o = Command::new(bin).args(["tui"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("a profile is needed"));
    let _ = std::fs::remove_dir_all(&out);
}
