//! An unstable run is not scored (issue #20): with the coupling twice as stiff and the Gcf3
//! bound of 1.3 the project once shipped (refused by `check` now, played with
//! `--beyond-margin`), Gcf2 + Gcf3 and cross_ff limit-cycle (about 300–400 N rms at 72 Hz)
//! and their runs are invalid,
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

/// The bench with the Gcf3 bound the project shipped before it was taken from the plant
/// set (1.3): on the K x 2 plant it limit-cycles, which `check` refuses without
/// `--beyond-margin` (that refusal is tested here too).
fn beyond(name: &str) -> std::path::PathBuf {
    // the adaptive laws without their noise dead zones, so that they reach the bound within
    // the first second as they did before them: the ring these tests need to detect
    let bench = bench_with(
        name,
        &[
            ("max_gain_ratio = 1.1 ", "max_gain_ratio = 1.3 "),
            (
                "dead_zone_sigmas = 3.0        #",
                "dead_zone_sigmas = 0.0        #",
            ),
            (
                "dead_zone_sigmas = 3.0          #",
                "dead_zone_sigmas = 0.0          #",
            ),
        ],
    );
    let stiff = plant_with(&format!("{name}-check"), "k_n_m = 5.0e6 ", "k_n_m = 1.0e7 ");
    let o = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--bench",
        bench.to_str().unwrap(),
        "--plant",
        stiff.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("the plant set allows") && err.contains("--beyond-margin"),
        "{err}"
    );
    bench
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
    let bench = beyond("osc-k2");
    let (o, dir) = run_profile(
        "osc-k2",
        profile,
        &[
            "--plant",
            stiff.to_str().unwrap(),
            "--csv",
            "none",
            "--bench",
            bench.to_str().unwrap(),
            "--beyond-margin",
        ],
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
    // the campaign says what it was let run past
    let m = json(&dir.join("manifest.json"));
    let past = m["beyond_margin"].as_str().unwrap_or_default();
    assert!(past.contains("the plant set allows"), "{past:?}");
}

