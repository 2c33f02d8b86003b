//! `replay LOG`: a recorded run's CAN log fed back to the controller. For lock-step runs of
//! every Table 2 mode the controller sends the recorded bytes again, every frame of every
//! cycle, boot included (the number of cycles taken from the run's CSV, not from the
//! replay); a changed bench or mode is found in the cycles it changes; a log cut, gapped,
//! from another bench, or not a log at all is said, never replayed as if whole.

use crate::common::*;

const PROFILE: &str = r#"name = "rp"
[defaults]
settle_s = 0.2
[[matrix]]
disturbance = "sine"
amplitude_mm = [2.0]
frequency_hz = [1.0]
duration_s = 1.5
mode = ["none", "gcf1", "gcf2_gcf3", "compound", "cross_ff", "own_motion_ff"]
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }
mode = "own_motion_ff"
force_setpoint_n = 1000.0
"#;

fn replay(args: &[&str]) -> std::process::Output {
    let mut all = vec!["replay"];
    all.extend_from_slice(args);
    hivc(&all)
}

fn campaign(name: &str) -> (std::path::PathBuf, Vec<serde_json::Value>) {
    let (o, out) = run_profile(name, PROFILE, &["--candump", "--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let runs = json(&out.join("manifest.json"))["runs"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(runs.len(), 7);
    (out, runs)
}

#[test]
fn every_table2_mode_replays_bit_identical_and_a_change_is_found() {
    let (out, runs) = campaign("rp-modes");
    for r in &runs {
        let log = out.join(r["candump"]["file"].as_str().unwrap());
        let dir = tmp(&format!("rp-out-{}", r["index"]));
        let _ = std::fs::remove_dir_all(&dir);
        let o = replay(&[
            log.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--identical",
        ]);
        assert!(
            o.status.success(),
            "{}: {}{}",
            r["name"],
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let s = json(&dir.join("replay.json"));
        let c = &s["comparison"];
        assert_eq!(c["bit_identical"], true, "{}", r["name"]);
        // the cycles the run logged (its CSV, one row per cycle) are the cycles compared
        let rows = Csv::read(&out.join(r["csv"].as_str().unwrap())).rows.len() as u64;
        assert_eq!(c["cycles_recorded"].as_u64(), Some(rows), "{}", r["name"]);
        assert_eq!(c["cycles_identical"].as_u64(), Some(rows));
        assert!(
            c["boot"]["recorded"].as_u64().unwrap() > 50,
            "the boot is compared too"
        );
        assert_eq!(s["replayed_outcome"], "completed");
        for f in ["replay.csv", "replay.png", "replay.svg"] {
            assert!(dir.join(f).is_file(), "{f}");
        }
    }
    python_can_reads_what_we_read(&out.join(runs[0]["candump"]["file"].as_str().unwrap()));
    // another controller on the same recording: the tested valve's commands differ, the
    // disturbance valve's do not (the bench change is in the force loop only)
    let r = runs.iter().find(|r| r["mode"] == "compound").unwrap();
    let log = out.join(r["candump"]["file"].as_str().unwrap());
    let bench = bench_with("rp-kp", &[("kp = 0.25 ", "kp = 0.5 ")]);
    let dir = tmp("rp-out-kp");
    let _ = std::fs::remove_dir_all(&dir);
    let args = [
        log.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--bench",
        bench.to_str().unwrap(),
    ];
    let o = replay(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c = json(&dir.join("replay.json"))["comparison"].clone();
    assert_eq!(c["bit_identical"], false);
    assert!(c["max_abs_du_v"][0].as_f64().unwrap() > 1e-3, "{c}");
    assert_eq!(c["max_abs_du_v"][1].as_f64(), Some(0.0), "{c}");
    assert!(c["first_difference"][0].as_u64().is_some());
    let csv = Csv::read(&dir.join("replay.csv"));
    assert_eq!(
        csv.rows.len() as u64,
        c["cycles_recorded"].as_u64().unwrap()
    );
    // --identical makes the difference an exit code (1: it ran, it differs)
    let dir2 = tmp("rp-out-kp2");
    let _ = std::fs::remove_dir_all(&dir2);
    let mut strict = args.to_vec();
    strict[2] = dir2.to_str().unwrap();
    strict.push("--identical");
    assert_eq!(replay(&strict).status.code(), Some(1));
    // another mode: none in place of compound differs; the recorded mode by name does not
    for (mode, same) in [("none", false), ("compound", true)] {
        let d = tmp(&format!("rp-out-mode-{mode}"));
        let _ = std::fs::remove_dir_all(&d);
        let o = replay(&[
            log.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
            "--mode",
            mode,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = json(&d.join("replay.json"));
        assert_eq!(s["comparison"]["bit_identical"], same, "{mode}");
        assert_eq!(s["mode_replayed"], mode);
        assert_eq!(s["mode_recorded"], "compound");
    }
}

#[test]
fn a_cut_gapped_foreign_or_empty_log_is_said() {
    let (out, runs) = campaign("rp-bad");
    let r = runs.iter().find(|r| r["index"] == 2).unwrap();
    let name = r["candump"]["file"].as_str().unwrap();
    let text = std::fs::read(out.join(name)).unwrap();
    let lines: Vec<&[u8]> = text.split(|&b| b == b'\n').collect();
    let write = |file: &str, bytes: &[u8]| {
        let p = out.join(file);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let go = |log: &std::path::Path, tag: &str| {
        let d = tmp(&format!("rp-bad-{tag}"));
        let _ = std::fs::remove_dir_all(&d);
        let o = replay(&[
            log.to_str().unwrap(),
            "--run",
            "2",
            "--out",
            d.to_str().unwrap(),
        ]);
        (o, d)
    };
    // cut in the middle of a line: read to the last whole line, said; the cut cycle is left
    // out, what there is replays as recorded, and the controller is stopped where the log
    // ends (no made-up watchdog trip after it)
    let cut = write("cut.log", &text[..text.len() / 2 + 7]);
    let (o, d) = go(&cut, "cut");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(said.contains("the log is cut in line"), "{said}");
    assert!(said.contains("its last cycle, cut, is left out"), "{said}");
    assert!(said.contains("the log ends before the run does"), "{said}");
    let s = json(&d.join("replay.json"));
    assert!(s["log_read"]["cut_line"].as_u64().is_some());
    assert_eq!(s["replayed_outcome"], "log_ended");
    assert!(s["replayed_trip"].is_null(), "{}", s["replayed_trip"]);
    assert_eq!(s["comparison"]["bit_identical"], true);
    // a gap (lines left out): replayed up to it, said where
    let mut gapped = lines[..3000].join(&b'\n');
    gapped.push(b'\n');
    gapped.extend(lines[3200..].join(&b'\n'));
    let (o, d) = go(&write("gap.log", &gapped), "gap");
    assert!(o.status.success());
    let s = json(&d.join("replay.json"));
    let b = &s["unusable"]["sync_break"];
    assert!(b["after_cycle"].as_u64().unwrap() > 200, "{b}");
    assert!(s["unusable"]["lines_after_break"].as_u64().unwrap() > 10_000);
    assert_eq!(s["comparison"]["bit_identical"], true);
    assert_eq!(s["replayed_outcome"], "log_ended");
    assert!(String::from_utf8_lossy(&o.stdout).contains("the SYNC counter breaks after cycle"));
    // a second master's SYNC and command, a frame of no device, lines that are not frames
    let mut foreign = lines[..2000].join(&b'\n');
    foreign.extend_from_slice(
        b"\n(0000000000.100000) sim1 080#07\n(0000000000.100000) sim0 123#0102\nnot a frame\n",
    );
    foreign.extend(lines[2000..].join(&b'\n'));
    let (o, d) = go(&write("foreign.log", &foreign), "foreign");
    assert!(o.status.success());
    let s = json(&d.join("replay.json"));
    assert_eq!(s["unusable"]["second_master"], 1, "{}", s["unusable"]);
    assert_eq!(s["unusable"]["unknown_ids"], 1);
    assert_eq!(s["log_read"]["skipped"][0]["lines"], 1);
    // received as they were: the controller ignores them, its commands do not change
    assert_eq!(s["comparison"]["bit_identical"], true);
    // refused, with why: another bench's interfaces, other node IDs, nothing at all
    let renamed = String::from_utf8_lossy(&text)
        .replace(" sim0 ", " can0 ")
        .replace(" sim1 ", " can1 ");
    let moved = String::from_utf8_lossy(&text)
        .replace(" 190#", " 5F0#")
        .replace(" 1A0#", " 5E0#")
        .replace(" 1B0#", " 5D0#")
        .replace(" 1B1#", " 5D1#");
    for (file, bytes, why) in [
        (
            "ifaces.log",
            renamed.as_bytes(),
            "no frame on the bench's interfaces",
        ),
        ("nodes.log", moved.as_bytes(), "of no device of this bench"),
        (
            "empty.log",
            &b""[..],
            "the log has no CAN frame (0 whole lines read)",
        ),
    ] {
        let (o, d) = go(&write(file, bytes), file);
        assert_eq!(o.status.code(), Some(2), "{file}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(why), "{file}: {err}");
        assert!(!d.exists(), "{file}: nothing written");
    }
    // the same log on other interfaces replays when it is told them, as `run --bus` was
    let d = tmp("rp-bad-bus");
    let _ = std::fs::remove_dir_all(&d);
    let o = replay(&[
        out.join("ifaces.log").to_str().unwrap(),
        "--run",
        "2",
        "--bus",
        "can0,can1",
        "--out",
        d.to_str().unwrap(),
        "--identical",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // a log the manifest does not name needs --run; a non-empty --out is refused untouched
    let o = replay(&[
        cut.to_str().unwrap(),
        "--out",
        tmp("rp-bad-x").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--run N"));
    // --run that is not the run the manifest names for this log is refused
    let o = replay(&[
        out.join(name).to_str().unwrap(),
        "--run",
        "1",
        "--out",
        tmp("rp-bad-y").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("the manifest says this is run 2's CAN log"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // a copy of the inputs edited since the campaign is said (and used as it is)
    let bench = out.join("inputs/bench.toml");
    let mut text = std::fs::read_to_string(&bench).unwrap();
    text.push_str("# edited\n");
    std::fs::write(&bench, text).unwrap();
    let d = tmp("rp-bad-edited");
    let _ = std::fs::remove_dir_all(&d);
    let o = replay(&[
        out.join(name).to_str().unwrap(),
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("inputs/bench.toml is not what the campaign recorded"),
        "{err}"
    );
    assert_eq!(
        json(&d.join("replay.json"))["notes"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
    let full = tmp("rp-bad-full");
    std::fs::create_dir_all(&full).unwrap();
    std::fs::write(full.join("keep"), b"keep me").unwrap();
    let o = replay(&[
        out.join(name).to_str().unwrap(),
        "--out",
        full.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(std::fs::read(full.join("keep")).unwrap(), b"keep me");
}

/// python-can's reader (another stack) reads the frames the replay reads from a run's log.
fn python_can_reads_what_we_read(log: &std::path::Path) {
    let script = "import can, sys\nfor m in can.CanutilsLogReader(sys.argv[1]):\n    print(m.channel, m.arbitration_id, m.data.hex())";
    let o = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(log)
        .output()
        .unwrap();
    if !o.status.success() && std::env::var_os("HIVC_REQUIRE_CANOPEN").is_none() {
        eprintln!(
            "skipped: python-can: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        return;
    }
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ours = drivers::candump::parse(&std::fs::read(log).unwrap());
    let ours: Vec<String> = ours
        .frames
        .iter()
        .map(|f| {
            let hex: String = f.frame.data().iter().map(|b| format!("{b:02x}")).collect();
            format!("{} {} {hex}", ours.ifaces[f.iface as usize], f.frame.id)
        })
        .collect();
    let theirs: Vec<&str> = std::str::from_utf8(&o.stdout).unwrap().lines().collect();
    assert!(ours.len() > 1000);
    assert_eq!(ours, theirs);
}
