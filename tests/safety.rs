//! Safety end to end on the in-process emulator (lock-step): the watchdogs, every fault kind
//! vcan-sim can inject, signals, panics, unwritable and full disks. Each checks the reaction,
//! the reason in the manifest and that the log is complete to the safe state. The limit
//! detectors have their own table-driven test (`limits.rs`).

use crate::common::*;

const SINE: &str = r#"disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 3 }
mode = "none""#;

fn fault_profile(fault: &str) -> String {
    format!("name = \"fault\"\n[[runs]]\n{SINE}\nfaults = [{fault}]\n")
}

/// Runs a profile expected to abort; returns (manifest run entry, summary run entry, CSV).
fn aborted(name: &str, profile: &str) -> (serde_json::Value, serde_json::Value, Csv) {
    let (o, out) = run_profile(name, profile, &[]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{name}: aborted runs exit 1\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["outcome"], "aborted", "{name}");
    let s = json(&out.join("summary.json"));
    let run = m["runs"][0].clone();
    let csv = Csv::read(&out.join(run["csv"].as_str().unwrap()));
    assert_eq!(
        csv.get(csv.rows.last().unwrap(), "phase"),
        "done",
        "{name}: the log runs to the safe state"
    );
    assert_eq!(
        s["runs"][0]["valid"], false,
        "{name}: an aborted run is not scored"
    );
    (run, s["runs"][0].clone(), csv)
}

/// From `from` on, both valve commands are 0 V.
fn safe_from(csv: &Csv, from: u64) {
    for r in csv
        .rows
        .iter()
        .filter(|r| csv.get(r, "cycle").parse::<u64>().unwrap() >= from)
    {
        assert_eq!(
            (csv.get(r, "u_t_v"), csv.get(r, "u_d_v")),
            ("0.0000000", "0.0000000"),
            "{r:?}"
        );
    }
}

#[test]
fn each_injected_fault_ends_in_its_safe_state_with_its_reason() {
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            "dropout",
            r#"{ kind = "dropout", device = "force", at_s = 1.5 }"#,
            "watchdog: force TPDO missing",
            "estop",
        ),
        (
            "stuck",
            r#"{ kind = "stuck", device = "force", at_s = 1.5 }"#,
            "watchdog: force sensor stuck",
            "estop",
        ),
        (
            "late",
            r#"{ kind = "late_tpdo", device = "position_t", at_s = 1.5, value = 3 }"#,
            "watchdog: position_t TPDO missing",
            "estop",
        ),
        (
            "dlc",
            r#"{ kind = "wrong_dlc", device = "valve_d", at_s = 1.5 }"#,
            "watchdog: valve_d TPDO missing",
            "estop",
        ),
        (
            "valve",
            r#"{ kind = "valve_fault", device = "valve_t", at_s = 1.5 }"#,
            "EMCY error from valve_t: 0x5000 device hardware",
            "estop",
        ),
        (
            "supply",
            r#"{ kind = "supply_loss", at_s = 1.5, value = 2e6 }"#,
            "EMCY error from supply: 0x3100 voltage",
            "estop",
        ),
        (
            "pump-off",
            r#"{ kind = "supply_loss", at_s = 1.5, value = 0 }"#,
            "EMCY error from supply: 0x3100 voltage",
            "estop",
        ),
        (
            "sag",
            r#"{ kind = "supply_sag", at_s = 1.5, value = 5e6 }"#,
            "limit supply_pressure_min_pa",
            "stop",
        ),
        (
            "heartbeat",
            r#"{ kind = "heartbeat_loss", device = "position_d", at_s = 1.5 }"#,
            "watchdog: position_d heartbeat timeout",
            "estop",
        ),
        (
            "force-invalid",
            r#"{ kind = "sensor_invalid", device = "force", at_s = 1.5 }"#,
            "force: value not valid (CiA 404 status 0x01)",
            "estop",
        ),
        (
            "supply-invalid",
            r#"{ kind = "sensor_invalid", device = "supply", at_s = 1.5 }"#,
            "supply: value not valid (CiA 404 status 0x01)",
            "stop",
        ),
        (
            "busoff",
            r#"{ kind = "bus_off", at_s = 1.5, value = 1 }"#,
            "bus-off on bus 1",
            "estop",
        ),
        (
            "reboot",
            r#"{ kind = "reboot", device = "position_t", at_s = 1.5 }"#,
            "position_t rebooted mid-run (boot-up message)",
            "estop",
        ),
    ];
    let mut report = Vec::new();
    for (name, fault, reason, action) in cases {
        let (run, summary, csv) = aborted(name, &fault_profile(fault));
        let r = run["reason"].as_str().unwrap();
        assert!(r.contains(reason), "{name}: reason {r}");
        // the profile asked for it: said as the injection, not as a wiring fault
        assert!(!r.contains("check the bus wiring"), "{name}: reason {r}");
        if run["trip"]["cause"]["kind"] != "limit" {
            assert!(
                r.contains("injected by the profile (faults[#1] "),
                "{name}: reason {r}"
            );
        }
        assert_eq!(run["trip"]["action"], *action, "{name}");
        let trip = run["trip"]["cycle"].as_u64().unwrap();
        assert!(trip >= 1500, "{name}: no trip before the fault ({trip})");
        let to_safe = summary["loop"]["cycles_detection_to_safe_command"]
            .as_u64()
            .unwrap();
        let to_stop = summary["loop"]["cycles_detection_to_nmt_stop"]
            .as_u64()
            .unwrap();
        // estop: safe commands in the cycle of the detection; stop: after the 0.2 s taper
        let bound = if *action == "estop" { 0 } else { 200 };
        assert!(
            to_safe <= bound,
            "{name}: {to_safe} cycles to safe commands"
        );
        safe_from(&csv, trip + bound);
        report.push(format!(
            "{name}: {r}; safe commands after {to_safe} cycles, NMT stop after {to_stop}"
        ));
        match *name {
            "late" => assert!(
                summary["loop"]["late_frames"]["position_t"]
                    .as_u64()
                    .unwrap()
                    > 0,
                "late frames counted"
            ),
            "dlc" => assert!(
                summary["loop"]["rejected_frames"]["wrong_dlc"]
                    .as_u64()
                    .unwrap()
                    >= 5,
                "wrong DLC counted"
            ),
            _ => {}
        }
    }
    println!("{}", report.join("\n"));
}

