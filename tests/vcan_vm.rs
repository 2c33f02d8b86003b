//! The two-process bench on real SocketCAN inside a QEMU VM (this kernel has no CAN):
//! `tests/vcan-vm/run.sh` boots a Debian kernel with vcan, runs vcan-sim and hivc-bench as
//! separate processes and brings the results back; this test asserts on them.
//! Run: `cargo test --release --features vm-tests --test integration vcan_vm -- --nocapture`
//! (`.ci/run` does, after the unit tests). A VM that cannot boot fails the test.

use crate::common::{csvs, json};

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Frames per (CAN ID) in a `candump -L` log.
fn candump_counts(p: &Path) -> HashMap<u32, u64> {
    let mut m = HashMap::new();
    for line in read(p).lines() {
        // (1700000000.000000) vcan0 190#0102...
        if let Some(frame) = line.split_whitespace().nth(2)
            && let Some((id, _)) = frame.split_once('#')
            && let Ok(id) = u32::from_str_radix(id, 16)
        {
            *m.entry(id).or_default() += 1;
        }
    }
    m
}

#[test]
fn two_process_bench_on_vcan_matches_in_process() {
    let top = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let results = match std::env::var("HIVC_VM_RESULTS") {
        Ok(d) => PathBuf::from(d),
        Err(_) => {
            let d = top.join("target/vcan-vm/results");
            let st = Command::new("bash")
                .arg(top.join("tests/vcan-vm/run.sh"))
                .arg(&d)
                .status()
                .expect("run the VM harness");
            assert!(
                st.success(),
                "the VM harness failed (exit {st}); see its output above"
            );
            d
        }
    };
    println!("VM scenario log:\n{}", read(&results.join("vm-tests.log")));
    if std::env::var("HIVC_VM_ONLY").as_deref() == Ok("canopen") {
        canopen_peers(&results); // run.sh ran the canopen group only
        return;
    }

    // 4. the drivers' SocketCAN backend tests, inside the VM
    let t = read(&results.join("socketcan-tests.txt"));
    println!("{t}");
    assert!(
        t.contains("exit 0") && t.contains("test result: ok. 6 passed"),
        "SocketCAN tests in the VM:\n{t}"
    );
    assert!(!t.contains("NOT RUN"));

    // 1. the lock-step run over vcan completed and its summary is sane
    assert_eq!(
        read(&results.join("lockstep.exit")).trim(),
        "0",
        "{}",
        read(&results.join("hivc-lockstep.txt"))
    );
    let vm = results.join("lockstep");
    let summary = json(&vm.join("summary.json"));
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for r in runs {
        assert_eq!(r["outcome"], "completed");
        assert!(r["mean_abs_error_n"].as_f64().unwrap() > 0.0);
    }
    assert!(runs[1]["mean_enhancement_pct"].as_f64().unwrap() > 30.0);
    let manifest = json(&vm.join("manifest.json"));
    assert_eq!(manifest["bus"], "vcan0,vcan1");
    assert_eq!(manifest["clock"], "lockstep");

    // 2. bit-identical to the in-process lock-step run of the same profile, config and seed
    let host = std::env::temp_dir().join(format!("hivc-vm-host-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&host);
    let st = Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(&top)
        .args(["run", "bench-profiles/smoke.toml", "--lockstep", "--out"])
        .arg(&host)
        .output()
        .unwrap();
    assert!(st.status.success());
    let (a, b) = (csvs(&vm), csvs(&host));
    assert_eq!(a.len(), 4);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.file_name(), y.file_name());
        assert!(
            std::fs::read(x).unwrap() == std::fs::read(y).unwrap(),
            "{} differs between vcan and in-process",
            x.display()
        );
    }

    // 3. candump: SYNC count = cycles, one TPDO per device per SYNC, RPDOs per cycle
    let cycles: Vec<u64> = runs
        .iter()
        .map(|r| r["loop"]["cycles"].as_u64().unwrap())
        .collect();
    let total: u64 = cycles.iter().sum();
    let supply: u64 = cycles.iter().map(|c| (c - 1) / 10 + 1).sum();
    let c0 = candump_counts(&results.join("candump-vcan0.log"));
    let c1 = candump_counts(&results.join("candump-vcan1.log"));
    println!("cycles {cycles:?}; vcan0 {c0:?}; vcan1 {c1:?}");
    for (bus, c) in [("vcan0", &c0), ("vcan1", &c1)] {
        assert_eq!(c.get(&0x080).copied(), Some(total), "{bus}: SYNC count");
    }
    for id in [0x190, 0x1A0, 0x1B0] {
        assert_eq!(c0.get(&id).copied(), Some(total), "vcan0: TPDO 0x{id:03X}");
    }
    for id in [0x191, 0x1B1] {
        assert_eq!(c1.get(&id).copied(), Some(total), "vcan1: TPDO 0x{id:03X}");
    }
    assert_eq!(
        c1.get(&0x1C0).copied(),
        Some(supply),
        "vcan1: supply TPDO every 10th SYNC"
    );
    let rpdo = total - runs.len() as u64;
    assert_eq!(
        c0.get(&0x210).copied(),
        Some(rpdo),
        "vcan0: RPDO valve_t (none in the final cycle)"
    );
    assert_eq!(c1.get(&0x211).copied(), Some(rpdo), "vcan1: RPDO valve_d");

    // 5. real time over vcan completes, with loop statistics in the manifest and summary
    assert_eq!(
        read(&results.join("realtime.exit")).trim(),
        "0",
        "{}",
        read(&results.join("hivc-realtime.txt"))
    );
    let rt = json(&results.join("realtime/summary.json"));
    let rt_m = json(&results.join("realtime/manifest.json"));
    assert_eq!(rt_m["clock"], "realtime");
    for r in rt["runs"].as_array().unwrap() {
        assert_eq!(r["outcome"], "completed", "{r}");
        let cycles = r["loop"]["cycles"].as_u64().unwrap();
        let samples = r["loop"]["lateness_us"]["samples"].as_u64().unwrap();
        assert!(
            cycles > 100 && samples == cycles,
            "every cycle's lateness is measured: {r}"
        );
        println!(
            "real-time run {}: lateness {} compute {} overruns {}",
            r["name"], r["loop"]["lateness_us"], r["loop"]["compute_us"], r["loop"]["overruns"]
        );
    }
    assert!(rt_m["runs"][0]["rt"].is_object());
    // with --candump each run's frames on real SocketCAN, named by interface, wall-clock
    // times (candump -L's form)
    for r in rt_m["runs"].as_array().unwrap() {
        let c = &r["candump"];
        assert!(c["error"].is_null(), "{c}");
        let text = read(&results.join("realtime").join(c["file"].as_str().unwrap()));
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len() as u64, c["frames"].as_u64().unwrap(), "{c}");
        assert!(lines.len() > 1000, "{c}");
        assert!(
            text.contains(" vcan0 080#") && text.contains(" vcan1 "),
            "{}",
            &text[..300]
        );
        let t: f64 = lines[0][1..lines[0].find(')').unwrap()].parse().unwrap();
        assert!(t > 1.7e9, "wall clock: {t}");
        println!("real-time run {}: candump {c}", r["name"]);
    }
    // the real-time recording (vcan-sim as its own process) replayed on the host: the same
    // frames handed over in the cycles they came in; the loop's own timing is not replayed
    let c = replayed(
        &results.join("realtime"),
        &rt_m,
        &top.join("bench-profiles/bench-vm-realtime.toml"),
    );
    let (same, all) = (
        c["cycles_identical"].as_u64().unwrap(),
        c["cycles_recorded"].as_u64().unwrap(),
    );
    assert!(all > 100 && same * 100 >= all * 99, "{c}");

    // 5b. on a hardware bus, a burst of overruns stops the run, saying what was measured
    assert_eq!(
        read(&results.join("overrun.exit")).trim(),
        "1",
        "{}",
        read(&results.join("hivc-overrun.txt"))
    );
    let ov = json(&results.join("overrun/manifest.json"));
    let trip = &ov["runs"][0]["trip"];
    assert_eq!(trip["cause"]["kind"], "overrun_burst", "{trip}");
    assert_eq!(trip["action"], "stop");
    assert!(
        ov["reason_text"]
            .as_str()
            .unwrap()
            .contains("pin the loop to a CPU")
    );

    // 6a. vcan-sim killed mid-run: the watchdog stops the run, the log is complete
    assert_eq!(
        read(&results.join("killed.exit")).trim(),
        "1",
        "{}",
        read(&results.join("hivc-killed.txt"))
    );
    let k = json(&results.join("killed/manifest.json"));
    assert_eq!(k["outcome"], "aborted");
    let reason = k["reason_text"].as_str().unwrap();
    assert!(reason.contains("watchdog"), "{reason}");
    let last_run = k["runs"].as_array().unwrap().last().unwrap();
    let text = read(
        &results
            .join("killed")
            .join(last_run["csv"].as_str().unwrap()),
    );
    assert!(
        text.lines().last().unwrap().contains(",done,"),
        "the aborted log runs to the safe state"
    );

    // 6b. a cangen flood of unknown IDs: the run completes, the frames are counted
    assert_eq!(
        read(&results.join("flood.exit")).trim(),
        "0",
        "{}",
        read(&results.join("hivc-flood.txt"))
    );
    let f = json(&results.join("flood/summary.json"));
    let unknown: u64 = f["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["loop"]["rejected_frames"]["unknown_id"].as_u64().unwrap())
        .sum();
    println!("flood: {unknown} unknown-ID frames rejected and counted");
    assert!(unknown > 1000, "{unknown}");

    canopen_peers(&results);
}

