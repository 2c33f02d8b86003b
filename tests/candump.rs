//! `run --candump`: every frame of a run in candump's log format. cantools decodes the log
//! with the project's DBC (an independent decoder of the same bytes), and what it decodes
//! is what the loop logged in the CSV at the same cycle; lock-step logs are the same bytes
//! whatever the number of jobs.

use crate::common::*;

const PROFILE: &str = r#"name = "cd"
[defaults]
settle_s = 0.2
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }
mode = "none"
[[runs]]
disturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 2.0, cycles = 1 }
mode = "compound"
"#;

#[test]
fn candump_logs_decode_with_cantools_to_what_the_csv_logged() {
    let (o, out) = run_profile("cd-a", PROFILE, &["--candump", "--jobs", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, other) = run_profile("cd-b", PROFILE, &["--candump", "--jobs", "2"]);
    assert!(o.status.success());
    let m = json(&out.join("manifest.json"));
    let runs = m["runs"].as_array().unwrap();
    for r in runs {
        let log = r["candump"]["file"].as_str().unwrap();
        assert!(
            log.ends_with(".candump.log") && log.starts_with("run-"),
            "{log}"
        );
        assert_eq!(r["candump"]["dropped"], 0);
        assert!(r["candump"]["error"].is_null());
        let a = std::fs::read(out.join(log)).unwrap();
        assert_eq!(
            a.iter().filter(|b| **b == b'\n').count() as u64,
            r["candump"]["frames"].as_u64().unwrap()
        );
        assert!(
            a == std::fs::read(other.join(log)).unwrap(),
            "{log}: jobs 1 vs 2"
        );
    }
    // cantools, with the DBC `hivc-bench dbc` writes
    let dbc = out.join("bench.dbc");
    let o = hivc(&["dbc", "--out", dbc.to_str().unwrap()]);
    assert!(o.status.success());
    let log = out.join(runs[1]["candump"]["file"].as_str().unwrap());
    let o = std::process::Command::new("python3")
        .args(["-m", "cantools", "decode", "--single-line"])
        .arg(&dbc)
        .stdin(std::fs::File::open(&log).unwrap())
        .output()
        .expect("python3 with cantools (pip install cantools)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let decoded = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(decoded.contains(":: SYNC(Counter: "), "{}", &decoded[..500]);
    assert!(decoded.contains(":: ValveT_Command(ControlWord: "));
    // the force cantools reads at cycle k is the CSV's force_n of cycle k
    let csv = Csv::read(&out.join(runs[1]["csv"].as_str().unwrap()));
    let force_at: std::collections::HashMap<u64, f64> = csv
        .numbers("cycle")
        .into_iter()
        .map(|c| c as u64)
        .zip(csv.numbers("force_n"))
        .collect();
    let mut compared = 0;
    for line in decoded
        .lines()
        .filter(|l| l.contains("ForceSensor_Sample(Force: "))
    {
        let t: f64 = line[1..line.find(')').unwrap()].parse().unwrap();
        let k = (t * 1000.0).round() as u64;
        let v: f64 = line
            .split("Force: ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        if let Some(f) = force_at.get(&k) {
            assert!((f - v).abs() < 1e-6, "cycle {k}: CSV {f} N, cantools {v} N");
            compared += 1;
        }
    }
    assert!(
        compared as f64 > 0.9 * csv.rows.len() as f64,
        "{compared} of {}",
        csv.rows.len()
    );
}

/// A file (or a link) where a run's CAN log would go is refused before anything is made,
/// by `check` and `run` alike, as a CSV's place is.
#[test]
fn a_taken_candump_path_is_refused_up_front() {
    let out = tmp("cd-taken");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let profile = out.with_extension("toml");
    std::fs::write(&profile, PROFILE).unwrap();
    let target = tmp("cd-taken-precious");
    std::fs::write(&target, b"keep me").unwrap();
    std::os::unix::fs::symlink(
        &target,
        out.join("run-002-sine-1mm-2hz-compound.candump.log"),
    )
    .unwrap();
    for cmd in ["check", "run"] {
        let o = hivc(&[
            cmd,
            profile.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--candump",
        ]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("run-002-sine-1mm-2hz-compound.candump.log"),
            "{cmd}: {err}"
        );
    }
    assert_eq!(std::fs::read(&target).unwrap(), b"keep me");
    assert_eq!(
        std::fs::read_dir(&out).unwrap().count(),
        1,
        "nothing made beside the link"
    );
    // without --candump the same folder is fine for a campaign
    let o = hivc(&[
        "check",
        profile.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
}
