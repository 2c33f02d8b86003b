//! `identify DIR... --out plant.toml`: the plant fitted to recorded runs. The recordings
//! are the shipped identification profile played on a plant moved away from the shipped
//! one by known factors (the truth is that plant file, which identify never sees); the
//! expectations are those factors, not anything identify computes.

use crate::common::*;

/// The moved plant: (section, key, factor) on the shipped plant.toml.
const MOVES: [(&str, &str, f64); 8] = [
    ("[tested.valve]", "k_sv_m_per_v", 1.2),
    ("[disturbance.valve]", "k_sv_m_per_v", 0.8),
    ("[tested.valve]", "omega_rad_s", 0.85),
    ("[fluid]", "beta_e_pa", 0.75),
    ("[coupling]", "k_n_m", 1.25),
    ("[tested.friction]", "coulomb_n", 1.3),
    ("[tested.friction]", "static_n", 1.3),
    ("[disturbance.cylinder]", "c_ip_m3_s_pa", 1.3),
];

/// The shipped plant.toml with `moves` applied, each `key = value` line under its section.
fn moved_plant(name: &str, moves: &[(&str, &str, f64)]) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    let mut out = Vec::new();
    let mut section = String::new();
    for line in text.lines() {
        if line.starts_with('[') {
            section = line.trim().to_string();
        }
        let key = line.split('=').next().unwrap_or("").trim();
        match moves.iter().find(|(s, k, _)| *s == section && *k == key) {
            Some((_, k, f)) => {
                let v: f64 = line
                    .split('=')
                    .nth(1)
                    .unwrap()
                    .split('#')
                    .next()
                    .unwrap()
                    .trim()
                    .parse()
                    .unwrap();
                out.push(format!("{k} = {:e}", v * f));
            }
            None => out.push(line.to_string()),
        }
    }
    let path = tmp(&format!("{name}.toml"));
    std::fs::write(&path, out.join("\n") + "\n").unwrap();
    path
}

/// The shipped value of `key` under `section`, times its move.
fn truth(section: &str, key: &str) -> f64 {
    let text = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    let mut in_section = false;
    for line in text.lines() {
        if line.starts_with('[') {
            in_section = line.trim() == section;
        } else if in_section && line.split('=').next().unwrap_or("").trim() == key {
            let v: f64 = line
                .split('=')
                .nth(1)
                .unwrap()
                .split('#')
                .next()
                .unwrap()
                .trim()
                .parse()
                .unwrap();
            let f = MOVES
                .iter()
                .find(|(s, k, _)| *s == section && *k == key)
                .map_or(1.0, |m| m.2);
            return v * f;
        }
    }
    panic!("{section} {key}")
}

