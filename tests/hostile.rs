//! The hostile-user regressions of issue #11 that are not `check` messages or limits:
//! output folders (reuse, concurrency, symlinks), buses that do not exist, closed pipes,
//! stop requests in every phase, and scoring of what is not valid.

use crate::common::*;

use std::os::unix::fs::symlink;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hivc-bench"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

#[test]
fn a_second_campaign_into_the_same_folder_is_refused_and_loses_nothing() {
    let out = tmp("reuse");
    let _ = std::fs::remove_dir_all(&out);
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let before = std::fs::read(out.join("manifest.json")).unwrap();
    let summary = std::fs::read(out.join("summary.json")).unwrap();
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("already holds a campaign (completed, profile smoke)"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), before);
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), summary);
    // `check` says the same before anything runs
    let o = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    // asked to, it goes into a new subfolder
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        out.to_str().unwrap(),
        "--new-subfolder",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let subs: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir() && e.file_name() != "inputs" && e.file_name() != "plots")
        .collect();
    assert_eq!(subs.len(), 1);
    assert_eq!(
        json(&subs[0].path().join("manifest.json"))["outcome"],
        "completed"
    );
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), before);
}

#[test]
fn two_campaigns_started_together_do_not_share_a_folder() {
    let out = tmp("together");
    let _ = std::fs::remove_dir_all(&out);
    let mut first = bin()
        .args([
            "run",
            "bench-profiles/paper-table3.toml",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let end = Instant::now() + Duration::from_secs(20);
    while !out.join("manifest.json").exists() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(1));
    }
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(first.wait().unwrap().success());
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("is in use by another campaign (pid")
            || err.contains("already holds a campaign"),
        "{err}"
    );
    assert_eq!(json(&out.join("manifest.json"))["profile"], "paper-table3");
    for f in csvs(&out) {
        Csv::read(&f);
    }
}

