//! Every limit detector tripped with every action on the emulator (lock-step, 35 runs, and
//! `hold` on `oscillation_rms_n` refused): the
//! CSV names the detector, `indicate` is logged and the run completes, `hold` freezes the
//! disturbance as a `hold` phase and unscores the run, `stop` tapers, `estop` disables in the
//! cycle of the detection. Then the regressions: a profile can never remove a bench limit.

use crate::common::*;

const SINE: &str =
    r#"disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 3 }"#;
const STEP: &str =
    r#"disturbance = { type = "step", amplitude_mm = 2.0, at_s = 0.3, hold_s = 2.0 }"#;
const SAG: &str = r#"faults = [{ kind = "supply_sag", at_s = 1.5, value = 5e6 }]"#;

/// (detector, the bench line it replaces, the bound that trips it, disturbance, extra).
fn detectors() -> Vec<(
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    &'static str,
)> {
    vec![
        (
            "force_abs_n",
            "force_abs_n = { max = 8000.0, action = \"stop\" }",
            "max = 150.0",
            SINE,
            "",
        ),
        (
            "force_error_abs_n",
            "force_error_abs_n = { max = 3000.0, action = \"stop\" }",
            "max = 150.0",
            SINE,
            "",
        ),
        (
            "position_t_abs_m",
            "position_t_abs_m = { max = 0.02, action = \"stop\" }",
            "max = 0.001",
            SINE,
            "",
        ),
        (
            "position_d_abs_m",
            "position_d_abs_m = { max = 0.02, action = \"stop\" }",
            "max = 0.002",
            STEP,
            "",
        ),
        (
            "chamber_pressure_max_pa",
            "chamber_pressure_max_pa = { max = 1.05e7, action = \"indicate\" }",
            "max = 5.4e6",
            SINE,
            "",
        ),
        (
            "supply_pressure_min_pa",
            "supply_pressure_min_pa = { min = 7.0e6, action = \"stop\" }",
            "min = 7.0e6",
            SINE,
            SAG,
        ),
        (
            "valve_command_abs_v",
            "valve_command_abs_v = { max = 9.5, action = \"indicate\" }",
            "max = 0.02",
            SINE,
            "",
        ),
        (
            "force_rate_abs_n_s",
            "force_rate_abs_n_s = { max = 2.0e6, action = \"indicate\" }",
            "max = 5000.0",
            SINE,
            "",
        ),
        // 1 N rms: the load cell's noise above 20 Hz (about 2 N) exceeds it for 0.25 s
        (
            "oscillation_rms_n",
            "oscillation_rms_n = { max = 20.0, action = \"indicate\" }",
            "max = 1.0",
            SINE,
            "",
        ),
    ]
}

#[test]
fn every_detector_trips_with_every_action() {
    let mut report = Vec::new();
    for (name, line, bound, dist, extra) in detectors() {
        for action in ["indicate", "hold", "stop", "estop"] {
            let case = format!("{name}-{action}");
            let bench = bench_with(
                &case,
                &[(
                    line,
                    &format!("{name} = {{ {bound}, action = \"{action}\" }}"),
                )],
            );
            let profile = format!("name = \"lim\"\n[[runs]]\n{dist}\nmode = \"none\"\n{extra}\n");
            let (o, out) = run_profile(&case, &profile, &["--bench", bench.to_str().unwrap()]);
            let stderr = String::from_utf8_lossy(&o.stderr);
            let ring = name == "oscillation_rms_n";
            if ring && action == "hold" {
                // a hold cannot end the loop's own ring: refused before anything moves
                assert_eq!(o.status.code(), Some(2), "{case}: {stderr}");
                assert!(
                    stderr.contains("`hold` cannot end a limit cycle"),
                    "{stderr}"
                );
                assert!(!out.join("manifest.json").exists());
                continue;
            }
            let m = json(&out.join("manifest.json"));
            let s = json(&out.join("summary.json"));
            let (run, entry) = (&m["runs"][0], &s["runs"][0]);
            let csv = Csv::read(&out.join(run["csv"].as_str().unwrap()));
            let marked: Vec<u64> = csv
                .rows
                .iter()
                .filter(|r| csv.get(r, "limit_tripped") == name)
                .map(|r| csv.get(r, "cycle").parse().unwrap())
                .collect();
            assert!(
                !marked.is_empty(),
                "{case}: the CSV names the detector\n{stderr}"
            );
            assert_eq!(csv.get(csv.rows.last().unwrap(), "phase"), "done", "{case}");
            match action {
                "indicate" => {
                    assert_eq!(o.status.code(), Some(0), "{case}: {stderr}");
                    let ind = &run["indications"][0];
                    assert_eq!(
                        ind["cause"],
                        serde_json::json!({ "kind": "limit", "detector": name }),
                        "{case}"
                    );
                    assert_eq!(ind["cycle"].as_u64(), marked.first().copied(), "{case}");
                    // indicating does not unscore a run, but a ring does
                    assert_eq!(entry["valid"], !ring, "{case}");
                    if ring {
                        assert_eq!(entry["invalid"]["kind"], "oscillation_limit", "{case}");
                    }
                }
                "hold" => {
                    let phases = csv.column("phase");
                    assert!(phases.contains(&"hold"), "{case}: a hold phase in the CSV");
                    let h = &run["holds"];
                    assert!(h["count"].as_u64().unwrap() >= 1, "{case}");
                    assert_eq!(
                        h["spans"][0]["by"],
                        serde_json::json!({ "by": "limit", "detector": name }),
                        "{case}"
                    );
                    assert_eq!(entry["valid"], false, "{case}: a held run is not scored");
                    assert!(entry["mean_enhancement_pct"].is_null());
                    if o.status.code() == Some(1) {
                        assert_eq!(run["trip"]["cause"]["kind"], "hold_timeout", "{case}");
                    }
                }
                _ => {
                    assert_eq!(o.status.code(), Some(1), "{case}: {stderr}");
                    let trip = &run["trip"];
                    assert_eq!(
                        trip["cause"],
                        serde_json::json!({ "kind": "limit", "detector": name }),
                        "{case}"
                    );
                    assert_eq!(trip["action"], action, "{case}");
                    let c = trip["cycle"].as_u64().unwrap();
                    assert!(marked.contains(&c), "{case}: the trip cycle is marked");
                    let after = csv.at(c);
                    if action == "estop" {
                        assert_eq!(csv.get(after, "phase"), "disable", "{case}");
                        assert_eq!(
                            (csv.get(after, "u_t_v"), csv.get(after, "u_d_v")),
                            ("0.0000000", "0.0000000"),
                            "{case}"
                        );
                    } else {
                        assert_eq!(csv.get(after, "phase"), "taper", "{case}");
                        let later = csv.at(c + 201);
                        assert_eq!(
                            (csv.get(later, "u_t_v"), csv.get(later, "u_d_v")),
                            ("0.0000000", "0.0000000"),
                            "{case}"
                        );
                    }
                    assert_eq!(entry["valid"], false, "{case}");
                }
            }
            report.push(format!(
                "{case}: exit {:?}, first marked at cycle {}",
                o.status.code(),
                marked[0]
            ));
        }
    }
    println!("{}", report.join("\n"));
}