#[test]
fn survivable_faults_are_counted_and_the_run_completes() {
    for (name, fault, check) in [
        (
            "flood",
            r#"{ kind = "unknown_flood", at_s = 0.5, duration_s = 2.0, value = 30 }"#,
            "unknown_id",
        ),
        (
            "noise",
            r#"{ kind = "noise_burst", at_s = 1.5, duration_s = 0.3, value = 20 }"#,
            "",
        ),
    ] {
        let (o, out) = run_profile(name, &fault_profile(fault), &[]);
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let s = json(&out.join("summary.json"));
        let r = &s["runs"][0];
        assert_eq!(r["outcome"], "completed", "{name}");
        if !check.is_empty() {
            // 30 frames on each SYNC of the 2 s window (2000 or 2001 SYNCs, by float rounding)
            let n = r["loop"]["rejected_frames"][check].as_u64().unwrap();
            assert!(
                n == 30 * 2000 || n == 30 * 2001,
                "{name}: every flood frame counted: {n}"
            );
        }
    }
}

#[test]
fn fault_runs_are_deterministic() {
    let p = fault_profile(r#"{ kind = "noise_burst", at_s = 1.0, duration_s = 0.5, value = 10 }"#);
    let (a, da) = run_profile("det-a", &p, &[]);
    let (b, db) = run_profile("det-b", &p, &[]);
    assert!(a.status.success() && b.status.success());
    assert_eq!(
        std::fs::read(&csvs(&da)[0]).unwrap(),
        std::fs::read(&csvs(&db)[0]).unwrap()
    );
}

/// Starts a long lock-step campaign, sends `signal` once its first run is done.
fn signalled(name: &str, signal: i32) -> (std::process::ExitStatus, std::path::PathBuf) {
    let out = tmp(name);
    let _ = std::fs::remove_dir_all(&out);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "run",
            "bench-profiles/paper-table2.toml",
            "--lockstep",
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let summary = out.join("summary.json");
    let end = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while !summary.exists() && std::time::Instant::now() < end {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(30));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, signal) };
    (child.wait().unwrap(), out)
}