/// As root, a symlink planted at `manifest.json` or at a CSV's name is never followed.
#[test]
fn planted_symlinks_are_never_followed() {
    let out = tmp("links");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let victim = tmp("victim.txt");
    std::fs::write(&victim, "precious").unwrap();
    symlink(&victim, out.join("run-001-sine-2mm-1hz-none.csv")).unwrap();
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    // refused before anything moves: the folder holds a file the campaign writes (a link
    // planted later still meets O_EXCL | O_NOFOLLOW: bench_config::fsio's tests)
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("already has run-001-sine-2mm-1hz-none.csv, which the campaign would write"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
    assert!(!out.join("manifest.json").exists(), "nothing played");
    // a planted manifest.json symlink: the folder counts as used, the target is untouched
    let out2 = tmp("links2");
    let _ = std::fs::remove_dir_all(&out2);
    std::fs::create_dir_all(&out2).unwrap();
    symlink(&victim, out2.join("manifest.json")).unwrap();
    let o = hivc(&[
        "run",
        "bench-profiles/smoke.toml",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
}

#[test]
fn a_bus_that_does_not_exist_is_bad_input_before_any_folder() {
    let out = tmp("nobus");
    let _ = std::fs::remove_dir_all(&out);
    for bus in ["hivcnone0", "hivcnone0,hivcnone1"] {
        let o = hivc(&[
            "run",
            "bench-profiles/smoke.toml",
            "--bus",
            bus,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{bus}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("error: cannot open CAN interface `hivcnone0`: "),
            "{err}"
        );
        assert!(
            !err.contains("hivcnone1"),
            "one interface per message: {err}"
        );
        assert!(!out.exists(), "no folder, no manifest");
    }
}

#[test]
fn a_closed_stdout_is_not_a_panic() {
    let out = tmp("pipe");
    let _ = std::fs::remove_dir_all(&out);
    let mut child = bin()
        .args([
            "run",
            "bench-profiles/smoke.toml",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(json(&out.join("manifest.json"))["outcome"], "completed");
}

/// SIGTERM ends a run in any phase within its taper: here during a controller stall of
/// 0.1 s per cycle (it used to ignore signals) and during a hold that never clears.
#[test]
fn a_stop_request_ends_any_phase_promptly() {
    let cases = [
        (
            "stall",
            r#"faults = [{ kind = "controller_stall", at_s = 0.0, value = 100000 }]"#,
            "--realtime",
        ),
        ("hold", "", "--lockstep"),
    ];
    for (name, faults, clock) in cases {
        let hold_bench = bench_with(
            name,
            &[
                (
                    "position_d_abs_m = { max = 0.02, action = \"stop\" }",
                    "position_d_abs_m = { max = 0.002, action = \"hold\" }",
                ),
                ("max_hold_s = 10.0", "max_hold_s = 3600.0"),
            ],
        );
        let profile = format!(
            "name = \"long\"\n[[runs]]\ndisturbance = {{ type = \"step\", amplitude_mm = 2.0, at_s = 0.1, hold_s = 3000.0 }}\nmode = \"none\"\n{faults}\n"
        );
        let out = tmp(&format!("stop-{name}"));
        let _ = std::fs::remove_dir_all(&out);
        let prof = out.with_extension("toml");
        std::fs::write(&prof, profile).unwrap();
        let mut child = bin()
            .args([
                "run",
                prof.to_str().unwrap(),
                clock,
                "--bench",
                hold_bench.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        let t0 = Instant::now();
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let st = child.wait().unwrap();
        let took = t0.elapsed();
        assert_eq!(st.code(), Some(1), "{name}");
        // stall: a 0.2 s taper of 0.1 s cycles is 200 cycles = 20 s; the stall is cut short
        assert!(took < Duration::from_secs(5), "{name}: {took:?} to stop");
        let m = json(&out.join("manifest.json"));
        assert!(
            m["reason_text"]
                .as_str()
                .unwrap()
                .contains("stop requested by SIGTERM"),
            "{name}: {}",
            m["reason_text"]
        );
        if name == "hold" {
            let csv = Csv::read(&csvs(&out)[0]);
            assert!(csv.column("phase").contains(&"hold"));
        }
    }
}

/// A bench that never answers: in lock-step every silent cycle waits the lock-step timeout,
/// so waiting out the start-up timeout would take 2000 × 0.5 s of wall time. Silence is a
/// dead bench after `tpdo_stale_cycles` cycles, in start-up too.
#[test]
fn a_dead_bench_in_lock_step_is_found_in_seconds() {
    let t0 = Instant::now();
    let (o, out) = run_profile(
        "dead",
        "name = \"dead\"\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 0.5 }\nmode = \"none\"\nfaults = [{ kind = \"dropout\", at_s = 0.0 }]\n",
        &[],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(t0.elapsed() < Duration::from_secs(15), "{:?}", t0.elapsed());
    let m = json(&out.join("manifest.json"));
    assert_eq!(
        m["runs"][0]["trip"]["cause"]["kind"], "no_frames",
        "{}",
        m["reason_text"]
    );
}

/// After a stall (SIGSTOP for a second) the real-time loop skips the periods it missed,
/// counts them in the CSV and the summary, and goes on on its grid: no burst of back-to-back
/// cycles to catch up. On the emulator the run completes (an overrun only indicates there).
#[test]
fn a_stalled_real_time_loop_skips_instead_of_bursting() {
    let out = tmp("stall");
    let _ = std::fs::remove_dir_all(&out);
    let prof = out.with_extension("toml");
    std::fs::write(
        &prof,
        "name = \"stall\"\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 3 }\nmode = \"none\"\n",
    )
    .unwrap();
    let mut child = bin()
        .args([
            "run",
            prof.to_str().unwrap(),
            "--realtime",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(1000));
    unsafe { libc::kill(child.id() as i32, libc::SIGCONT) };
    assert!(child.wait().unwrap().success());
    let csv = Csv::read(&csvs(&out)[0]);
    let missed = csv.numbers("missed_periods");
    let (at, most) = missed
        .iter()
        .enumerate()
        .fold((0, 0.0f64), |m, (i, v)| if *v > m.1 { (i, *v) } else { m });
    assert!(
        most >= 900.0,
        "the stall's periods are counted on one cycle: {most}"
    );
    let late = csv.numbers("lateness_us");
    // the cycles after the skip start on time again: no back-to-back catch-up
    let after: Vec<f64> = late[at + 5..at + 200].to_vec();
    let slow = after.iter().filter(|l| **l > 1000.0).count();
    assert!(
        slow < 10,
        "{slow} of the 195 cycles after the stall were a period late"
    );
    let s = json(&out.join("summary.json"));
    assert!(s["runs"][0]["loop"]["missed_periods"].as_f64().unwrap() >= most);
}