/// The two scenarios against python-canopen, a CANopen stack nobody here wrote.
fn canopen_peers(results: &Path) {
    // 7a. python-canopen as master reads vcan-sim's dictionaries and finds its EDS in them
    let m = read(&results.join("canopen-master.txt"));
    println!("{m}");
    assert!(
        m.contains("canopen master: 6 of 6 nodes match their EDS") && m.contains("exit 0"),
        "{m}"
    );
    let d = read(&results.join("devices-vcan.txt"));
    assert!(d.contains("vcan0: up, no bit timing (virtual)"), "{d}");
    assert!(d.contains("exit 0"), "{d}");

    // 7b. one long-running vcan-sim: a campaign, a second one, tare, a third (each run ends
    // with NMT stop; CiA 301 devices do not answer SDO in Stopped)
    for (name, exit) in [
        ("again-1", "again-1.exit"),
        ("again-2", "again-2.exit"),
        ("tare", "tare.exit"),
        ("again-3", "again-3.exit"),
    ] {
        assert_eq!(
            read(&results.join(exit)).trim(),
            "0",
            "{name}: {}",
            read(&results.join(format!("hivc-{name}.txt")))
        );
    }
    for k in 1..=3 {
        let m = json(&results.join(format!("again-{k}/manifest.json")));
        assert_eq!(m["outcome"], "completed", "campaign {k} on one vcan-sim");
    }
    println!("tare: {}", read(&results.join("hivc-tare.txt")).trim());

    // 7c. strict python-canopen devices, the valves from a vendor-style EDS: two campaigns
    for k in 1..=2 {
        assert_eq!(
            read(&results.join(format!("canopen-{k}.exit"))).trim(),
            "0",
            "{}\n{}",
            read(&results.join(format!("hivc-canopen-{k}.txt"))),
            read(&results.join("canopen-devices.txt"))
        );
        let man = json(&results.join(format!("canopen-{k}/manifest.json")));
        assert_eq!(man["outcome"], "completed");
        assert_eq!(man["pdo"]["layout"], "cia");
        // the recording of real SocketCAN with another CANopen stack's devices, replayed
        // on the host: the controller sends the recorded bytes again, boot included
        let bench = read(&results.join("bench-vendor.toml")).replace(
            "/bench/vendor-eds/",
            concat!(env!("CARGO_MANIFEST_DIR"), "/tests/vcan-vm/vendor-eds/"),
        );
        let host_bench = results.join(format!("bench-vendor-host-{k}.toml"));
        std::fs::write(&host_bench, bench).unwrap();
        let c = replayed(&results.join(format!("canopen-{k}")), &man, &host_bench);
        assert_eq!(c["bit_identical"], true, "canopen campaign {k}: {c}");
    }
    strict_devices(results, &json(&results.join("canopen-devices.json")));
}

