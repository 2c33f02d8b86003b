//! `results.csv`: summary.json flattened, one row per run, for a spreadsheet or pandas
//! (`pd.read_csv("results.csv")`). Units are in the column names; an absent value (an
//! invalid run's ratio, a step's frequency) is an empty cell, never 0. Numbers are
//! summary.json's, digit for digit. Written beside summary.json whenever it is, by a
//! campaign and by `merge`, from the same runs, so the two never disagree.

use serde_json::Value;

/// A cell from a run of summary.json: a number or text as written there, an absent value
/// (null, missing) empty.
fn plain(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        other => other.to_string(),
    }
}

type Cell = fn(&Value) -> String;

/// The columns, in order, with how each is read off a run of summary.json (docs/campaigns.md
/// says what each means).
const COLUMNS: &[(&str, Cell)] = &[
    ("index", |r| plain(&r["index"])),
    ("name", |r| plain(&r["name"])),
    ("disturbance", |r| plain(&r["disturbance"])),
    ("disturbance_label", |r| plain(&r["disturbance_label"])),
    ("amplitude_mm", |r| plain(&r["amplitude_mm"])),
    ("frequency_hz", |r| plain(&r["frequency_hz"])),
    ("mode", |r| plain(&r["mode"])),
    ("repetition", |r| plain(&r["repetition"])),
    // the force set-point: a constant, or a sine's offset with its amplitude and frequency
    ("force_setpoint_n", |r| match &r["force_setpoint_n"] {
        Value::Object(o) => o.get("offset_n").map_or(String::new(), plain),
        v => plain(v),
    }),
    ("force_setpoint_amplitude_n", |r| {
        plain(&r["force_setpoint_n"]["amplitude_n"])
    }),
    ("force_setpoint_frequency_hz", |r| {
        plain(&r["force_setpoint_n"]["frequency_hz"])
    }),
    // `key=factor` pairs joined by `;` (empty: the nominal plant)
    ("plant_overrides", |r| {
        r["plant_overrides"].as_object().map_or(String::new(), |o| {
            o.iter()
                .map(|(k, v)| format!("{k}={}", plain(v)))
                .collect::<Vec<_>>()
                .join(";")
        })
    }),
    ("outcome", |r| plain(&r["outcome"])),
    ("valid", |r| plain(&r["valid"])),
    // why the ratios are absent, in the report's words (empty when they are there)
    ("validity", |r| plain(&r["validity_text"])),
    ("invalid_kind", |r| plain(&r["invalid"]["kind"])),
    ("reason", |r| plain(&r["reason"])),
    ("mean_abs_error_n", |r| plain(&r["mean_abs_error_n"])),
    ("peak_abs_error_n", |r| plain(&r["peak_abs_error_n"])),
    ("tail_pp_n", |r| plain(&r["tail_pp_n"])),
    ("mean_enhancement_pct", |r| {
        plain(&r["mean_enhancement_pct"])
    }),
    ("peak_enhancement_pct", |r| {
        plain(&r["peak_enhancement_pct"])
    }),
    ("paper_mean_pct", |r| plain(&r["paper_mean_pct"])),
    ("paper_peak_pct", |r| plain(&r["paper_peak_pct"])),
    // `itself` (a none run), `used`, `missing` or `invalid`; the none run's index
    ("baseline", |r| plain(&r["baseline"]["kind"])),
    ("baseline_index", |r| plain(&r["baseline"]["index"])),
    ("z_sf_frequency_hz", |r| {
        plain(&r["compliance"]["frequency_hz"])
    }),
    ("z_sf_n_per_mm", |r| {
        plain(&r["compliance"]["magnitude_n_per_mm"])
    }),
    ("z_sf_phase_deg", |r| plain(&r["compliance"]["phase_deg"])),
    ("harmonic_fraction", |r| {
        plain(&r["compliance"]["harmonic_fraction"])
    }),
    ("model_z_sf_n_per_mm", |r| {
        plain(&r["compliance"]["model"]["magnitude_n_per_mm"])
    }),
    ("model_z_sf_phase_deg", |r| {
        plain(&r["compliance"]["model"]["phase_deg"])
    }),
    ("window_start_s", |r| plain(&r["window_s"][0])),
    ("window_end_s", |r| plain(&r["window_s"][1])),
    ("window_samples", |r| plain(&r["window_samples"])),
    ("cycles", |r| plain(&r["loop"]["cycles"])),
    ("overruns", |r| plain(&r["loop"]["overruns"])),
    ("missed_periods", |r| plain(&r["loop"]["missed_periods"])),
    ("lateness_p99_us", |r| {
        plain(&r["loop"]["lateness_us"]["p99_us"])
    }),
    ("compute_p99_us", |r| {
        plain(&r["loop"]["compute_us"]["p99_us"])
    }),
    ("csv", |r| plain(&r["csv"])),
];

/// The column names, in order.
pub fn header() -> Vec<&'static str> {
    COLUMNS.iter().map(|(n, _)| *n).collect()
}

/// The file's bytes for summary.json's `runs`: a header and a row per run, in order (a
/// header alone for none).
pub fn results_csv(runs: &[Value]) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header())?;
    for r in runs {
        w.write_record(COLUMNS.iter().map(|(_, cell)| cell(r)))?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::summary::fixtures;
    use crate::rt::control::Mode;
    use crate::rt::cycle::Outcome;

    #[test]
    fn a_row_per_run_under_the_header_and_absent_values_empty() {
        let entries = crate::output::summary::score(&[
            fixtures::finished(0, Mode::None, Outcome::Completed, 10.0, 1000),
            fixtures::finished(1, Mode::Gcf1, Outcome::Completed, 5.0, 1000),
            fixtures::finished(2, Mode::Gcf1, Outcome::Aborted, 5.0, 10),
        ]);
        let runs: Vec<Value> = entries
            .iter()
            .map(|e| serde_json::to_value(e).unwrap())
            .collect();
        let bytes = results_csv(&runs).unwrap();
        let mut r = csv::Reader::from_reader(bytes.as_slice());
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(header, super::header());
        let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), 3);
        let col = |name: &str| super::header().iter().position(|h| *h == name).unwrap();
        // the none run is its own baseline and has no ratio (empty, not 0)
        assert_eq!(&rows[0][col("baseline")], "itself");
        assert_eq!(&rows[0][col("mean_enhancement_pct")], "");
        assert_eq!(&rows[0][col("baseline_index")], "");
        // the gcf1 run: half the none run's mean error is +50 %, against run 0
        assert_eq!(&rows[1][col("mode")], "gcf1");
        assert_eq!(&rows[1][col("baseline")], "used");
        assert_eq!(&rows[1][col("baseline_index")], "0");
        let pct: f64 = rows[1][col("mean_enhancement_pct")].parse().unwrap();
        assert!((pct - 50.0).abs() < 1e-9, "{pct}");
        assert_eq!(&rows[1][col("valid")], "true");
        // an aborted run: invalid, said why, no ratio
        assert_eq!(&rows[2][col("valid")], "false");
        assert_eq!(&rows[2][col("outcome")], "aborted");
        assert!(
            rows[2][col("validity")].contains("aborted"),
            "{:?}",
            rows[2]
        );
        assert_eq!(&rows[2][col("mean_enhancement_pct")], "");
    }

    #[test]
    fn an_empty_campaign_still_has_the_columns() {
        let bytes = results_csv(&[]).unwrap();
        assert_eq!(
            String::from_utf8(bytes).unwrap().trim_end(),
            super::header().join(",")
        );
    }
}