/// SIGINT, SIGTERM, SIGHUP (a closed terminal), SIGQUIT, SIGUSR1 and SIGUSR2 stop the run in
/// progress safely; the finished runs keep their results, the stopped one has no ratio.
#[test]
fn every_stop_signal_stops_the_run_safely_and_loses_nothing() {
    for (name, sig) in [
        ("SIGINT", libc::SIGINT),
        ("SIGTERM", libc::SIGTERM),
        ("SIGHUP", libc::SIGHUP),
        ("SIGQUIT", libc::SIGQUIT),
        ("SIGUSR1", libc::SIGUSR1),
        ("SIGUSR2", libc::SIGUSR2),
    ] {
        let (st, out) = signalled(&format!("sig-{name}"), sig);
        assert_eq!(st.code(), Some(1), "{name}");
        let m = json(&out.join("manifest.json"));
        assert_eq!(m["outcome"], "aborted", "{name}");
        let text = m["reason_text"].as_str().unwrap();
        assert!(
            text.contains(&format!("stop requested by {name}")),
            "{name}: {text}"
        );
        let runs = m["runs"].as_array().unwrap();
        let last = runs.last().unwrap();
        if m["reason"]["kind"] == "stopped_between_runs" {
            // the signal came between two runs: the next one never started. With two jobs
            // the runs before it are all listed (next = listed + 1), or the other job's run in
            // flight was listed as it stopped (next = listed); seen both ways
            let next = m["reason"]["next_index"].as_u64().unwrap();
            let listed = runs.len() as u64;
            assert!(
                next == listed || next == listed + 1,
                "{name}: next {next}, {listed} listed"
            );
            assert!(
                runs.iter().all(|r| r["index"].as_u64().unwrap() <= next),
                "{name}: no run after the one that never started"
            );
        } else {
            assert_eq!(last["trip"]["action"], "stop", "{name}");
        }
        let csv = Csv::read(&out.join(last["csv"].as_str().unwrap()));
        assert_eq!(csv.get(csv.rows.last().unwrap(), "phase"), "done");
        let s = json(&out.join("summary.json"));
        let entries = s["runs"].as_array().unwrap();
        assert_eq!(
            entries.len(),
            runs.len(),
            "{name}: every run in the summary"
        );
        assert_eq!(entries[0]["valid"], true, "{name}: finished runs are kept");
        let stopped = entries.last().unwrap();
        if m["reason"]["kind"] != "stopped_between_runs" {
            assert_eq!(stopped["valid"], false);
            assert!(
                stopped["mean_enhancement_pct"].is_null()
                    && stopped["peak_enhancement_pct"].is_null()
            );
        }
        for f in csvs(&out) {
            Csv::read(&f);
        }
    }
}

/// SIGKILL cannot be caught: the manifest stays `running` (and is reported stale later), but
/// every CSV line that reached the disk is whole.
#[test]
fn sigkill_leaves_whole_csv_lines_and_a_stale_manifest() {
    let (st, out) = signalled("sigkill", libc::SIGKILL);
    assert_eq!(st.code(), None);
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["outcome"], "running");
    for f in csvs(&out) {
        let c = Csv::read_killed(&f);
        assert!(!c.header.is_empty(), "{}: the header is there", f.display());
    }
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("(stale: it says running under pid") && err.contains("which is gone"),
        "{err}"
    );
}

#[test]
fn an_unwritable_out_is_refused_before_anything_moves() {
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        "/proc/hivc-cannot-write-here",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    // root may write anywhere as access(2) sees it, but /proc has no free blocks
    assert!(
        err.contains("cannot create --out /proc/hivc-cannot-write-here")
            || err.contains("/proc/hivc-cannot-write-here is not writable")
            || err.contains("but /proc/hivc-cannot-write-here has only 0 kB free"),
        "{err}"
    );
    let c = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--out",
        "/proc/hivc-cannot-write-here",
    ]);
    assert_eq!(
        String::from_utf8_lossy(&c.stderr),
        err,
        "check says what run says"
    );
}

/// A panic in the loop: the loop commands both valves disabled with a SYNC so that they act
/// on it; the emulator reports them disabled; the log is whole up to the panic.
#[test]
fn a_panic_in_the_loop_thread_commands_safe_and_keeps_the_log() {
    let (o, out) = run_profile(
        "panic",
        &fault_profile(r#"{ kind = "controller_panic", at_s = 1.5 }"#),
        &[],
    );
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("injected controller panic at cycle 1500"),
        "{err}"
    );
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["outcome"], "aborted");
    assert_eq!(m["reason"]["kind"], "loop_panicked");
    assert!(
        m["reason_text"]
            .as_str()
            .unwrap()
            .contains("the valves were commanded safe")
    );
    let p = &m["runs"][0]["panicked"];
    assert_eq!(p["cycle"], 1500);
    assert_eq!(
        p["valves_after"],
        serde_json::json!(["DISABLED", "DISABLED"]),
        "{p}"
    );
    let csv = Csv::read(&csvs(&out)[0]);
    assert_eq!(
        csv.get(csv.rows.last().unwrap(), "cycle"),
        "1499",
        "the log is complete up to the panic"
    );
    let s = json(&out.join("summary.json"));
    assert_eq!(s["runs"][0]["invalid"]["kind"], "panicked");
}

