//! Runs start and end quietly (issue #23, point 5): a sine fades out after its window as it
//! faded in, so the disturbance rod comes to rest and no force transient closes the log.
//! Without the lead-out the run stopped at full velocity (at 4 mm and 2 Hz, 50 mm/s): the
//! position loop then pulled the rod to a halt and the force swung by ~760 N.

use crate::common::*;

const SINE: &str = r#"type = "sine", amplitude_mm = 4.0, frequency_hz = 2.0, cycles = 4"#;

/// The force's peak-to-peak from the disturbance's end to the end of the log, and over the
/// window.
fn swings(log: &Csv) -> (f64, f64) {
    let force = log.numbers("force_n");
    let window = log.column("window");
    let phase = log.column("phase");
    let end = phase.iter().rposition(|p| *p == "disturbance").unwrap();
    let last = window.iter().rposition(|w| *w == "true").unwrap();
    let first = window.iter().position(|w| *w == "true").unwrap();
    let pp = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    (pp(&force[end..]), pp(&force[first..=last]))
}

#[test]
fn a_sine_fades_out_after_its_window_and_the_run_ends_at_rest() {
    let profile = format!(
        r#"name = "ends"
[[runs]]
disturbance = {{ {SINE} }}
mode = "none"
[[runs]]
disturbance = {{ {SINE}, lead_out_s = 0.0 }}
mode = "none"
"#
    );
    let (o, dir) = run_profile("run-ends", &profile, &["--lockstep"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let logs = csvs(&dir);
    let (faded, abrupt) = (Csv::read(&logs[0]), Csv::read(&logs[1]));
    // the rod is brought to rest by the reference itself: the last disturbance row is at 0
    let phase = faded.column("phase");
    let end = phase.iter().rposition(|p| *p == "disturbance").unwrap();
    let x_ref = faded.numbers("x_d_ref_m");
    assert!(x_ref[end].abs() < 1e-8, "x_d_ref at the end {}", x_ref[end]);
    let (after, during) = swings(&faded);
    assert!(
        after < 0.1 * during,
        "after the disturbance the force swings {after:.1} N (window {during:.1} N)"
    );
    // the contrast: without the lead-out the end is the old transient
    let (after_abrupt, during_abrupt) = swings(&abrupt);
    assert!(
        after_abrupt > 0.5 * during_abrupt,
        "{after_abrupt:.1} N against {during_abrupt:.1} N"
    );
    // the lead-out is never evaluated: both runs score the same window to the bit
    let s = json(&dir.join("summary.json"));
    let r = s["runs"].as_array().unwrap();
    for k in ["mean_abs_error_n", "peak_abs_error_n", "window_samples"] {
        assert_eq!(r[0][k], r[1][k], "{k}");
    }
    assert!(r[0]["valid"] == true && r[1]["valid"] == true);
    let _ = std::fs::remove_dir_all(dir);
}
