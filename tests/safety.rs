//! Safety end to end on the in-process emulator (lock-step): limits with their actions, the
//! watchdogs, every fault kind vcan-sim can inject, signals, unwritable outputs. Each checks
//! the reaction, the reason in the manifest and that the log is complete to the safe state.

mod common;
use common::*;

const SINE: &str = r#"disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 3 }
mode = "none""#;

fn fault_profile(fault: &str) -> String {
    format!("name = \"fault\"\n[[runs]]\n{SINE}\nfaults = [{fault}]\n")
}

/// Runs a profile expected to abort; returns (manifest run entry, summary run entry, rows).
fn aborted(name: &str, profile: &str) -> (serde_json::Value, serde_json::Value, Vec<Vec<String>>) {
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
    let rows = rows(&out.join(run["csv"].as_str().unwrap()));
    let last = rows.last().unwrap();
    assert_eq!(
        last[COL_PHASE], "done",
        "{name}: the log runs to the safe state"
    );
    (run, s["runs"][0].clone(), rows)
}

/// After the trip cycle, both valve commands go to 0 V within `within` cycles and stay.
fn safe_after(rows: &[Vec<String>], trip: u64, within: u64) {
    for r in rows
        .iter()
        .filter(|r| r[COL_CYCLE].parse::<u64>().unwrap() > trip + within)
    {
        assert_eq!(
            (r[COL_U_T].as_str(), r[COL_U_D].as_str()),
            ("0.0", "0.0"),
            "{r:?}"
        );
    }
}

#[test]
fn a_force_limit_stops_with_a_taper_and_logs_the_detector() {
    let p = format!(
        "name = \"lim\"\n[limits]\nforce_abs_n = {{ max = 150.0, action = \"stop\" }}\n[[runs]]\n{SINE}\n"
    );
    let (run, _, rows) = aborted("limit", &p);
    let trip = &run["trip"];
    assert_eq!(trip["source"], "force_abs_n");
    assert_eq!(trip["action"], "stop");
    assert!(trip["value"].as_f64().unwrap() > 150.0);
    let c = trip["cycle"].as_u64().unwrap();
    let row = rows.iter().find(|r| r[COL_CYCLE] == c.to_string()).unwrap();
    assert_eq!(
        row[COL_LIMIT], "0",
        "the CSV marks detector 0 (force_abs_n) at the trip cycle"
    );
    assert!(
        rows.iter()
            .any(|r| r[COL_PHASE] == "taper" && r[COL_CYCLE].parse::<u64>().unwrap() > c),
        "stop tapers"
    );
    safe_after(&rows, c, 200 + 4);
}

#[test]
fn a_hold_limit_freezes_the_profile_and_the_run_goes_on() {
    let bench = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/bench-profiles/bench.toml"
    ))
    .unwrap()
    .replace(
        "force_error_abs_n = { max = 3000.0, action = \"stop\" }",
        "force_error_abs_n = { max = 150.0, action = \"hold\" }",
    );
    let bench_path = tmp("hold-bench.toml");
    std::fs::write(&bench_path, bench).unwrap();
    let p = format!("name = \"hold\"\n[[runs]]\n{SINE}\n");
    let (o, out) = run_profile("hold", &p, &["--bench", bench_path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&out.join("manifest.json"));
    let ind = &m["runs"][0]["indications"][0];
    assert_eq!(ind["source"], "force_error_abs_n");
    assert_eq!(ind["action"], "hold");
    let rows = rows(&common::csvs(&out)[0]);
    // while held the reference stands still for at least the release time
    let c = ind["cycle"].as_u64().unwrap() as usize;
    let held: Vec<&String> = rows[c + 2..c + 900]
        .iter()
        .map(|r| &r[COL_X_D_REF])
        .collect();
    assert!(
        held.windows(2).filter(|w| w[0] == w[1]).count() > 800,
        "the disturbance is frozen"
    );
    assert_eq!(rows.last().unwrap()[COL_PHASE], "done");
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
            "valve_t: FAULT state",
            "estop",
        ),
        (
            "supply",
            r#"{ kind = "supply_loss", at_s = 1.5, value = 2e6 }"#,
            "EMCY from supply (error code 0x3100",
            "estop",
        ),
        (
            "heartbeat",
            r#"{ kind = "heartbeat_loss", device = "position_d", at_s = 1.5 }"#,
            "watchdog: position_d heartbeat timeout",
            "estop",
        ),
        (
            "busoff",
            r#"{ kind = "bus_off", at_s = 1.5, value = 1 }"#,
            "bus-off",
            "estop",
        ),
    ];
    let mut report = Vec::new();
    for (name, fault, reason, action) in cases {
        let (run, summary, rows) = aborted(name, &fault_profile(fault));
        let r = run["reason"].as_str().unwrap();
        assert!(r.contains(reason), "{name}: reason {r}");
        assert!(r.contains(&format!("({action},")), "{name}: action in {r}");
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
        safe_after(&rows, trip, bound + 1);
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

/// SIGINT during a lock-step campaign (no wall-clock timing to make it flaky): the run in
/// progress stops safely, the finished runs keep their results.
#[test]
fn sigint_stops_the_run_safely() {
    let out = tmp("sigint");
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
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let st = child.wait().unwrap();
    assert_eq!(st.code(), Some(1));
    let m = json(&out.join("manifest.json"));
    assert!(
        m["reason"]
            .as_str()
            .unwrap()
            .contains("stop requested (SIGINT/SIGTERM"),
        "{}",
        m["reason"]
    );
    let runs = m["runs"].as_array().unwrap();
    let run = runs.last().unwrap();
    assert_eq!(run["trip"]["action"], "stop");
    let rows = rows(&out.join(run["csv"].as_str().unwrap()));
    assert_eq!(rows.last().unwrap()[COL_PHASE], "done");
    let s = json(&summary);
    assert!(
        s["runs"].as_array().unwrap().len() == runs.len() && runs[0]["outcome"] == "completed",
        "finished runs are kept"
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
    assert!(
        err.contains("cannot create --out /proc/hivc-cannot-write-here"),
        "{err}"
    );
}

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
    assert!(
        err.contains("panic: in-process emulator; its valves hold fail-safe by themselves"),
        "the hook ran: {err}"
    );
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["outcome"], "aborted");
    assert!(
        m["reason"]
            .as_str()
            .unwrap()
            .contains("the loop thread panicked"),
        "{}",
        m["reason"]
    );
    let rows = rows(&csvs(&out)[0]);
    assert_eq!(
        rows.last().unwrap()[COL_CYCLE],
        "1499",
        "the log is complete up to the panic"
    );
}