/// The identification profile recorded on the moved plant.
fn recording(name: &str) -> std::path::PathBuf {
    let plant = moved_plant(&format!("{name}-rig"), &MOVES);
    let out = tmp(name);
    let _ = std::fs::remove_dir_all(&out);
    let o = hivc(&[
        "run",
        "bench-profiles/identify.toml",
        "--plant",
        plant.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn identify(args: &[&str]) -> std::process::Output {
    let mut all = vec!["identify"];
    all.extend_from_slice(args);
    hivc(&all)
}

/// The fitted parameters by name: (determination, value).
fn parameters(report: &serde_json::Value) -> Vec<(String, String, Option<f64>)> {
    report["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["name"].as_str().unwrap().to_string(),
                p["determination"].as_str().unwrap().to_string(),
                p["value"].as_f64(),
            )
        })
        .collect()
}

fn section_key(name: &str) -> (String, &str) {
    let (path, key) = name.rsplit_once('.').unwrap();
    (format!("[{path}]"), key)
}

#[test]
fn a_fit_from_the_shipped_plant_finds_the_rig_and_predicts_runs_it_did_not_see() {
    // From the shipped plant as the prior (the real use): every parameter the report calls
    // identified within 10 % of the rig's (the flow gains within 3 %), the held-out runs'
    // force within 5 % NRMSE, the knee that no run reaches not identifiable.
    let rec = recording("id-rig");
    let out = tmp("id-twin.toml");
    let dir = tmp("id-twin-identify");
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_dir_all(&dir);
    let o = identify(&[rec.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{said}");
    let report = json(&dir.join("identify.json"));
    let params = parameters(&report);
    let mut identified = 0;
    for (name, det, value) in &params {
        if name.ends_with("valve.k_sv_m_per_v") {
            let (section, key) = section_key(name);
            let (v, t) = (value.unwrap(), truth(&section, key));
            assert_eq!(det, "identified", "{name}");
            assert!(
                (v / t - 1.0).abs() < 0.03,
                "{name}: {v} against the rig's {t}\n{said}"
            );
        }
        match det.as_str() {
            "not_identifiable" => assert!(
                value.is_none(),
                "{name}: a number for what is not identifiable"
            ),
            "identified" if name == "sensors.force_zero_offset_n" => {
                assert!(
                    value.unwrap().abs() < 2.0,
                    "{name}: {value:?} N (the rig has none)"
                );
            }
            "identified" => {
                let (section, key) = section_key(name);
                let (v, t) = (value.unwrap(), truth(&section, key));
                assert!(
                    (v / t - 1.0).abs() < 0.10,
                    "{name}: {v} against the rig's {t}\n{said}"
                );
                identified += 1;
            }
            _ => assert!(value.is_some(), "{name}"),
        }
    }
    assert!(identified >= 9, "{params:?}");
    // the tested valve's commands stay below its input knee in every run: nothing to fit
    let knee = params
        .iter()
        .find(|p| p.0 == "tested.valve.u_sat_v")
        .unwrap();
    assert_eq!(knee.1, "not_identifiable", "{params:?}");
    let held = report["held_out"].as_array().unwrap();
    assert!(!held.is_empty());
    for r in held {
        let f = r["nrmse"]["force_n"].as_f64().unwrap();
        assert!(f < 0.05, "{}: force NRMSE {f}", r["name"]);
    }
    // the plant file is one `run --plant` takes (the margin's plant set around this stiffer
    // rig, K up to 2x its 6 MN/m, is beyond the shipped gains: a finding about the bench on
    // this rig, not about the file), and identify never overwrites one
    let o = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--plant",
        out.to_str().unwrap(),
        "--beyond-margin",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again = identify(&[rec.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
}

#[test]
fn bad_input_is_refused_with_why_and_nothing_is_written() {
    let (o, camp) = run_profile(
        "id-bad",
        "name = \"b\"\n[[runs]]\nmode = \"none\"\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.3, hold_s = 0.5 }\n",
        &[],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = tmp("id-bad-plant.toml");
    let dir = tmp("id-bad-plant-identify");
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_dir_all(&dir);
    let c = camp.to_str().unwrap();
    let o_ = out.to_str().unwrap();
    for (args, words) in [
        (vec![c, "--out", o_, "--segment-s", "0"], "--segment-s"),
        (vec![c, "--out", o_, "--segment-s", "NaN"], "--segment-s"),
        (
            vec![c, "--out", o_, "--fix", "fluid.colour"],
            "not a parameter identify fits",
        ),
        (vec!["/nonexistent-campaign", "--out", o_], "No such file"),
        (vec![c, "--out", o_, "--segment-s", "5"], "no segment"),
    ] {
        let o = identify(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(words), "{args:?}: {err}");
        assert!(
            !out.exists() && !dir.join("identify.json").exists(),
            "{args:?} wrote"
        );
    }
    // the same folder twice (here by another name) would fit and hold out the same runs
    let other = format!("{c}/.");
    let o = identify(&[c, &other, "--out", o_]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("given twice"));
    assert!(!out.exists() && !dir.exists(), "a refusal wrote");
    // a campaign that did not complete is used, and said
    let manifest_path = camp.join("manifest.json");
    let m = std::fs::read_to_string(&manifest_path).unwrap();
    std::fs::write(
        &manifest_path,
        m.replace("\"outcome\": \"completed\"", "\"outcome\": \"aborted\""),
    )
    .unwrap();
    let o = identify(&[c, "--out", o_, "--max-segments", "5"]);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("ended aborted"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_dir_all(&dir);
    // a cut log is read to its last whole line, and said
    let log = csvs(&camp)[0].clone();
    let text = std::fs::read_to_string(&log).unwrap();
    std::fs::write(&log, &text[..text.len() - 40]).unwrap();
    let o = identify(&[c, "--out", o_, "--max-segments", "20"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not whole rows"), "{err}");
}

#[test]
fn a_tared_bench_gives_the_twin_the_load_cells_own_zero() {
    // The bench subtracts a 25 N tare from the reading: the logs' force is 25 N low, and the
    // fit's offset is -25 N in their terms. The emulator's load cell reads true (offset 0):
    // the twin's plant must say 0, or a twin on the same bench reads 25 N lower again.
    let bench = std::fs::read_to_string(repo("bench-profiles/bench.toml")).unwrap();
    assert!(
        !bench.contains("[tare]"),
        "the shipped bench has no tare of its own"
    );
    let tared = format!("{bench}\n[tare]\nforce_offset_n = 25.0\n");
    let bench_file = tmp("id-tare-bench.toml");
    std::fs::write(&bench_file, tared).unwrap();
    let (o, camp) = run_profile(
        "id-tare",
        "name = \"t\"\n[[runs]]\nmode = \"none\"\ndisturbance = { type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 3 }\n",
        &["--bench", bench_file.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = tmp("id-tare-plant.toml");
    let _ = std::fs::remove_file(&out);
    let _ = std::fs::remove_dir_all(tmp("id-tare-plant-identify"));
    let o = identify(&[
        camp.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--max-segments",
        "20",
        "--hold-out",
        "0",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = json(&tmp("id-tare-plant-identify").join("identify.json"));
    let offset = parameters(&report)
        .into_iter()
        .find(|p| p.0 == "sensors.force_zero_offset_n")
        .and_then(|p| p.2)
        .expect("the offset is identified");
    assert!(
        offset.abs() < 2.0,
        "the twin's load cell offset {offset} N (the rig's is 0)"
    );
}
