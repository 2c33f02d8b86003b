//! `--csv full | every:N | none` and `--gzip` (issue #13): the summary's metrics are the same
//! whatever is written; `every:N` keeps every N-th cycle, the last row and every row where a
//! limit was outside its bound; gzip holds exactly the plain CSV's bytes; `none` writes none.

use std::io::Read;

use crate::common::*;

const PROFILE: &str = r#"name = "csvopt"
seed = 2
[defaults]
force_setpoint_n = 0.0
settle_s = 0.2
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.4 }
mode = "none"
[[runs]]
disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 2.0, cycles = 3 }
mode = "own_motion_ff"
"#;

fn metrics(dir: &std::path::Path) -> Vec<(f64, f64, bool)> {
    json(&dir.join("summary.json"))["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["mean_abs_error_n"].as_f64().unwrap(),
                e["peak_abs_error_n"].as_f64().unwrap(),
                e["valid"].as_bool().unwrap(),
            )
        })
        .collect()
}

fn gunzip(p: &std::path::Path) -> Vec<u8> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(p).unwrap())
        .read_to_end(&mut out)
        .unwrap();
    out
}

#[test]
fn every_option_keeps_the_metrics_and_writes_what_it_says() {
    let (o, full) = run_profile("csv-full", PROFILE, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, every) = run_profile("csv-every", PROFILE, &["--csv", "every:10"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, none) = run_profile("csv-none", PROFILE, &["--csv", "none"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, gz) = run_profile("csv-gz", PROFILE, &["--gzip"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = metrics(&full);
    for d in [&every, &none, &gz] {
        assert_eq!(metrics(d), m, "{}", d.display());
    }
    assert!(csvs(&none).is_empty());
    assert!(json(&none.join("summary.json"))["runs"][0]["csv"].is_null());
    for name in [
        "run-001-step-1mm-none",
        "run-002-sine-2mm-2hz-own_motion_ff",
    ] {
        let plain = std::fs::read(full.join(format!("{name}.csv"))).unwrap();
        assert_eq!(gunzip(&gz.join(format!("{name}.csv.gz"))), plain, "{name}");
        let all = Csv::read(&full.join(format!("{name}.csv")));
        let some = Csv::read(&every.join(format!("{name}.csv")));
        let cycles: Vec<u64> = some
            .column("cycle")
            .iter()
            .map(|c| c.parse().unwrap())
            .collect();
        let last = all.column("cycle").last().unwrap().parse::<u64>().unwrap();
        let want: Vec<u64> = (0..=last).filter(|c| c % 10 == 0 || *c == last).collect();
        assert_eq!(cycles, want, "{name}");
        // the kept rows are the full CSV's rows, byte for byte
        let full_text = String::from_utf8(plain).unwrap();
        let some_text = std::fs::read_to_string(every.join(format!("{name}.csv"))).unwrap();
        for line in some_text.lines() {
            assert!(full_text.lines().any(|l| l == line), "{line}");
        }
    }
    let m = json(&gz.join("manifest.json"));
    assert_eq!(m["csv"]["gzip"], true);
    assert_eq!(
        m["runs"][1]["csv"],
        "run-002-sine-2mm-2hz-own_motion_ff.csv.gz"
    );
}

#[test]
fn bad_csv_options_are_refused() {
    for bad in [
        "every:0",
        "every:x",
        "sometimes",
        "every:-3",
        "every:1000001",
    ] {
        let (o, dir) = run_profile(
            &format!("csv-bad-{}", bad.replace(':', "")),
            PROFILE,
            &["--csv", bad],
        );
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(!dir.exists(), "{bad} created {}", dir.display());
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("--csv takes"),
            "{bad}"
        );
    }
}

/// SIGKILL during a real-time gzip run: what was sync-flushed (every 1000 rows) decodes, in
/// whole rows of the header's width.
#[test]
fn sigkill_leaves_a_readable_gzip_csv() {
    let out = tmp("csv-gz-kill");
    let _ = std::fs::remove_dir_all(&out);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "run",
            "bench-profiles/smoke.toml",
            "--realtime",
            "--gzip",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(3500));
    child.kill().unwrap();
    child.wait().unwrap();
    let gz = out.join("run-001-sine-2mm-1hz-none.csv.gz");
    let mut text = Vec::new();
    // the stream ends without its trailer: read what decodes
    let _ = flate2::read::GzDecoder::new(std::fs::File::open(&gz).unwrap()).read_to_end(&mut text);
    let text = String::from_utf8_lossy(&text);
    let mut lines = text.lines();
    let width = lines.next().expect("a header").split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert!(rows.len() >= 1000, "{} rows", rows.len());
    // everything up to the last sync flush is whole; a partly written block after it may
    // decode into a torn last row, which is not promised. The last row read is not counted:
    // torn at a multiple of 1000 rows, it once made the whole-rows bound include it.
    let flushed = (rows.len() - 1) / 1000 * 1000;
    assert!(
        rows[..flushed]
            .iter()
            .all(|r| r.split(',').count() == width)
    );
}