#[test]
fn an_indicate_limit_is_logged_and_the_run_completes() {
    let p = format!(
        "name = \"ind\"\n[limits]\nchamber_pressure_max_pa = {{ max = 5.4e6, action = \"indicate\" }}\n[[runs]]\n{SINE}\n"
    );
    let (o, out) = run_profile("indicate", &p, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&out.join("manifest.json"));
    let ind = &m["runs"][0]["indications"][0];
    assert_eq!(ind["source"], "chamber_pressure_max_pa");
    assert_eq!(ind["action"], "indicate");
    assert!(ind["value"].as_f64().unwrap() > 5.4e6);
    let c = ind["cycle"].as_u64().unwrap();
    let rows = rows(&csvs(&out)[0]);
    assert_eq!(
        rows[c as usize][COL_LIMIT], "4",
        "detector 4 marked in the CSV at its cycle"
    );
    assert_eq!(m["runs"][0]["outcome"], "completed");
}

#[test]
fn a_burst_of_overruns_stops_the_run() {
    // real time, each cycle stalled 1.5 ms from 0.5 s on: 20 overruns within 1000 cycles
    let p = fault_profile(r#"{ kind = "controller_stall", at_s = 0.5, value = 1500 }"#);
    let (o, out) = run_profile("overrun", &p, &["--realtime"]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m = json(&out.join("manifest.json"));
    let trip = &m["runs"][0]["trip"];
    assert_eq!(trip["source"], "overrun burst");
    assert_eq!(trip["action"], "stop");
    let s = json(&out.join("summary.json"));
    assert!(s["runs"][0]["loop"]["overruns"].as_u64().unwrap() >= 20);
}

/// A log writer that fails mid-run stops the run with that reason; a disk too small for the
/// 1 MiB probe is refused before the start. Needs root for a small tmpfs (CI has it); without
/// it the test says so.
#[test]
fn a_full_disk_is_found_before_the_start_or_stops_the_run() {
    let mnt = tmp("tmpfs");
    std::fs::create_dir_all(&mnt).unwrap();
    let mount = |size: &str| {
        std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&mnt)
            .status()
    };
    if !mount("512k").is_ok_and(|s| s.success()) {
        println!("NOT RUN: cannot mount a tmpfs here (needs root)");
        return;
    }
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        mnt.join("out").to_str().unwrap(),
    ]);
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    assert_eq!(o.status.code(), Some(2), "a 512 KiB disk fails the probe");
    assert!(String::from_utf8_lossy(&o.stderr).contains("is not writable (or the disk is full)"));
    assert!(mount("2400k").is_ok_and(|s| s.success()));
    let out = mnt.join("out");
    let o = hivc(&[
        "run",
        "bench-profiles/paper-table3.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    let m = std::fs::read_to_string(out.join("manifest.json"));
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // the manifest had its space reserved before the first run: it is there, with the reason
    let m: serde_json::Value =
        serde_json::from_str(&m.expect("manifest written on a full disk")).unwrap();
    assert_eq!(m["outcome"], "aborted");
    let reason = m["reason"].as_str().unwrap();
    assert!(
        reason.contains("the log writer failed") || reason.contains("cannot write the summary"),
        "{reason}"
    );
    assert!(reason.contains("No space left on device"), "{reason}");
}
