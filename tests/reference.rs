//! docs/reference.md is what `hivc-bench schema` makes from the code: a field added, renamed
//! or re-documented without regenerating the page fails here
//! (`cargo run --release -- schema > docs/reference.md`).

use crate::common::*;

#[test]
fn the_reference_page_is_what_the_code_makes() {
    let o = hivc(&["schema"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let made = String::from_utf8(o.stdout).unwrap();
    let page = std::fs::read_to_string(repo("docs/reference.md")).unwrap();
    assert!(
        made == page,
        "docs/reference.md differs from `hivc-bench schema`; regenerate it with `cargo run --release -- schema > docs/reference.md`"
    );
    for field in [
        "`runs[].disturbance{type = \"multisine\"}.frequencies_hz`",
        "`force_loop.kp`",
        "`tested.cylinder.c_ip_m3_s_pa`",
    ] {
        assert!(page.contains(field), "{field}");
    }
}

/// Before the ramp no force is commanded (valves not yet enabled): the log's reference is
/// 0 N there, so a 1 kN set-point shows no 1000 N "error" during start-up; the ramp then
/// takes the reference from the force at rest to the set-point.
#[test]
fn the_reference_during_start_up_is_what_is_commanded() {
    let profile = "name = \"sp\"\n[defaults]\nsettle_s = 0.5\nforce_setpoint_n = 1000.0\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }\nmode = \"none\"\n";
    let (o, out) = run_profile("ref-startup", profile, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = Csv::read(&out.join(&file_names(&out, ".csv")[0]));
    let (phase, r, e) = (
        csv.col("phase"),
        csv.col("force_ref_n"),
        csv.col("force_error_n"),
    );
    let mut before_ramp = 0;
    for row in &csv.rows {
        if matches!(row[phase].as_str(), "startup" | "check" | "enable") {
            before_ramp += 1;
            assert_eq!(row[r], "0.000", "{row:?}");
            // at rest: the load cell's noise only (2 N sigma), no set-point in the error
            assert!(row[e].parse::<f64>().unwrap().abs() < 20.0, "{row:?}");
        }
    }
    assert!(before_ramp > 5);
    let ramp: Vec<f64> = csv
        .rows
        .iter()
        .filter(|row| row[phase] == "ramp")
        .map(|row| row[r].parse().unwrap())
        .collect();
    assert!(
        ramp[0].abs() < 20.0 && *ramp.last().unwrap() > 990.0,
        "{ramp:?}"
    );
}