/// With the limit's action strengthened to `stop` (a real rig's setting), the first run that
/// limit-cycles is stopped within the second its ring began (the test of the run before
/// goes on as it was), and the campaign ends there, saying why.
#[test]
fn the_oscillation_limit_stops_a_ringing_run() {
    let stiff = plant_with("osc-stop", "k_n_m = 5.0e6 ", "k_n_m = 1.0e7 ");
    let profile = "name = \"osc\"\n[limits]\noscillation_rms_n = { action = \"stop\" }\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nfrequency_hz = [0.5]\nduration_s = 6.0\nmode = [\"none\", \"gcf1\", \"gcf2_gcf3\", \"cross_ff\"]\n";
    let bench = beyond("osc-stop");
    let (o, dir) = run_profile(
        "osc-stop",
        profile,
        &[
            "--plant",
            stiff.to_str().unwrap(),
            "--bench",
            bench.to_str().unwrap(),
            "--beyond-margin",
        ],
    );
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

/// The shipped Gcf2/Gcf3 bounds hold over the whole plant set they were taken from
/// (`analysis::stability::PLANT_SET`, each factor alone): no run of any adapting mode
/// limit-cycles, none is flagged or indicated, on the fastest sine cell and a step. So does
/// the higher Gcf3 bound (1.2) that the commands on receipt allow (`margin` with
/// `pdo.valve_rpdo = "on_receipt"`: worst plant K x 2 at 1.41 instead of 1.29).
#[test]
fn no_limit_cycle_anywhere_in_the_plant_set() {
    // the set's lower supply (x 0.7 = 7 MPa) is that plant, not a failing pump
    let supply = (
        "supply_pressure_min_pa = { min = 7.0e6,",
        "supply_pressure_min_pa = { min = 6.0e6,",
    );
    no_limit_cycle_in_the_set_with("osc-set", &[supply]);
    no_limit_cycle_in_the_set_with(
        "osc-set-rx",
        &[
            supply,
            ("valve_rpdo = \"sync\"", "valve_rpdo = \"on_receipt\""),
            ("max_gain_ratio = 1.1 ", "max_gain_ratio = 1.2 "),
        ],
    );
}

fn no_limit_cycle_in_the_set_with(name: &str, edits: &[(&str, &str)]) {
    let bench = bench_with(name, edits);
    let modes = r#"mode = ["none", "gcf2_gcf3", "compound", "cross_ff", "own_motion_ff"]"#;
    let variations = r#"plant_variations = [{ "coupling.k_n_m" = 0.5 }, { "fluid.beta_e_pa" = 0.6 }, { "fluid.beta_e_pa" = 1.2 }, { "fluid.p_s_pa" = 0.72 }, { "fluid.p_s_pa" = 1.2 }, { "tested.valve.k_sv_m_per_v" = 0.8 }, { "tested.valve.k_sv_m_per_v" = 1.2 }]"#;
    let profile = format!(
        "name = \"osc-set\"\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nfrequency_hz = [2.0]\nduration_s = 4.0\n{modes}\n{variations}\n[[matrix]]\ndisturbance = \"step\"\namplitude_mm = [2.0]\nat_s = 0.3\nhold_s = 1.0\n{modes}\n{variations}\n"
    );
    // K x 2 as a plant file of its own (a rig that is stiffer, not a factor of a run), which
    // `check` holds to a set of its own (up to K x 4, where the bounds do not hold):
    // --beyond-margin. (p_s x 0.72 above: x 0.7 is the supply limit itself, refused.)
    let stiff = plant_with(&format!("{name}-k2"), "k_n_m = 5.0e6 ", "k_n_m = 1.0e7 ");
    let k2 = profile.replace(variations, "");
    let tag_k2 = format!("{name}-k2");
    for (tag, text, plant) in [
        (name, profile.as_str(), None),
        (tag_k2.as_str(), k2.as_str(), Some(stiff.to_str().unwrap())),
    ] {
        let mut args = vec!["--csv", "none", "--bench", bench.to_str().unwrap()];
        if let Some(p) = plant {
            args.extend(["--plant", p, "--beyond-margin"]);
        }
        let (o, dir) = run_profile(tag, text, &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let k = kinds(&dir);
        assert!(k.len() >= 10, "{k:?}");
        let flagged: Vec<_> = k.iter().filter(|k| k.1.is_some()).collect();
        assert!(flagged.is_empty(), "{tag}: {flagged:?}");
        let osc: Vec<_> = indicated(&dir)
            .into_iter()
            .enumerate()
            .filter(|(_, l)| l.contains(&"oscillation_rms_n".to_string()))
            .collect();
        assert!(osc.is_empty(), "{tag}: {osc:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// `check` holds each run's own plant factors to the model's margin on that plant (its
/// mode's need), refuses a supply factor below the supply limit even with `--beyond-margin`
/// (the run could only stop the campaign at rest), and holds a profile without an adapting
/// mode to its own plant only.
#[test]
fn check_holds_each_runs_plant_to_the_margin() {
    let sine =
        r#"disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 2 }"#;
    let write = |name: &str, text: String| {
        let p = tmp(&format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        p
    };
    let ringing = write(
        "margin-run-plant",
        format!(
            "name = \"m\"\n[[runs]]\n{sine}\nmode = \"gcf2_gcf3\"\nplant = {{ \"coupling.k_n_m\" = 1.5, \"tested.valve.k_sv_m_per_v\" = 1.5, \"fluid.beta_e_pa\" = 1.5 }}\n"
        ),
    );
    let o = hivc(&["check", ringing.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("run 1 (")
            && err.contains("gain margin is")
            && err.contains("narrow the run's plant factors"),
        "{err}"
    );
    let o = hivc(&["check", ringing.to_str().unwrap(), "--beyond-margin"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("warning: --beyond-margin"));
    // a supply factor below the supply limit, or at it (7.0 MPa against 7 MPa: the pressure
    // noise, σ 5 kPa, trips it in the first cycles): refused, --beyond-margin or not
    for factor in ["0.6", "0.7"] {
        let low = write(
            "margin-run-supply",
            format!(
                "name = \"m\"\n[[runs]]\n{sine}\nmode = \"none\"\nplant = {{ \"fluid.p_s_pa\" = {factor} }}\n"
            ),
        );
        for extra in [None, Some("--beyond-margin")] {
            let mut args = vec!["check", low.to_str().unwrap()];
            args.extend(extra);
            let o = hivc(&args);
            assert_eq!(o.status.code(), Some(2), "{factor} {extra:?}");
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(
                err.contains("above the supply limit supply_pressure_min_pa"),
                "{err}"
            );
        }
    }
    // a bench whose loop the stiff end of the set makes unstable still plays mode none on
    // its own plant (the set bounds Gcf2 and Gcf3 only)
    let bench = bench_with("margin-kp", &[("kp = 0.25 ", "kp = 0.36 ")]);
    let none = write(
        "margin-none",
        format!("name = \"m\"\n[[runs]]\n{sine}\nmode = \"none\"\n"),
    );
    let o = hivc(&[
        "check",
        none.to_str().unwrap(),
        "--bench",
        bench.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let adapt = write(
        "margin-adapt",
        format!("name = \"m\"\n[[runs]]\n{sine}\nmode = \"compound\"\n"),
    );
    let o = hivc(&[
        "check",
        adapt.to_str().unwrap(),
        "--bench",
        bench.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unstable at its own gains"));
}
