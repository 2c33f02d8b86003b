//! Lock-step campaigns on several workers (`--jobs`, issue #13): the CSVs are bit-identical
//! to a sequential run, the summary and the manifest list the same runs in profile order
//! (only the measured compute times differ), and a run that stops the campaign stops it at
//! the same place as in a sequential run.

use crate::common::*;

const PROFILE: &str = r#"name = "par"
seed = 3
[defaults]
force_setpoint_n = 0.0
settle_s = 0.2

[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0, 2.0]
frequency_hz = [1.0, 2.0]
cycles = 2
mode = ["none", "gcf1", "compound", "own_motion_ff"]

[[matrix]]
disturbance = "step"
amplitude_mm = [1.0, 4.0]
at_s = 0.2
hold_s = 0.4
mode = ["none", "gcf2_gcf3", "own_motion_ff"]
"#;

fn files(dir: &std::path::Path) -> Vec<String> {
    file_names(dir, "")
}

fn summary_without_timing(dir: &std::path::Path) -> serde_json::Value {
    summary_untimed(json(&dir.join("summary.json")))
}

fn run(name: &str, profile: &str, jobs: &str) -> (std::process::Output, std::path::PathBuf) {
    run_profile(name, profile, &["--jobs", jobs])
}

#[test]
fn parallel_csvs_are_bit_identical_and_in_profile_order() {
    let (o1, seq) = run("seq", PROFILE, "1");
    let (o3, par) = run("par3", PROFILE, "3");
    assert!(
        o1.status.success(),
        "{}",
        String::from_utf8_lossy(&o1.stderr)
    );
    assert!(
        o3.status.success(),
        "{}",
        String::from_utf8_lossy(&o3.stderr)
    );
    let names = files(&seq);
    assert_eq!(names, files(&par));
    assert_eq!(names.iter().filter(|n| n.ends_with(".csv")).count(), 22);
    for n in names.iter().filter(|n| n.ends_with(".csv")) {
        let (a, b) = (
            std::fs::read(seq.join(n)).unwrap(),
            std::fs::read(par.join(n)).unwrap(),
        );
        assert!(a == b, "{n} differs between --jobs 1 and --jobs 3");
    }
    assert_eq!(summary_without_timing(&seq), summary_without_timing(&par));
    let (m1, m3) = (
        json(&seq.join("manifest.json")),
        json(&par.join("manifest.json")),
    );
    let idx = |m: &serde_json::Value| -> Vec<u64> {
        m["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["index"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(idx(&m1), (1..=22).collect::<Vec<_>>());
    assert_eq!(idx(&m1), idx(&m3));
    assert_eq!(m3["outcome"], "completed");
}

#[test]
fn a_run_that_stops_the_campaign_stops_it_at_the_same_place() {
    // run 2 loses its supply: the campaign ends there, sequentially and in parallel
    let profile = r#"name = "stop"
seed = 1
[defaults]
force_setpoint_n = 0.0
settle_s = 0.2
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }
mode = "none"
repetitions = 2
[[runs]]
name = "pump-off"
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }
mode = "none"
faults = [{ kind = "supply_loss", at_s = 0.3 }]
[[runs]]
disturbance = { type = "step", amplitude_mm = 2.0, at_s = 0.2, hold_s = 0.3 }
mode = "none"
repetitions = 4
"#;
    let (o1, seq) = run("stop-seq", profile, "1");
    let (o2, par) = run("stop-par", profile, "2");
    assert_eq!(
        o1.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o1.stderr)
    );
    assert_eq!(
        o2.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o2.stderr)
    );
    assert_eq!(files(&seq), files(&par));
    let csvs = files(&par)
        .into_iter()
        .filter(|n| n.ends_with(".csv"))
        .count();
    assert_eq!(csvs, 3, "runs 0, 1 and the one that stopped it; none after");
    let (m1, m2) = (
        json(&seq.join("manifest.json")),
        json(&par.join("manifest.json")),
    );
    assert_eq!(m1["reason"], m2["reason"]);
    assert_eq!(m2["outcome"], "aborted");
    assert_eq!(m2["runs"].as_array().unwrap().len(), 3);
}

/// gzip CSVs are flushed at row counts, never on the clock: the compressed files too are the
/// same bytes for any number of jobs.
#[test]
fn gzip_csvs_are_bit_identical_too() {
    // long runs (60 s of bench time) with few rows kept: a flush on the
    // wall clock would fall at different rows in the two campaigns
    let profile = format!(
        "{PROFILE}\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nfrequency_hz = [0.5]\ncycles = 30\nmode = [\"none\", \"compound\"]\n"
    );
    let (o1, seq) = run_profile(
        "gz-seq",
        &profile,
        &["--jobs", "1", "--gzip", "--csv", "every:10"],
    );
    let (o2, par) = run_profile(
        "gz-par",
        &profile,
        &["--jobs", "2", "--gzip", "--csv", "every:10"],
    );
    assert!(
        o1.status.success(),
        "{}",
        String::from_utf8_lossy(&o1.stderr)
    );
    assert!(
        o2.status.success(),
        "{}",
        String::from_utf8_lossy(&o2.stderr)
    );
    let gz: Vec<String> = files(&seq)
        .into_iter()
        .filter(|n| n.ends_with(".csv.gz"))
        .collect();
    assert_eq!(gz.len(), 24);
    for n in &gz {
        assert!(
            std::fs::read(seq.join(n)).unwrap() == std::fs::read(par.join(n)).unwrap(),
            "{n}"
        );
    }
}
