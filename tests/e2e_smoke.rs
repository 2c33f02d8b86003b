//! End to end, in-process, lock-step: `smoke.toml` twice gives bit-identical CSV logs, and
//! every output file has the content it should.

mod common;
use common::{csvs, tmp};

use std::path::Path;
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_hivc-bench")
}

fn run(profile: &str, out: &Path, extra: &[&str]) -> std::process::Output {
    let _ = std::fs::remove_dir_all(out);
    Command::new(bin())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["run", profile, "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("run hivc-bench")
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
    let json: serde_json::Value =
        serde_json::from_slice(&oa.stdout).expect("summary JSON on stdout");
    let runs = json["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    assert_eq!(runs[0]["mode"], "none");
    assert!(runs[0]["mean_enhancement_pct"].is_null());
    let e = runs[1]["mean_enhancement_pct"].as_f64().unwrap();
    assert!(e > 30.0, "compound on the smoke sine: {e} %");
    assert!(runs[0]["mean_abs_error_n"].as_f64().unwrap() > 50.0);
    assert_eq!(runs[0]["loop"]["overruns"], 0);
    // CSV content: header, cycles counting from 0, all phases through to done
    let text = std::fs::read_to_string(&ca[0]).unwrap();
    let mut lines = text.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("cycle,time_s,phase,window,force_ref_n,force_n,force_error_n")
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0].parse::<usize>().unwrap(), i);
    }
    for phase in [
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
        assert!(rows.iter().any(|r| r[2] == phase), "phase {phase} missing");
    }
    assert!(
        rows.iter().all(|r| r[23] == "0.0"),
        "lock-step logs carry no wall-clock lateness"
    );
    // manifest
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["outcome"], "completed");
    assert_eq!(m["clock"], "lockstep");
    assert_eq!(m["bus"], "sim");
    assert_eq!(m["config_sha256"].as_str().unwrap().len(), 64);
    assert_eq!(m["runs"].as_array().unwrap().len(), 4);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["runs"], json["runs"]);
}

#[test]
fn a_sensor_dropout_stops_the_run_safely_with_a_complete_log() {
    let dir = tmp("fault");
    let prof = dir.with_extension("toml");
    std::fs::write(
        &prof,
        "name = \"dropout\"\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 3 }\nmode = \"none\"\nfaults = [{ kind = \"dropout\", device = \"position_d\", at_s = 1.5 }]\n",
    )
    .unwrap();
    let o = run(prof.to_str().unwrap(), &dir, &[]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "aborted runs exit 1: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["outcome"], "aborted");
    let reason = m["reason"].as_str().unwrap();
    assert!(
        reason.contains("watchdog: position_d TPDO missing") && reason.contains("estop"),
        "{reason}"
    );
    let run0 = &m["runs"][0];
    let trip_cycle = run0["trip"]["cycle"].as_u64().unwrap();
    // 1.5 s bench time = cycle 1500; 5 missing cycles later it trips
    assert_eq!(trip_cycle, 1505);
    let text = std::fs::read_to_string(dir.join(run0["csv"].as_str().unwrap())).unwrap();
    let rows: Vec<&str> = text.lines().skip(1).collect();
    let last = rows.last().unwrap();
    assert!(
        last.contains(",done,"),
        "the log ends with the safe state: {last}"
    );
    // after the trip both valves are commanded 0 V
    let after: Vec<&str> = rows
        .iter()
        .filter(|r| r.split(',').next().unwrap().parse::<u64>().unwrap() > trip_cycle)
        .copied()
        .collect();
    assert!(!after.is_empty());
    for r in after {
        let c: Vec<&str> = r.split(',').collect();
        assert_eq!((c[15], c[16]), ("0.0", "0.0"), "{r}");
    }
}

#[test]
fn check_reports_file_line_and_what_is_wrong() {
    let dir = std::env::temp_dir().join(format!("hivc-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        (
            "name = \"x\"\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 30.0, frequency_hz = 1.0, cycles = 2 }\nmode = \"none\"\n",
            ":3:15: amplitude 30 mm is outside the ±25 mm stroke half",
        ),
        (
            "name = \"x\"\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }\nmode = \"dob\"\n",
            ":4:8: unknown compensation mode `dob` (this build has: none, gcf1, gcf2_gcf3, compound, cross_ff)",
        ),
        (
            "name = \"x\"\n[limits]\nforce_abs_n = { max = 9000.0, action = \"stop\" }\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }\nmode = \"none\"\n",
            ":3:15: limit `force_abs_n`: max 9000 is wider than the bench's 8000; a profile may only narrow limits",
        ),
        (
            "name = \"x\"\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 1.0 }\nmode = \"none\"\n",
            ":3:15: missing field `frequency_hz`",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let p = dir.join(format!("case{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let o = Command::new(bin())
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .arg("check")
            .arg(&p)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.trim_end().ends_with(want), "case {i}: {err}");
        assert!(err.contains(&p.display().to_string()));
    }
    for ok in [
        "bench-profiles/smoke.toml",
        "bench-profiles/paper-table2.toml",
        "bench-profiles/paper-table3.toml",
    ] {
        let o = Command::new(bin())
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["check", ok])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{ok}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
