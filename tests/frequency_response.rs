//! The dynamic compliance Z_sf = ΔF / X_L in `frequency_response.csv`: a stepped sine by
//! lock-in, a chirp and a multisine by H1 with Welch averaging and coherence; checked against
//! the run's own mean error, against each other, against the linearised model beside them
//! and against what the bench's physics says of it (velocity-driven: |Z| ∝ f, phase +90°).

use crate::common::*;

const PROFILE: &str = r#"name = "fr"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [0.5, 1.0, 2.0]
cycles = 3
mode = ["none", "compound"]
"#;

/// A row of `frequency_response.csv` by column name.
struct Response(Csv);

impl Response {
    fn read(out: &std::path::Path) -> Self {
        Self(Csv::read(&out.join("frequency_response.csv")))
    }

    /// `col` of every row of `mode` and `method`, by frequency.
    fn curve(&self, mode: &str, method: &str, col: &str) -> Vec<(f64, f64)> {
        let (m, me, f, c) = (
            self.0.col("mode"),
            self.0.col("method"),
            self.0.col("frequency_hz"),
            self.0.col(col),
        );
        self.0
            .rows
            .iter()
            .filter(|r| r[m] == mode && r[me] == method)
            .map(|r| (r[f].parse().unwrap(), r[c].parse().unwrap_or(f64::NAN)))
            .collect()
    }

    fn at(&self, mode: &str, method: &str, col: &str, f_hz: f64) -> f64 {
        self.curve(mode, method, col)
            .into_iter()
            .find(|(f, _)| (f - f_hz).abs() < 1e-9)
            .unwrap_or_else(|| panic!("{mode} {method} {f_hz} Hz"))
            .1
    }
}

fn db(a: f64, b: f64) -> f64 {
    20.0 * (a / b).log10()
}

