//! `check` promises what `run` does (issue #21): the same `--out` rules, the same disk
//! arithmetic, a CSV size that is an upper bound, and the seeds recorded as played.

use crate::common::*;

const STEPS: &str = r#"name = "pf"
seed = 7
[defaults]
settle_s = 0.1
repetitions = 2
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.1, hold_s = 0.2 }
mode = "gcf1"
"#;

fn both(profile: &std::path::Path, out: &str, extra: &[&str]) -> [(Option<i32>, String); 2] {
    ["check", "run"].map(|cmd| {
        let mut a = vec![cmd, profile.to_str().unwrap(), "--out", out];
        a.extend_from_slice(extra);
        let o = hivc(&a);
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    })
}

#[test]
fn check_and_run_judge_out_alike() {
    let prof = tmp("pf.toml");
    std::fs::write(&prof, STEPS).unwrap();
    let dir = tmp("pf-dir");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("FILE");
    std::fs::write(&file, "keep me").unwrap();
    std::os::unix::fs::symlink(dir.join("elsewhere"), dir.join("link")).unwrap();
    std::fs::create_dir(dir.join("elsewhere")).unwrap();
    let cases = [
        (file.clone(), "FILE is not a folder"),
        (file.join("sub"), "FILE is not a folder"),
        (dir.join("link"), "is a symbolic link"),
    ];
    for (out, want) in cases {
        let [check, run] = both(&prof, out.to_str().unwrap(), &[]);
        assert_eq!(check.0, Some(2), "check {}: {}", out.display(), check.1);
        assert!(check.1.contains(want), "{}", check.1);
        assert_eq!(
            check,
            run,
            "check and run say the same of {}",
            out.display()
        );
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
    assert_eq!(std::fs::read_dir(dir.join("elsewhere")).unwrap().count(), 0);
    // a folder that holds a campaign: both refuse, both accept it with --new-subfolder
    let used = dir.join("used");
    let [check, run] = both(&prof, used.to_str().unwrap(), &[]);
    assert_eq!(
        (check.0, run.0),
        (Some(0), Some(0)),
        "{} {}",
        check.1,
        run.1
    );
    let [check, run] = both(&prof, used.to_str().unwrap(), &[]);
    assert_eq!((check.0, run.0), (Some(2), Some(2)));
    assert!(
        check.1.contains("already holds a campaign") && run.1 == check.1,
        "{}",
        run.1
    );
    let [check, run] = both(&prof, used.to_str().unwrap(), &["--new-subfolder"]);
    assert_eq!(
        (check.0, run.0),
        (Some(0), Some(0)),
        "{} {}",
        check.1,
        run.1
    );
}

/// The seeds in the manifest are the seeds played: `--seed 100` over a profile's `seed = 7`
/// plays what a profile of `seed = 100` plays, bit for bit, and both say 100, 101.
#[test]
fn the_manifest_records_the_seeds_played() {
    let (a, dir_a) = run_profile("pf-seed-a", STEPS, &["--seed", "100"]);
    let (b, dir_b) = run_profile("pf-seed-b", &STEPS.replace("seed = 7", "seed = 100"), &[]);
    assert!(a.status.success() && b.status.success());
    for d in [&dir_a, &dir_b] {
        let m = json(&d.join("manifest.json"));
        let seeds: Vec<_> = m["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["seed"].as_u64())
            .collect();
        assert_eq!(seeds, [Some(100), Some(101)], "{}", d.display());
        assert_eq!(m["seed"], 100);
    }
    for (x, y) in csvs(&dir_a).iter().zip(csvs(&dir_b).iter()) {
        assert!(
            std::fs::read(x).unwrap() == std::fs::read(y).unwrap(),
            "{}",
            x.display()
        );
    }
}

/// The bytes `check` says the CSVs take at most are not exceeded, even when a limit is
/// outside its bound on nearly every row (`every:N` used to keep each such row: "at most
/// 0 kB", 218 kB written).
#[test]
fn the_csv_size_check_promises_is_an_upper_bound() {
    let flicker = format!(
        "{STEPS}[limits]\nvalve_command_abs_v = {{ max = 0.001, action = \"indicate\" }}\n"
    )
    .replace("repetitions = 2", "repetitions = 1")
    .replace("hold_s = 0.2", "hold_s = 2.0");
    for csv in [
        &["--csv", "every:1000"][..],
        &["--csv", "every:1000", "--gzip"],
        &[],
    ] {
        let name = format!("pf-bound-{}", csv.len());
        let prof = tmp(&format!("{name}.toml"));
        std::fs::write(&prof, &flicker).unwrap();
        let out = tmp(&name);
        let _ = std::fs::remove_dir_all(&out);
        let mut a = vec![
            "check",
            prof.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(csv);
        let o = hivc(&a);
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(o.status.success(), "{text}");
        let at_most = text
            .split(", at most ")
            .nth(1)
            .and_then(|t| t.split(';').next())
            .unwrap();
        let (n, unit) = at_most.split_once(' ').unwrap();
        let bound = n.parse::<f64>().unwrap()
            * match unit {
                "kB" => 1e3,
                "MB" => 1e6,
                _ => 1e9,
            };
        a[0] = "run";
        let o = hivc(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let written: u64 = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap())
            .filter(|e| e.file_name().to_string_lossy().starts_with("run-"))
            .map(|e| e.metadata().unwrap().len())
            .sum();
        assert!(written > 0);
        // the printed bound is rounded to its shown digits
        assert!(
            (written as f64) <= bound * 1.01,
            "{csv:?}: {written} B written, at most {at_most} promised"
        );
    }
}

/// A folder without a manifest that holds a file the campaign would write (a run log, a
/// summary, a report) is refused by check and run alike, before anything is played, and the
/// file is kept (run used to play run 0 and abort at run 1 with "File exists").
#[test]
fn a_folder_holding_a_file_the_campaign_writes_is_refused_up_front() {
    let prof = tmp("pf-taken.toml");
    std::fs::write(&prof, STEPS).unwrap();
    for name in ["run-002-step-1mm-gcf1.csv", "report.md", "summary.json"] {
        let out = tmp(&format!("pf-taken-{name}"));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&out).unwrap();
        std::fs::write(out.join(name), "keep\n").unwrap();
        let [check, run] = both(&prof, out.to_str().unwrap(), &[]);
        assert_eq!(check.0, Some(2), "{name}: {}", check.1);
        assert!(
            check.1.contains(&format!(
                "already has {name}, which the campaign would write"
            )),
            "{}",
            check.1
        );
        assert_eq!(check, run, "{name}");
        assert_eq!(
            std::fs::read_dir(&out).unwrap().count(),
            1,
            "{name}: nothing else written"
        );
        assert_eq!(std::fs::read_to_string(out.join(name)).unwrap(), "keep\n");
    }
}

/// `check` says which bench and plant it used and what each condition will report: the
/// window, the compliance (a chirp's band: f0 + (f1 − f0)/9 to f1 − (f1 − f0)/9 for its
/// 8 half-overlapping segments, docs/campaigns.md) and whether a none run scores it.
#[test]
fn check_states_its_inputs_and_what_each_condition_reports() {
    let dir = tmp("check-reports");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let profile = dir.join("ch.toml");
    std::fs::write(
        &profile,
        r#"name = "ch"
[[runs]]
disturbance = { type = "chirp", amplitude_mm = 1.0, f0_hz = 0.5, f1_hz = 5.0, duration_s = 20.0 }
mode = "none"
[[runs]]
disturbance = { type = "chirp", amplitude_mm = 1.0, f0_hz = 0.5, f1_hz = 5.0, duration_s = 20.0 }
mode = "gcf1"
[[runs]]
disturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 2.0, cycles = 4 }
mode = "gcf1"
"#,
    )
    .unwrap();
    let o = hivc(&["check", profile.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains("inputs: bench (built-in bench.toml), plant (built-in plant.toml) (sha256 of all the inputs "),
        "{out}"
    );
    let chirp = out
        .lines()
        .find(|l| l.contains("chirp-1mm-0.5-5hz [none, gcf1]"))
        .unwrap();
    assert!(chirp.contains("Z_sf over 1.000–4.500 Hz"), "{chirp}");
    assert!(
        chirp.contains("the compensated modes scored against its none run"),
        "{chirp}"
    );
    let sine = out
        .lines()
        .find(|l| l.contains("sine-1mm-2hz [gcf1]"))
        .unwrap();
    assert!(
        sine.contains("Z_sf at 2 Hz") && sine.contains("no none run: no ratios"),
        "{sine}"
    );
}

/// The campaign's digest covers its CSV trajectories: one value changed in the table
/// changes `config_sha256` (two campaigns with different disturbances never look alike),
/// and `check` names the table.
#[test]
fn the_digest_covers_csv_trajectories() {
    let dir = tmp("digest-traj");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let profile = dir.join("w.toml");
    std::fs::write(
        &profile,
        "name = \"w\"\n[[runs]]\ndisturbance = { type = \"csv\", file = \"tr.csv\" }\nmode = \"none\"\n",
    )
    .unwrap();
    let digest = |table: &str, out: &str| {
        std::fs::write(dir.join("tr.csv"), table).unwrap();
        let o = hivc(&["check", profile.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            text.contains(", trajectories tr.csv (sha256 of all the inputs "),
            "{text}"
        );
        let o = hivc(&[
            "run",
            profile.to_str().unwrap(),
            "--out",
            dir.join(out).to_str().unwrap(),
            "--csv",
            "none",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        json(&dir.join(out).join("manifest.json"))["config_sha256"]
            .as_str()
            .unwrap()
            .to_string()
    };
    let a = digest("t_s,x_mm\n0,0\n0.5,1\n1,0\n", "a");
    let b = digest("t_s,x_mm\n0,0\n0.5,1.5\n1,0\n", "b");
    assert_ne!(a, b);
    assert_eq!(
        a,
        digest("t_s,x_mm\n0,0\n0.5,1\n1,0\n", "c"),
        "the same inputs, the same digest"
    );
}
