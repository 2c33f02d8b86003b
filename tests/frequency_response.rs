//! The dynamic compliance Z_sf = ΔF / X_L at each sine run's frequency (stepped sine: a
//! matrix of sine frequencies), by lock-in over the evaluation window, in
//! `frequency_response.csv`; checked against the run's own mean error and against what the
//! bench's physics says of it (velocity-driven: |Z| ∝ f, phase near +90°).

mod common;
use common::*;

const PROFILE: &str = r#"name = "fr"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [0.5, 1.0, 2.0]
cycles = 3
mode = ["none", "compound"]
"#;

#[test]
fn a_stepped_sine_gives_the_compliance_per_frequency_and_mode() {
    let (o, out) = run_profile("fr", PROFILE, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(out.join("frequency_response.csv")).unwrap();
    let rows: Vec<Vec<String>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 6, "{text}");
    let get = |mode: &str, f: f64| -> Vec<f64> {
        let r = rows
            .iter()
            .find(|r| r[0] == mode && r[2].parse::<f64>().unwrap() == f)
            .unwrap_or_else(|| panic!("{mode} {f}: {text}"));
        r[3..]
            .iter()
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect()
    };
    let summary = json(&out.join("summary.json"));
    for f in [0.5, 1.0, 2.0] {
        let none = get("none", f);
        let (z, phase, fraction) = (none[0], none[2], none[3]);
        assert!((phase - 90.0).abs() < 15.0, "{f} Hz: phase {phase}");
        assert!(fraction > 0.9, "{f} Hz: {fraction}");
        // a sinusoidal error of amplitude |Z|·A has a mean |e| of 2/π of it
        let run = summary["runs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["mode"] == "none" && r["frequency_hz"] == f)
            .unwrap();
        let mean = run["mean_abs_error_n"].as_f64().unwrap();
        let predicted = z * 1.0 * 2.0 / std::f64::consts::PI;
        assert!(
            (predicted / mean - 1.0).abs() < 0.1,
            "{f} Hz: {predicted} vs {mean}"
        );
        let compound = get("compound", f);
        assert!(
            compound[0] < z,
            "{f} Hz: compound {} vs none {z}",
            compound[0]
        );
        assert!(compound[4] > 20.0, "{f} Hz: enhancement {}", compound[4]);
    }
    let ratio = get("none", 2.0)[0] / get("none", 0.5)[0];
    assert!(
        (3.0..5.0).contains(&ratio),
        "|Z| grows with the disturbance speed: {ratio}"
    );
    // the summary carries the same estimate per run
    assert!(summary["runs"][0]["compliance"]["magnitude_n_per_mm"].is_number());
}
