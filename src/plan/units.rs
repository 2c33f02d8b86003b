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
        let hold = match r.disturbance {
            Disturbance::Step { hold_s, .. } => Some(("step", hold_s)),
            Disturbance::Ramp { hold_s, .. } => Some(("ramp", hold_s)),
            _ => None,
        };
        if let Some((what, h)) = hold.filter(|h| h.1 >= MILLISECONDS_FROM_S) {
            out.push(format!(
                "{at}: hold_s = {h} holds the {what} for {:.1} min; if it was written in milliseconds, {} s is meant",
                h / 60.0,
                (h * 1e3).round() / 1e6
            ));
        }
    }
    out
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
            w[0].contains("hold_s = 500 holds the step for 8.3 min"),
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
            w[0].contains("holds the ramp for 5.0 min") && w[0].contains("0.3003 s is meant"),
            "{w:?}"
        );
        // ordinary numbers: nothing said
        assert!(
            unit_warnings(&plan(
                r#"{ type = "step", amplitude_mm = 0.5, at_s = 0.5, hold_s = 1.0 }"#,
            ))
            .is_empty()
        );
    }
}