/// The examples of issue #11: a profile could remove or blunt a limit. Now it cannot.
#[test]
fn a_profile_cannot_remove_a_bench_limit() {
    let base = format!("[[runs]]\n{STEP}\nmode = \"none\"\n");
    for (name, limits, setpoint, want) in [
        (
            "no-max",
            "force_abs_n = { action = \"stop\" }",
            "9500.0",
            "the set-point reaches 9500 N, beyond the force limit force_abs_n = 8000 N",
        ),
        (
            "nan-max",
            "force_abs_n = { max = nan, action = \"stop\" }",
            "100.0",
            "limits.force_abs_n.max: NaN is not a finite bound",
        ),
        (
            "only-min",
            "force_abs_n = { min = 0.0, action = \"stop\" }",
            "100.0",
            "`force_abs_n` is an upper limit: it takes `max`, not `min`",
        ),
    ] {
        let p = tmp(&format!("rm-{name}.toml"));
        std::fs::write(
            &p,
            format!("name = \"rm\"\n[defaults]\nforce_setpoint_n = {setpoint}\n[limits]\n{limits}\n{base}"),
        )
        .unwrap();
        let o = hivc(&["check", p.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(want),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    // an action without a bound keeps the bench's bound, with the stronger action
    let (o, out) = run_profile(
        "keep",
        &format!("name = \"keep\"\n[limits]\nforce_abs_n = {{ action = \"estop\" }}\n{base}"),
        &[],
    );
    assert!(o.status.success());
    let m = json(&out.join("manifest.json"));
    assert_eq!(
        m["limits"]["force_abs_n"],
        serde_json::json!({ "bound": 8000.0, "action": "estop" })
    );
}

/// `valve_command_abs_v` used to be checked against a literal 0: with 0.05 V and e-stop the
/// commands reached 0.18 V and nothing happened.
#[test]
fn the_valve_command_limit_watches_the_commands() {
    let (o, out) = run_profile(
        "valve-cmd",
        "name = \"vc\"\n[limits]\nvalve_command_abs_v = { max = 0.05, action = \"estop\" }\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 4.0, frequency_hz = 2.0, cycles = 6 }\nmode = \"compound\"\n",
        &[],
    );
    assert_eq!(o.status.code(), Some(1));
    let m = json(&out.join("manifest.json"));
    let trip = &m["runs"][0]["trip"];
    assert_eq!(trip["cause"]["detector"], "valve_command_abs_v");
    assert!(trip["value"].as_f64().unwrap() > 0.05);
    let csv = Csv::read(&csvs(&out)[0]);
    let worst = csv
        .numbers("u_d_v")
        .iter()
        .chain(&csv.numbers("u_t_v"))
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        worst <= 0.05,
        "no command above the limit was ever sent: {worst}"
    );
}