#[test]
fn a_stepped_sine_gives_the_compliance_per_frequency_and_mode() {
    let (o, out) = run_profile("fr", PROFILE, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = Response::read(&out);
    assert_eq!(r.0.header.len(), 14, "{:?}", r.0.header);
    assert_eq!(r.0.rows.len(), 6);
    let summary = json(&out.join("summary.json"));
    for f in [0.5, 1.0, 2.0] {
        let z = r.at("none", "stepped_sine", "z_n_per_mm", f);
        let phase = r.at("none", "stepped_sine", "phase_deg", f);
        let fraction = r.at("none", "stepped_sine", "harmonic_fraction", f);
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
        let compound = r.at("compound", "stepped_sine", "z_n_per_mm", f);
        assert!(compound < z, "{f} Hz: compound {compound} vs none {z}");
        let enh = r.at("compound", "stepped_sine", "enhancement_pct", f);
        assert!(enh > 20.0, "{f} Hz: enhancement {enh}");
        // the linearised model beside each measurement: within 1 dB without compensation;
        // with the adaptive parts at their bounds, the compound model is the least compliance
        // the compound can reach, so the measurement lies at or above it (within 2 dB)
        let model = |mode| r.at(mode, "stepped_sine", "model_z_n_per_mm", f);
        assert!(
            db(z, model("none")).abs() < 1.0,
            "{f} Hz: {z} vs model {}",
            model("none")
        );
        let above = db(compound, model("compound"));
        assert!(
            (-0.5..2.0).contains(&above),
            "{f} Hz: compound {compound} vs model {}",
            model("compound")
        );
    }
    let ratio = r.at("none", "stepped_sine", "z_n_per_mm", 2.0)
        / r.at("none", "stepped_sine", "z_n_per_mm", 0.5);
    assert!(
        (3.0..5.0).contains(&ratio),
        "|Z| grows with the disturbance speed: {ratio}"
    );
    // the summary carries the same estimate per run
    assert!(summary["runs"][0]["compliance"]["magnitude_n_per_mm"].is_number());
}

const BROADBAND: &str = r#"name = "bb"
[[runs]]
disturbance = { type = "chirp", amplitude_mm = 1.0, f0_hz = 0.5, f1_hz = 3.0, duration_s = 40.0 }
mode = "none"
[[runs]]
disturbance = { type = "chirp", amplitude_mm = 1.0, f0_hz = 0.5, f1_hz = 3.0, duration_s = 40.0 }
mode = "gcf1"
[[runs]]
disturbance = { type = "multisine", amplitude_mm = 1.0, frequencies_hz = [0.7, 1.0, 1.5, 2.0, 2.5], periods = 3 }
mode = "none"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [0.7, 1.0, 1.5, 2.0, 2.5]
cycles = 3
mode = ["none", "gcf1"]
"#;

/// Linear interpolation of a curve at `f` (log frequency).
fn interp(c: &[(f64, f64)], f: f64) -> f64 {
    let i = c.iter().position(|p| p.0 >= f).expect("inside the band");
    if i == 0 {
        return c[0].1;
    }
    let ((f0, z0), (f1, z1)) = (c[i - 1], c[i]);
    let t = (f.ln() - f0.ln()) / (f1.ln() - f0.ln());
    z0 + t * (z1 - z0)
}

/// The three methods measure one thing: over the band where the chirp is coherent the chirp's
/// and the multisine's |Z| are within 1 dB of the stepped sine's, in both modes; the chirp's
/// enhancement per frequency follows the stepped sine's; the coherence is near 1.
#[test]
fn stepped_sine_chirp_and_multisine_agree_within_a_decibel() {
    let (o, out) = run_profile("bb", BROADBAND, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = Response::read(&out);
    for mode in ["none", "gcf1"] {
        let chirp = r.curve(mode, "chirp", "z_n_per_mm");
        let coherence = r.curve(mode, "chirp", "coherence");
        assert!(chirp.len() >= 10, "{mode}: {chirp:?}");
        let (lo, hi) = (chirp[0].0, chirp[chirp.len() - 1].0);
        assert!(
            lo < 0.8 && hi > 2.6,
            "the band the segments sweep: {lo}..{hi}"
        );
        assert!(
            coherence.iter().all(|c| c.1 > 0.95),
            "{mode}: {coherence:?}"
        );
        for f in [1.0, 1.5, 2.0, 2.5] {
            let stepped = r.at(mode, "stepped_sine", "z_n_per_mm", f);
            let c = interp(&chirp, f);
            assert!(
                db(c, stepped).abs() < 1.0,
                "{mode} {f} Hz: chirp {c} vs stepped {stepped}"
            );
        }
    }
    for f in [0.7, 1.0, 1.5, 2.0, 2.5] {
        let stepped = r.at("none", "stepped_sine", "z_n_per_mm", f);
        let multi = r.at("none", "multisine", "z_n_per_mm", f);
        assert!(
            db(multi, stepped).abs() < 1.0,
            "{f} Hz: multisine {multi} vs stepped {stepped}"
        );
        assert!(r.at("none", "multisine", "coherence", f) > 0.99);
        let model = r.at("none", "multisine", "model_z_n_per_mm", f);
        assert!(
            db(multi, model).abs() < 1.0,
            "{f} Hz: multisine {multi} vs model {model}"
        );
    }
    let enh = r.curve("gcf1", "chirp", "enhancement_pct");
    let stepped_enh = r.at("gcf1", "stepped_sine", "enhancement_pct", 1.0);
    let chirp_enh = interp(&enh, 1.0);
    assert!(
        (chirp_enh - stepped_enh).abs() < 10.0,
        "{chirp_enh} vs {stepped_enh}"
    );
}

/// A multisine's lines must sit on its period's grid, and it needs a period for the
/// transient and one to analyse; a chirp's window must fit the samples H1 keeps.
#[test]
fn broadband_profiles_are_checked() {
    let cases = [
        (
            r#"{ type = "multisine", amplitude_mm = 1.0, frequencies_hz = [0.5, 0.55], periods = 3 }"#,
            "frequencies_hz[#2]: 0.55 Hz is not a whole multiple of 1/period_s = 0.1 Hz",
        ),
        (
            r#"{ type = "multisine", amplitude_mm = 1.0, frequencies_hz = [1.0], periods = 1 }"#,
            "periods must be at least 2",
        ),
        (
            r#"{ type = "multisine", amplitude_mm = 1.0, frequencies_hz = [2.0, 1.0], periods = 3 }"#,
            "frequencies must increase",
        ),
        (
            r#"{ type = "multisine", amplitude_mm = 1.0, frequencies_hz = [], periods = 3 }"#,
            "a multisine needs 1 to 64 frequencies, got 0",
        ),
        (
            r#"{ type = "multisine", amplitude_mm = 1.0, frequencies_hz = [1.0], period_s = 1.0005, periods = 3 }"#,
            "period_s = 1.0005 s is not a whole number of loop cycles",
        ),
        (
            r#"{ type = "chirp", amplitude_mm = 1.0, f0_hz = 0.5, f1_hz = 3.0, duration_s = 5000.0 }"#,
            "a frequency response keeps at most 4000000",
        ),
    ];
    for (d, want) in cases {
        let text = format!("name = \"x\"\n[[runs]]\ndisturbance = {d}\nmode = \"none\"\n");
        let p = tmp("bb-check").join("p.toml");
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
        let o = hivc(&["check", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{d}: {err}");
        assert!(err.contains(want), "{d}: {err}");
    }
}
