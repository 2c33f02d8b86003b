//! An unstable run is not scored (issue #20): with the coupling twice as stiff, Gcf2 + Gcf3
//! and cross_ff limit-cycle (about 300–400 N rms at 72 Hz) and their runs are invalid,
//! `oscillating`, with no ratio; on the nominal plant and at twice the load cell's noise no
//! run of the paper's tables is flagged.

use crate::common::*;

/// plant.toml with `from` replaced by `to`.
fn plant_with(name: &str, from: &str, to: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    assert!(text.contains(from), "plant.toml has no `{from}`");
    let p = tmp(&format!("{name}-plant.toml"));
    std::fs::write(&p, text.replace(from, to)).unwrap();
    p
}

/// Each run's limits that indicated (detector names).
fn indicated(dir: &std::path::Path) -> Vec<Vec<String>> {
    json(&dir.join("manifest.json"))["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r["indications"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(|i| i["cause"]["detector"].as_str().map(str::to_string))
                .collect()
        })
        .collect()
}

fn kinds(dir: &std::path::Path) -> Vec<(String, Option<String>, bool)> {
    json(&dir.join("summary.json"))["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["mode"].as_str().unwrap().to_string(),
                r["invalid"]["kind"].as_str().map(str::to_string),
                r["mean_enhancement_pct"].is_number(),
            )
        })
        .collect()
}

#[test]
fn a_limit_cycling_run_is_invalid() {
    let stiff = plant_with("osc-k2", "k_n_m = 5.0e6 ", "k_n_m = 1.0e7 ");
    let profile = "name = \"osc\"\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nfrequency_hz = [0.5]\nduration_s = 6.0\nmode = [\"none\", \"gcf1\", \"gcf2_gcf3\", \"cross_ff\"]\n";
    let (o, dir) = run_profile(
        "osc-k2",
        profile,
        &["--plant", stiff.to_str().unwrap(), "--csv", "none"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let k = kinds(&dir);
    assert_eq!(k[0], ("none".into(), None, false));
    assert_eq!(k[1], ("gcf1".into(), None, true), "gcf1 stays stable");
    for (mode, kind, ratio) in &k[2..] {
        assert_eq!(kind.as_deref(), Some("oscillating"), "{mode}");
        assert!(!ratio, "{mode}: no ratio");
    }
    let s = json(&dir.join("summary.json"));
    let text = s["runs"][2]["validity_text"].as_str().unwrap();
    assert!(
        text.contains("oscillating: the force error above 20 Hz reached"),
        "{text}"
    );
    let rms = s["runs"][2]["invalid"]["rms_n"].as_f64().unwrap();
    assert!((150.0..600.0).contains(&rms), "{rms} N rms");
    // the supervisor saw it while it happened: the shipped limit indicates
    let osc = vec!["oscillation_rms_n".to_string()];
    assert_eq!(indicated(&dir), vec![vec![], vec![], osc.clone(), osc]);
}

/// With the limit's action strengthened to `stop` (a real rig's setting), the first run that
/// limit-cycles is stopped within the second its ring began (the test of the run before
/// goes on as it was), and the campaign ends there, saying why.
#[test]
fn the_oscillation_limit_stops_a_ringing_run() {
    let stiff = plant_with("osc-stop", "k_n_m = 5.0e6 ", "k_n_m = 1.0e7 ");
    let profile = "name = \"osc\"\n[limits]\noscillation_rms_n = { action = \"stop\" }\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nfrequency_hz = [0.5]\nduration_s = 6.0\nmode = [\"none\", \"gcf1\", \"gcf2_gcf3\", \"cross_ff\"]\n";
    let (o, dir) = run_profile("osc-stop", profile, &["--plant", stiff.to_str().unwrap()]);
    assert!(!o.status.success(), "an aborted campaign exits non-zero");
    let m = json(&dir.join("manifest.json"));
    assert_eq!(m["outcome"], "aborted");
    let runs = m["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3, "cross_ff never started");
    assert_eq!(runs[1]["outcome"], "completed");
    let trip = &runs[2]["trip"];
    assert_eq!(trip["cause"]["detector"], "oscillation_rms_n");
    assert_eq!(trip["action"], "stop");
    assert!(trip["value"].as_f64().unwrap() > 20.0);
    // the ring starts in the settle (0.5 s); five 50 ms blocks later it is stopped
    let at = trip["cycle"].as_u64().unwrap();
    assert!((750..2000).contains(&at), "stopped at cycle {at}");
    let text = m["reason_text"].as_str().unwrap();
    assert!(
        text.contains("limit oscillation_rms_n: ") && text.contains(" against 20 (stop"),
        "{text}"
    );
    let csv = Csv::read(&dir.join(runs[2]["csv"].as_str().unwrap()));
    let tripped = csv.column("limit_tripped");
    assert!(tripped.contains(&"oscillation_rms_n"));
    assert_eq!(csv.column("phase").last(), Some(&"done"));
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["runs"][2]["valid"], false);
}

#[test]
fn no_run_of_the_paper_tables_is_flagged_at_one_and_two_times_the_noise() {
    let noisy = plant_with("osc-n2", "force_sigma_n = 2.0 ", "force_sigma_n = 4.0 ");
    for table in ["paper-table2", "paper-table3"] {
        for plant in [repo("bench-profiles/plant.toml"), noisy.clone()] {
            let out = tmp(&format!(
                "osc-{table}-{}",
                plant.file_name().unwrap().to_string_lossy()
            ));
            let _ = std::fs::remove_dir_all(&out);
            let o = hivc(&[
                "run",
                &format!("bench-profiles/{table}.toml"),
                "--out",
                out.to_str().unwrap(),
                "--plant",
                plant.to_str().unwrap(),
                "--csv",
                "none",
            ]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let flagged: Vec<_> = kinds(&out).into_iter().filter(|k| k.1.is_some()).collect();
            assert!(
                flagged.is_empty(),
                "{table} {}: {flagged:?}",
                plant.display()
            );
            let limits: Vec<_> = indicated(&out).into_iter().flatten().collect();
            assert!(
                !limits.contains(&"oscillation_rms_n".to_string()),
                "{table} {}: {limits:?}",
                plant.display()
            );
        }
    }
}