/// On the in-process emulator an overrun cannot hurt anything (the plant advances exactly one
/// period per cycle, whatever the wall clock did): a burst is counted and indicated with what
/// was measured, and the run completes. On a hardware bus the same burst stops the run (the
/// supervisor's unit test, and the VM's SocketCAN scenario).
#[test]
fn on_the_emulator_a_burst_of_overruns_is_indicated_not_a_stop() {
    // real time, each cycle stalled 1.5 ms from 0.5 s on: 20 overruns within 1000 cycles
    let p = fault_profile(r#"{ kind = "controller_stall", at_s = 0.5, value = 1500 }"#);
    let (o, out) = run_profile("overrun", &p, &["--realtime"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m = json(&out.join("manifest.json"));
    let ind = m["runs"][0]["indications"]
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["cause"]["kind"] == "overrun_burst")
        .cloned()
        .expect("the burst is indicated");
    assert_eq!(ind["cause"]["overruns"], 20);
    assert!(ind["cause"]["window_cycles"].as_u64().unwrap() <= 1000);
    assert_eq!(ind["action"], "indicate");
    let s = json(&out.join("summary.json"));
    assert!(s["runs"][0]["loop"]["overruns"].as_u64().unwrap() >= 20);
}

/// A disk too small for the campaign's CSVs, or for the 1 MiB set aside for the final
/// manifest, is refused before the start; a disk that fills during the campaign stops the run
/// with the writer's reason and still gets its final manifest. Needs root for a small tmpfs
/// (CI has it); without it the test says so.
#[test]
fn a_full_disk_is_found_before_the_start_or_stops_the_run() {
    let mnt = tmp("tmpfs");
    std::fs::create_dir_all(&mnt).unwrap();
    let mount = |size: &str| {
        std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&mnt)
            .status()
            .is_ok_and(|s| s.success())
    };
    let umount = || std::process::Command::new("umount").arg(&mnt).status();
    if !mount("700k") {
        println!("NOT RUN: cannot mount a tmpfs here (needs root)");
        return;
    }
    let out = mnt.join("out");
    let short = "name = \"short\"\n[defaults]\nsettle_s = 0.0\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.05, hold_s = 0.05 }\nmode = \"none\"\n";
    let prof = tmp("short.toml");
    std::fs::write(&prof, short).unwrap();
    let refused = |p: &str| {
        let o = hivc(&["run", p, "--out", out.to_str().unwrap()]);
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (code, err) = refused(prof.to_str().unwrap());
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("the 1 MiB reserve for the final manifest"),
        "no room for the reserve: {err}"
    );
    // check says the same, with the same arithmetic
    let o = hivc(&[
        "check",
        prof.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&o.stderr), err);
    assert!(!out.exists(), "nothing is left behind");
    let _ = umount();
    assert!(mount("2m"));
    let (code, err) = refused("bench-profiles/smoke.toml");
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("the campaign needs about"), "{err}");
    assert!(!out.exists(), "nothing is left behind");
    let _ = umount();
    // room for the start; the disk is filled from outside while the run records
    assert!(mount("24m"));
    let long = "name = \"long\"\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 40 }\nmode = \"none\"\n";
    std::fs::write(&prof, long).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "run",
            prof.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    while !out.join("manifest.json").exists() {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let _ = std::fs::write(mnt.join("filler"), vec![0u8; 24 << 20]);
    let st = child.wait().unwrap();
    let m = std::fs::read_to_string(out.join("manifest.json"));
    let csv = csvs(&out).first().map(|p| Csv::read(p).rows.len());
    let _ = umount();
    assert_eq!(st.code(), Some(1));
    let m: serde_json::Value =
        serde_json::from_str(&m.expect("manifest written on a full disk")).unwrap();
    assert_eq!(m["outcome"], "aborted");
    let reason = m["reason_text"].as_str().unwrap();
    assert!(reason.contains("the log writer failed"), "{reason}");
    assert!(reason.contains("No space left on device"), "{reason}");
    assert!(csv.is_some(), "the CSV so far is whole");
}

/// An injected failure is said as the injection everywhere (the terminal, the manifest's
/// reason), never as a wiring fault to go and find; a real one keeps the remedy.
#[test]
fn an_injected_dropout_is_said_as_injected_not_as_wiring() {
    let fault = r#"{ kind = "dropout", device = "force", at_s = 1.5 }"#;
    let (o, out) = run_profile("injected-words", &fault_profile(fault), &[]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    let m = json(&out.join("manifest.json"));
    let text = m["reason_text"].as_str().unwrap();
    for said in [err.as_ref(), text] {
        assert!(
            said.contains(
                "injected by the profile (faults[#1] dropout of force at 1.5 s), as asked"
            ),
            "{said}"
        );
        assert!(!said.contains("check the bus wiring"), "{said}");
    }
    assert_eq!(
        m["reason"]["injected"],
        m["runs"][0]["reason"]
            .as_str()
            .map(|r| r.split("; ").last().unwrap())
            .unwrap()
    );
}
