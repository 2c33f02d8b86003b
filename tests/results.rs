//! `results.csv`: summary.json flat, one row per run, read back by the `csv` crate and by
//! pandas (examples/results.py, in a venv CI makes from the package registry; set
//! HIVC_PYTHON to that interpreter, HIVC_REQUIRE_PANDAS=1 to fail instead of skip without
//! pandas).

use crate::common::*;

const PROFILE: &str = r#"name = "res"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [0.5, 2.0]
cycles = 2
mode = ["none", "gcf1", "compound"]
[[paper]]
disturbance = "sine"
amplitude_mm = 1.0
frequency_hz = 0.5
mode = "compound"
mean_pct = 74.4
peak_pct = 78.3
"#;

fn read_results(dir: &std::path::Path) -> (Vec<String>, Vec<csv::StringRecord>) {
    let mut r = csv::Reader::from_path(dir.join("results.csv")).unwrap();
    let header = r.headers().unwrap().iter().map(String::from).collect();
    (header, r.records().map(Result::unwrap).collect())
}

/// A summary value as results.csv writes it: JSON's digits, null empty.
fn cell(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

#[test]
fn results_csv_is_the_summary_one_row_per_run() {
    let (o, out) = run_profile("res", PROFILE, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_results(&out);
    let summary = json(&out.join("summary.json"));
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(rows.len(), runs.len());
    let col = |n: &str| {
        header
            .iter()
            .position(|h| h == n)
            .unwrap_or_else(|| panic!("no column {n}: {header:?}"))
    };
    for (row, run) in rows.iter().zip(runs) {
        for (c, v) in [
            ("index", &run["index"]),
            ("mode", &run["mode"]),
            ("disturbance_label", &run["disturbance_label"]),
            ("valid", &run["valid"]),
            ("mean_enhancement_pct", &run["mean_enhancement_pct"]),
            ("peak_enhancement_pct", &run["peak_enhancement_pct"]),
            ("mean_abs_error_n", &run["mean_abs_error_n"]),
            ("paper_mean_pct", &run["paper_mean_pct"]),
            ("z_sf_n_per_mm", &run["compliance"]["magnitude_n_per_mm"]),
            ("window_start_s", &run["window_s"][0]),
            ("csv", &run["csv"]),
        ] {
            assert_eq!(row[col(c)], cell(v), "run {} column {c}", run["index"]);
        }
        // a none run is its own baseline; a compensated one names the none run it used
        match run["mode"].as_str().unwrap() {
            "none" => {
                assert_eq!(&row[col("baseline")], "itself");
                assert_eq!(&row[col("mean_enhancement_pct")], "");
            }
            _ => {
                assert_eq!(&row[col("baseline")], "used");
                let base: usize = row[col("baseline_index")].parse().unwrap();
                assert_eq!(runs[base - 1]["mode"], "none");
                assert_eq!(
                    runs[base - 1]["disturbance_label"],
                    run["disturbance_label"]
                );
            }
        }
    }
}

/// The interpreter with pandas, or why there is none.
fn python_with_pandas() -> Result<String, String> {
    let py = std::env::var("HIVC_PYTHON").unwrap_or_else(|_| "python3".into());
    let o = std::process::Command::new(&py)
        .args(["-c", "import pandas, matplotlib"])
        .output()
        .map_err(|e| format!("{py}: {e}"))?;
    if o.status.success() {
        Ok(py)
    } else {
        Err(String::from_utf8_lossy(&o.stderr).trim().to_string())
    }
}

#[test]
fn the_pandas_example_loads_a_campaign_and_redraws_its_bars() {
    let py = match python_with_pandas() {
        Ok(py) => py,
        Err(why) => {
            assert!(
                std::env::var("HIVC_REQUIRE_PANDAS").is_err(),
                "HIVC_REQUIRE_PANDAS is set but pandas is missing: {why}"
            );
            eprintln!(
                "skipped: no pandas (pip install -r examples/requirements.txt; HIVC_PYTHON): {why}"
            );
            return;
        }
    };
    let (o, out) = run_profile("res-pd", PROFILE, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let png = out.join("bars-from-pandas.png");
    let o = std::process::Command::new(&py)
        .arg(repo("examples/results.py"))
        .arg(&out)
        .arg("--out")
        .arg(&png)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.starts_with("6 runs, 0 invalid"), "{text}");
    // pandas' table holds summary.json's ratios (to its one decimal)
    let summary = json(&out.join("summary.json"));
    let mean_table: Vec<&str> = text
        .split("mean enhancement (%):")
        .nth(1)
        .unwrap()
        .split("peak enhancement")
        .next()
        .unwrap()
        .lines()
        .collect();
    for run in summary["runs"].as_array().unwrap() {
        let Some(v) = run["mean_enhancement_pct"].as_f64() else {
            continue;
        };
        let label = run["disturbance_label"].as_str().unwrap();
        let line = mean_table
            .iter()
            .find(|l| l.starts_with(label))
            .unwrap_or_else(|| panic!("{label} not in {mean_table:?}"));
        let near = line
            .split_whitespace()
            .skip(1)
            .filter_map(|x| x.parse::<f64>().ok())
            .any(|x| (x - v).abs() <= 0.051);
        assert!(near, "{v} ({label} {}) not in `{line}`", run["mode"]);
    }
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000);
    // not a campaign: a plain error
    let o = std::process::Command::new(&py)
        .arg(repo("examples/results.py"))
        .arg(tmp("res-nothing-here"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no results.csv"));
}
