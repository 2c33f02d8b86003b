//! A mode's run is scored against the `none` run of the same condition: everything that
//! defines the run but its mode (issue #20). A gcf1 run at a 2 kN set-point was once paired
//! with the 0 N `none` run of the same disturbance (−45.8 % instead of +19.6 %).

use crate::common::*;

const STEP: &str =
    r#"disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }"#;

#[test]
fn a_baseline_is_the_none_run_of_the_same_condition() {
    let profile = format!(
        r#"name = "pairing"
[defaults]
settle_s = 0.3
[[runs]]
{STEP}
mode = "none"
[[runs]]
{STEP}
mode = "none"
force_setpoint_n = 2000.0
[[runs]]
{STEP}
mode = "gcf1"
force_setpoint_n = 2000.0
[[runs]]
{STEP}
mode = "gcf1"
[[runs]]
{STEP}
mode = "gcf1"
settle_s = 0.4
[[runs]]
{STEP}
mode = "gcf1"
faults = [{{ kind = "noise_burst", device = "force", at_s = 0.9, duration_s = 0.1, value = 2.0 }}]
"#
    );
    let (o, dir) = run_profile("pairing", &profile, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = json(&dir.join("summary.json"));
    let runs = s["runs"].as_array().unwrap();
    let baseline = |i: usize| runs[i]["baseline"].clone();
    assert_eq!(
        baseline(2),
        serde_json::json!({"kind": "used", "index": 2}),
        "2 kN with 2 kN"
    );
    assert_eq!(
        baseline(3),
        serde_json::json!({"kind": "used", "index": 1}),
        "0 N with 0 N"
    );
    for i in [4, 5] {
        // another settle time, a fault: no `none` run of that condition, and no ratio
        assert_eq!(
            baseline(i),
            serde_json::json!({"kind": "missing"}),
            "run {i}"
        );
        assert!(runs[i]["mean_enhancement_pct"].is_null());
        assert!(
            runs[i]["validity_text"]
                .as_str()
                .unwrap()
                .contains("no none run of the same condition"),
            "{}",
            runs[i]["validity_text"]
        );
    }
    // the ratio is the paired runs' own: 1 - e_mode / e_none, in %
    let e = |i: usize| runs[i]["mean_abs_error_n"].as_f64().unwrap();
    for (m, b) in [(2, 1), (3, 0)] {
        let want = 100.0 * (1.0 - e(m) / e(b));
        let got = runs[m]["mean_enhancement_pct"].as_f64().unwrap();
        assert!((got - want).abs() < 1e-6, "run {m}: {got} vs {want}");
    }
    let m = json(&dir.join("manifest.json"));
    let conditions: Vec<u64> = m["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["condition"].as_u64().unwrap())
        .collect();
    assert_eq!(conditions, [1, 2, 2, 1, 3, 4]);
}

/// Repetitions count from 1 like every number people read: summary and results say 1, 2, 3,
/// the report names the 2nd and 3rd `rep 2` / `rep 3`, and the first plays the campaign's
/// seed itself (its log is the one-repetition campaign's, bit for bit).
#[test]
fn repetitions_count_from_one_and_the_first_plays_the_seed() {
    let profile = |reps: u32| {
        format!(
            "name = \"reps\"\n[defaults]\nsettle_s = 0.3\nrepetitions = {reps}\n[[runs]]\n{STEP}\nmode = \"none\"\n"
        )
    };
    let (o, three) = run_profile("reps-3", &profile(3), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = json(&three.join("summary.json"));
    let reps: Vec<u64> = s["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["repetition"].as_u64().unwrap())
        .collect();
    assert_eq!(reps, [1, 2, 3]);
    let results = std::fs::read_to_string(three.join("results.csv")).unwrap();
    let col = results
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "repetition")
        .unwrap();
    let from_csv: Vec<&str> = results
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap())
        .collect();
    assert_eq!(from_csv, ["1", "2", "3"]);
    let md = std::fs::read_to_string(three.join("report.md")).unwrap();
    assert!(
        md.contains(" rep 2") && md.contains(" rep 3") && !md.contains(" rep 1"),
        "{md}"
    );
    let (o, one) = run_profile("reps-1", &profile(1), &[]);
    assert!(o.status.success());
    let first = |d: &std::path::Path| std::fs::read(&csvs(d)[0]).unwrap();
    assert!(
        first(&three) == first(&one),
        "the first repetition plays the seed itself"
    );
    assert!(
        std::fs::read(&csvs(&three)[1]).unwrap() != first(&one),
        "the second another"
    );
}

/// A matrix at a set-point of its own (the robustness campaign's preload): its cells are
/// named with it, scored against the `none` run at the same set-point, summarised in a row
/// of their own; a noise level scales the sensors' noise (the hold's spread grows with it,
/// as Gaussian noise does: three times the σ, about three times the peak-to-peak).
#[test]
fn a_matrix_preload_and_a_noise_level_are_conditions_of_their_own() {
    let cells = "disturbance = \"step\"\namplitude_mm = [1.0]\nat_s = 0.2\nhold_s = 0.5\nmode = [\"none\", \"gcf1\"]\n";
    let profile = format!(
        "name = \"preload-matrix\"\n[defaults]\nsettle_s = 0.3\n[[matrix]]\n{cells}plant_variations = [{{ \"sensors.noise\" = 3.0 }}]\n[[matrix]]\n{cells}force_setpoint_n = 2000.0\n"
    );
    let (o, dir) = run_profile("preload-matrix", &profile, &["--csv", "none"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = json(&dir.join("summary.json"));
    let runs = s["runs"].as_array().unwrap();
    let names: Vec<&str> = runs.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "step-1mm-none",
            "step-1mm-gcf1",
            "step-1mm-none-sensors.noisex3",
            "step-1mm-gcf1-sensors.noisex3",
            "step-1mm-none-2000n",
            "step-1mm-gcf1-2000n"
        ]
    );
    for r in runs.iter().filter(|r| r["mode"] == "gcf1") {
        let base = &runs[r["baseline"]["index"].as_u64().unwrap() as usize - 1];
        assert_eq!(base["mode"], "none");
        assert_eq!(
            base["force_setpoint_n"], r["force_setpoint_n"],
            "{}",
            r["name"]
        );
        assert_eq!(
            base["plant_overrides"], r["plant_overrides"],
            "{}",
            r["name"]
        );
    }
    assert_eq!(runs[5]["force_setpoint_n"], 2000.0);
    assert_eq!(runs[0]["force_setpoint_n"], 0.0);
    let tail = |i: usize| runs[i]["tail_pp_n"].as_f64().unwrap();
    assert!(
        tail(2) > 2.0 * tail(0),
        "noise x3: {} vs {} N",
        tail(2),
        tail(0)
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("\nat 2000 N "), "{out}");
    assert!(out.contains("\nsensors.noise x3 "), "{out}");
    // what a profile may do to the plant: the plant set's widest factor (K x 2), the noise
    // from half to ten times the shipped (none looks like a stuck sensor to its watchdog);
    // beyond is refused with the range
    for (factor, ok) in [
        ("\"coupling.k_n_m\" = 2.0", true),
        ("\"coupling.k_n_m\" = 2.1", false),
        ("\"sensors.noise\" = 0.5", true),
        ("\"sensors.noise\" = 0.0", false),
        ("\"sensors.noise\" = 10.0", true),
        ("\"sensors.noise\" = 10.5", false),
    ] {
        let p = tmp(&format!("factor-{ok}.toml"));
        std::fs::write(
            &p,
            format!("name = \"f\"\n[[runs]]\n{STEP}\nmode = \"none\"\nplant = {{ {factor} }}\n"),
        )
        .unwrap();
        let o = hivc(&["check", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.success(), ok, "{factor}: {err}");
        if !ok {
            assert!(
                err.contains("is outside 0.5..2") || err.contains("is outside 0.5..10"),
                "{err}"
            );
        }
    }
    // the configured plant itself at the supply limit (7 MPa): refused, no factor needed
    let mut plant = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    assert!(plant.contains("p_s_pa = 1.0e7 "));
    plant = plant.replace("p_s_pa = 1.0e7 ", "p_s_pa = 7.0e6 ");
    let low = tmp("supply-at-limit-plant.toml");
    std::fs::write(&low, plant).unwrap();
    let p = tmp("supply-at-limit.toml");
    std::fs::write(
        &p,
        format!("name = \"s\"\n[[runs]]\n{STEP}\nmode = \"none\"\n"),
    )
    .unwrap();
    let o = hivc(&[
        "check",
        p.to_str().unwrap(),
        "--plant",
        low.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("above the supply limit supply_pressure_min_pa"),
        "{err}"
    );
}