/// Replays every run's CAN log of the campaign in `dir` on the host with `bench` on the VM's
/// interfaces; the last
/// run's comparison.
fn replayed(dir: &Path, manifest: &serde_json::Value, bench: &Path) -> serde_json::Value {
    // as the VM's `run` was given them
    let bus = "vcan0,vcan1";
    let mut last = serde_json::Value::Null;
    for r in manifest["runs"].as_array().unwrap() {
        let log = dir.join(r["candump"]["file"].as_str().unwrap());
        let out = dir.join(format!("replay-{}", r["index"]));
        let _ = std::fs::remove_dir_all(&out);
        let o = Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
            .arg("replay")
            .arg(&log)
            .arg("--out")
            .arg(&out)
            .arg("--bench")
            .arg(bench)
            .args(["--bus", bus])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "replay of {}: {}",
            log.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        println!(
            "replay of {}: {}",
            log.display(),
            String::from_utf8_lossy(&o.stdout)
        );
        last = json(&out.join("replay.json"))["comparison"].clone();
    }
    last
}

/// What the strict python-canopen devices saw. Every expected value is written here from the
/// standards and the vendor-style EDS (tests/vcan-vm/vendor-eds), none from hivc-bench's
/// presets: mapping entries are CiA 301 (index << 16 | sub << 8 | bits) of the profiles'
/// objects (CiA 404 0x9130:1 field value, 0x6150:1 status; CiA 406 0x6004 position,
/// 0x6030:1 speed; CiA 408 0x6041 status word, 0x6301:1 actual spool, 0x6040 control word,
/// 0x6300:1 set-point; the vendor's 0x3204:1/2 pressures).
fn strict_devices(results: &Path, dev: &serde_json::Value) {
    println!("{}", serde_json::to_string(dev).unwrap());
    let valve = [0x6041_0010u64, 0x6301_0110, 0x3204_0110, 0x3204_0210];
    let expected: [(&str, &[u64]); 6] = [
        ("valve_t", &valve),
        ("valve_d", &valve),
        ("force", &[0x9130_0120, 0x6150_0108]),
        ("position_t", &[0x6004_0020, 0x6030_0110, 0x2001_0008]),
        ("position_d", &[0x6004_0020, 0x6030_0110, 0x2001_0008]),
        (
            "supply",
            &[0x7130_0110, 0x7130_0210, 0x7130_0310, 0x6150_0108],
        ),
    ];
    for (name, mapping) in expected {
        let n = &dev[name];
        let got: Vec<u64> = n["tpdo_mapping"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(got, mapping, "{name}: the mapping hivc-bench wrote");
        assert_eq!(n["heartbeat_ms"], 100, "{name}");
        assert_eq!(n["sync_cob_id"], 0x80, "{name}");
        assert_eq!(n["refused_writes"], serde_json::json!([]), "{name}");
        assert_eq!(
            n["sdo_requests_in_stopped"], 0,
            "{name}: SDO only when served"
        );
        assert_eq!(n["syncs_of_wrong_length"], 0, "{name}: SYNC as 0x1019 says");
        assert_eq!(n["other_pdos_valid"], serde_json::json!([]), "{name}");
        let node = n["node"].as_u64().unwrap();
        // the vendor's valve EDS sets bit 30 (no RTR); the boot keeps the device's bits
        let bit30 = if name.starts_with("valve") {
            1 << 30
        } else {
            0
        };
        assert_eq!(
            n["tpdo_cob_id"].as_u64(),
            Some(bit30 | (0x180 + node)),
            "{name}"
        );
        let every = if name == "supply" { 10 } else { 1 };
        assert_eq!(n["tpdo_transmission_type"], every, "{name}");
        assert_eq!(
            n["bootups"].as_u64(),
            Some(3),
            "{name}: power-on and one reset per campaign"
        );
    }
    for (i, name) in ["valve_t", "valve_d"].into_iter().enumerate() {
        let n = &dev[name];
        assert_eq!(n["consumer_heartbeat"], 1 << 16 | 350, "{name}");
        assert_eq!(
            n["rpdo_mapping"],
            serde_json::json!([0x6040_0010u32, 0x6300_0110u32])
        );
        // 0x6042 = 1 set-point via the bus, 0x6043 = 2 spool position closed loop (the
        // vendor's factory values are 2 and 1)
        assert_eq!(
            (&n["device_mode"], &n["control_mode"]),
            (&1.into(), &2.into())
        );
        let boots = n["boots"].as_array().unwrap();
        assert_eq!(boots.len(), 2, "{name}: both campaigns drove it");
        for (k, boot) in boots.iter().enumerate() {
            assert_eq!(
                boot["states"],
                serde_json::json!(["INIT", "DISABLED", "HOLD", "ACTIVE", "HOLD", "DISABLED"]),
                "{name}, campaign {}: the CiA 408 enable and disable, one state per step",
                k + 1
            );
            let csv = results.join(format!("canopen-{}/run-001-sine-1mm-2hz-none.csv", k + 1));
            rpdos_match_the_log(name, i, boot, &read(&csv));
        }
    }
}

/// Every RPDO set-point the valve received is the log's command of that cycle in CiA 408
/// increments: 16384 = 100 % (0x6311:1 of the vendor's EDS) = 10 V (the bench's valves).
fn rpdos_match_the_log(name: &str, valve: usize, boot: &serde_json::Value, csv: &str) {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == ["u_t_v", "u_d_v"][valve])
        .unwrap();
    let logged: Vec<f64> = lines
        .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
        .collect();
    let got: Vec<i64> = boot["rpdos"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r[1].as_i64().unwrap())
        .collect();
    assert!(got.len() > 2000, "{name}: {} RPDOs", got.len());
    assert!(
        got.len() <= logged.len(),
        "{name}: one RPDO per logged cycle at most"
    );
    let mut moved = 0;
    for (k, (&sp, &u_v)) in got.iter().zip(&logged).enumerate() {
        let want = (u_v * 16384.0 / 10.0).round() as i64;
        assert!(
            (sp - want).abs() <= 1,
            "{name}, cycle {k}: RPDO {sp}, log {u_v} V = {want}"
        );
        moved += (sp != 0) as usize;
    }
    assert!(moved > 100, "{name}: {moved} non-zero set-points");
}
