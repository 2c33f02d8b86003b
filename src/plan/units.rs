//! Magnitudes that are valid but look like the wrong unit: a disturbance amplitude of a few
//! micrometres (an amplitude written in metres, `0.003` for 3 mm) or a step held for minutes
//! (a hold written in milliseconds). Warnings, not errors: a bench may mean them. Said once
//! per disturbance, with its first run.

use crate::plan::disturbance::Disturbance;
use crate::plan::profile::RunPlan;

/// Below this an amplitude is more likely metres than millimetres (10 µm: a few steps of
/// the position sensor, far below any compliance worth measuring).
pub const METRES_BELOW_MM: f64 = 0.01;
/// A step or ramp held longer than this is more likely milliseconds than seconds.
pub const MILLISECONDS_FROM_S: f64 = 100.0;

/// One warning per disturbance whose numbers look like another unit.
pub fn unit_warnings(plan: &RunPlan) -> Vec<String> {
    let mut out = Vec::new();
    let mut seen: Vec<String> = Vec::new();
    for r in &plan.runs {
        let label = r.disturbance.label();
        if seen.contains(&label) {
            continue;
        }
        seen.push(label);
        let at = format!("run {} ({})", r.index, r.name);
        if let Some(a) = r.disturbance.amplitude_mm()
            && a != 0.0
            && a.abs() < METRES_BELOW_MM
        {
            // in µm to the nanometre (0.007 mm is 7 µm, not 7.000000000000001)
            let um = (a * 1e6).round() / 1e3;
            out.push(format!(
                "{at}: amplitude_mm = {a} is {um} µm; if it was written in metres, {um} mm is meant"
            ));
        }
        // a CSV table says its unit in its header; its values may still be metres in x_mm
        let csv_peak_mm = match r.disturbance {
            Disturbance::Csv { .. } => Some(r.trajectory.peak_abs_m() * 1e3),
            _ => None,
        };
        if let Some(p) = csv_peak_mm.filter(|p| *p > 0.0 && *p < METRES_BELOW_MM) {
            let um = (p * 1e6).round() / 1e3;
            out.push(format!(
                "{at}: the table's position peaks at {um} µm; if its x_mm column holds metres, write the header t_s,x_m"
            ));
        }
        for (key, what, s) in seconds(&r.disturbance) {
            if s >= MILLISECONDS_FROM_S {
                out.push(format!(
                    "{at}: {key} = {s} is {:.1} min for the {what}; if it was written in milliseconds, {} s is meant",
                    s / 60.0,
                    (s * 1e3).round() / 1e6
                ));
            }
        }
    }
    out
}

/// A disturbance's durations as written (key, what it times, seconds).
fn seconds(d: &Disturbance) -> Vec<(&'static str, &'static str, f64)> {
    let leads = |i: Option<f64>, o: Option<f64>| {
        [("lead_in_s", "fade-in", i), ("lead_out_s", "fade-out", o)]
            .into_iter()
            .filter_map(|(k, w, v)| Some((k, w, v?)))
            .collect::<Vec<_>>()
    };
    match *d {
        Disturbance::Step { at_s, hold_s, .. } => {
            vec![
                ("at_s", "wait before the step", at_s),
                ("hold_s", "step's hold", hold_s),
            ]
        }
        Disturbance::Ramp {
            duration_s, hold_s, ..
        } => vec![
            ("duration_s", "ramp", duration_s),
            ("hold_s", "ramp's hold", hold_s),
        ],
        Disturbance::Sine {
            lead_in_s,
            lead_out_s,
            ..
        }
        | Disturbance::Chirp {
            lead_in_s,
            lead_out_s,
            ..
        }
        | Disturbance::Multisine {
            lead_in_s,
            lead_out_s,
            ..
        } => leads(lead_in_s, lead_out_s),
        Disturbance::Csv { .. } => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(disturbance: &str) -> RunPlan {
        let cfg = bench_config::BenchConfig::shipped();
        let text = format!(
            "name = \"u\"\n[[runs]]\ndisturbance = {disturbance}\nmode = \"none\"\n[[runs]]\ndisturbance = {disturbance}\nmode = \"gcf1\"\n"
        );
        crate::plan::profile::parse(&text, std::path::Path::new("u.toml"), &cfg).unwrap()
    }

    #[test]
    fn an_amplitude_in_metres_and_a_hold_in_milliseconds_are_said_once() {
        let w = unit_warnings(&plan(
            r#"{ type = "sine", amplitude_mm = 0.003, frequency_hz = 1.0, cycles = 2 }"#,
        ));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains(
                "amplitude_mm = 0.003 is 3 µm; if it was written in metres, 3 mm is meant"
            ),
            "{w:?}"
        );
        let w = unit_warnings(&plan(
            r#"{ type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 500.0 }"#,
        ));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains("hold_s = 500 is 8.3 min for the step's hold"),
            "{w:?}"
        );
        assert!(w[0].contains("0.5 s is meant"), "{w:?}");
        // no float noise in what is said
        let w = unit_warnings(&plan(
            r#"{ type = "sine", amplitude_mm = 0.007, frequency_hz = 1.0, cycles = 2 }"#,
        ));
        assert!(
            w[0].contains("is 7 µm; if it was written in metres, 7 mm is meant"),
            "{w:?}"
        );
        let w = unit_warnings(&plan(
            r#"{ type = "ramp", amplitude_mm = 1.0, duration_s = 0.2, hold_s = 300.3 }"#,
        ));
        assert!(
            w[0].contains("hold_s = 300.3 is 5.0 min for the ramp's hold")
                && w[0].contains("0.3003 s is meant"),
            "{w:?}"
        );
        // the other durations a person writes: a step's wait, a ramp's length, a fade
        for (d, want) in [
            (
                r#"{ type = "step", amplitude_mm = 1.0, at_s = 500.0, hold_s = 1.0 }"#,
                "at_s = 500 is 8.3 min for the wait before the step",
            ),
            (
                r#"{ type = "ramp", amplitude_mm = 1.0, duration_s = 200.0, hold_s = 0.0 }"#,
                "duration_s = 200 is 3.3 min for the ramp",
            ),
            (
                r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 2, lead_in_s = 1000.0 }"#,
                "lead_in_s = 1000 is 16.7 min for the fade-in; if it was written in milliseconds, 1 s is meant",
            ),
        ] {
            let w = unit_warnings(&plan(d));
            assert!(w.len() == 1 && w[0].contains(want), "{w:?}");
        }
        // ordinary numbers: nothing said
        assert!(
            unit_warnings(&plan(
                r#"{ type = "step", amplitude_mm = 0.5, at_s = 0.5, hold_s = 1.0 }"#,
            ))
            .is_empty()
        );
    }

    /// A table in metres under an `x_mm` header peaks at a few micrometres: said.
    #[test]
    fn a_table_of_metres_under_x_mm_is_said() {
        let dir = std::env::temp_dir().join(format!("hivc-units-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("t.csv"), "t_s,x_mm\n0,0\n1,0.002\n2,0\n").unwrap();
        let cfg = bench_config::BenchConfig::shipped();
        let text = "name = \"u\"\n[[runs]]\ndisturbance = { type = \"csv\", file = \"t.csv\" }\nmode = \"none\"\n";
        let plan = crate::plan::profile::parse(text, &dir.join("u.toml"), &cfg).unwrap();
        let w = unit_warnings(&plan);
        assert!(
            w.len() == 1 && w[0].contains("peaks at 2 µm") && w[0].contains("t_s,x_m"),
            "{w:?}"
        );
        let _ = std::fs::remove_dir_all(dir);
    }
}
