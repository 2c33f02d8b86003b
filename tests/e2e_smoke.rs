//! End to end, in-process, lock-step: `smoke.toml` twice gives bit-identical CSV logs, and
//! every output file has the content it should.

use crate::common::{self, Csv, csvs, hivc, json, tmp};

fn run(profile: &str, out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let _ = std::fs::remove_dir_all(out);
    let mut args = vec!["run", profile, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    hivc(&args)
}

#[test]
fn smoke_runs_are_bit_identical_and_complete() {
    let (a, b) = (tmp("a"), tmp("b"));
    let oa = run("bench-profiles/smoke.toml", &a, &["--json"]);
    assert!(
        oa.status.success(),
        "{}",
        String::from_utf8_lossy(&oa.stderr)
    );
    let ob = run("bench-profiles/smoke.toml", &b, &[]);
    assert!(ob.status.success());
    let (ca, cb) = (csvs(&a), csvs(&b));
    assert_eq!(ca.len(), 4);
    for (x, y) in ca.iter().zip(&cb) {
        assert_eq!(
            std::fs::read(x).unwrap(),
            std::fs::read(y).unwrap(),
            "{} differs",
            x.display()
        );
    }
    // --json printed the summary on stdout
    let sum: serde_json::Value =
        serde_json::from_slice(&oa.stdout).expect("summary JSON on stdout");
    let runs = sum["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    assert_eq!(runs[0]["mode"], "none");
    assert_eq!(runs[0]["baseline"]["kind"], "itself");
    assert!(runs[0]["mean_enhancement_pct"].is_null());
    for r in runs {
        assert_eq!(r["valid"], true, "{r}");
        assert_eq!(r["outcome"], "completed");
    }
    assert_eq!(
        runs[1]["baseline"],
        serde_json::json!({ "kind": "used", "index": 1 })
    );
    let e = runs[1]["mean_enhancement_pct"].as_f64().unwrap();
    assert!(e > 30.0, "compound on the smoke sine: {e} %");
    assert!(runs[0]["mean_abs_error_n"].as_f64().unwrap() > 50.0);
    assert_eq!(runs[0]["loop"]["overruns"], 0);
    // CSV content: the header is the record's fields, cycles count from 0, every phase
    let csv = Csv::read(&ca[0]);
    assert_eq!(
        csv.header[..7],
        [
            "cycle",
            "time_s",
            "phase",
            "window",
            "force_ref_n",
            "force_n",
            "force_error_n"
        ]
    );
    for (i, c) in csv.column("cycle").iter().enumerate() {
        assert_eq!(c.parse::<usize>().unwrap(), i);
    }
    let phases = csv.column("phase");
    for p in [
        "startup",
        "check",
        "enable",
        "ramp",
        "settle",
        "disturbance",
        "taper",
        "disable",
        "done",
    ] {
        assert!(phases.contains(&p), "phase {p} missing");
    }
    assert!(!phases.contains(&"hold"), "nothing held this run");
    assert!(
        csv.column("lateness_us").iter().all(|v| *v == "0.000"),
        "lock-step logs carry no wall-clock lateness"
    );
    assert!(csv.column("limit_tripped").iter().all(|v| v.is_empty()));
    // window cycles in the CSV are what the summary counted
    let window = csv
        .column("window")
        .iter()
        .filter(|w| **w == "true")
        .count() as u64;
    assert_eq!(window, runs[0]["window_samples"].as_u64().unwrap());
    // manifest
    let m = json(&a.join("manifest.json"));
    assert_eq!(m["outcome"], "completed");
    assert!(m["reason"].is_null());
    assert_eq!(m["clock"], "lockstep");
    assert_eq!(m["bus"], "sim");
    assert!(m["pid"].as_u64().unwrap() > 0);
    assert!(!m["host"].as_str().unwrap().is_empty());
    assert_eq!(m["config_sha256"].as_str().unwrap().len(), 64);
    assert_eq!(m["runs"].as_array().unwrap().len(), 4);
    assert_eq!(m["limits"]["force_abs_n"]["bound"], 8000.0);
    assert_eq!(m["budget"]["runs"], 4);
    let s = json(&a.join("summary.json"));
    assert_eq!(s["runs"], sum["runs"]);
    // no ballast or temp files are left behind
    let names: Vec<String> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(
        names
            .iter()
            .all(|n| !n.ends_with(".tmp") && !n.contains("reserve")),
        "{names:?}"
    );
}

#[test]
fn a_sensor_dropout_stops_the_run_safely_with_a_complete_log() {
    let (o, dir) = common::run_profile(
        "dropout",
        "name = \"dropout\"\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 3 }\nmode = \"none\"\nfaults = [{ kind = \"dropout\", device = \"position_d\", at_s = 1.5 }]\n",
        &[],
    );
    assert_eq!(
        o.status.code(),
        Some(1),
        "aborted runs exit 1: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m = json(&dir.join("manifest.json"));
    assert_eq!(m["outcome"], "aborted");
    assert_eq!(m["reason"]["kind"], "run_aborted");
    assert_eq!(
        m["reason"]["trip"]["cause"],
        serde_json::json!({ "kind": "tpdo_missing", "device": "position_d" })
    );
    let text = m["reason_text"].as_str().unwrap();
    assert!(
        text.contains("watchdog: position_d TPDO missing") && text.contains("estop"),
        "{text}"
    );
    let run0 = &m["runs"][0];
    let trip_cycle = run0["trip"]["cycle"].as_u64().unwrap();
    // the fault starts at the SYNC of cycle 1500 (bench time 1.5 s); 5 missing cycles trip
    assert_eq!(trip_cycle, 1505);
    let csv = Csv::read(&dir.join(run0["csv"].as_str().unwrap()));
    assert_eq!(
        csv.rows.last().map(|r| csv.get(r, "phase")),
        Some("done"),
        "the log ends with the safe state"
    );
    // from the trip on, both valves are commanded 0 V
    for k in trip_cycle..csv.rows.len() as u64 {
        let r = csv.at(k);
        assert_eq!(
            (csv.get(r, "u_t_v"), csv.get(r, "u_d_v")),
            ("0.0000000", "0.0000000"),
            "cycle {k}"
        );
    }
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["runs"][0]["valid"], false);
    assert_eq!(s["runs"][0]["invalid"]["kind"], "aborted");
}
