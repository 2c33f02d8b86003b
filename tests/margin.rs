//! `hivc-bench margin`: the stepped-gain test finds the force loop's gain margin on the
//! emulator (issue #12); over the plant set the sweep and the linearised bench give each
//! plant's margin, and the Gcf3 bound shipped in bench.toml is the one the worst allows
//! with Gcf2's factor (issue #20).

use crate::common::*;

#[test]
fn the_stepped_gain_test_finds_the_margin_that_bounds_gcf3() {
    let out = tmp("margin");
    let _ = std::fs::remove_dir_all(&out);
    let o = hivc(&["margin", "--out", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let gm = m["gain_margin"].as_f64().expect("a gain margin");
    println!("{m:#}");
    // the loop with the shipped gains and the one-period CAN delay: between 1.4 and 2.2
    assert!((1.4..=2.2).contains(&gm), "gain margin {gm}");
    let trials = m["trials"].as_array().unwrap();
    let last = trials.last().unwrap();
    assert_eq!(last["oscillates"], true);
    assert!(
        trials[..trials.len() - 1]
            .iter()
            .all(|t| t["oscillates"] == false)
    );
    // the loop-gain sweep: a phase margin, and a gain margin that agrees with the stepped one
    // (the stepped test stops at the first factor still ringing: a little conservative)
    let pm = m["phase_margin_deg"].as_f64().expect("a phase margin");
    assert!((25.0..=75.0).contains(&pm), "phase margin {pm}");
    let sweep_gm = m["sweep_gain_margin"]
        .as_f64()
        .expect("a sweep gain margin");
    assert!(
        (sweep_gm / gm - 1.0).abs() < 0.15,
        "stepped {gm}, sweep {sweep_gm}"
    );
    let pts = m["loop_gain"].as_array().unwrap();
    assert!(pts.len() >= 10);
    assert!(
        pts[0]["magnitude"].as_f64().unwrap() > 1.0,
        "high loop gain at 5 Hz"
    );
    // the oscillation at the critical gain is far above the nominal noise
    let nominal = trials[0]["tail_std_n"].as_f64().unwrap();
    assert!(last["tail_std_n"].as_f64().unwrap() > 4.0 * nominal);
    // the plant set: every plant measured by the sweep and by the model, side by side; the
    // two agree within 20 % (the emulator's nonlinear plant against the linearised one)
    let set = m["plant_set"].as_array().unwrap();
    assert_eq!(set.len(), 9);
    for v in set {
        let (sweep, model) = (
            v["sweep_gain_margin"].as_f64().unwrap(),
            v["model"]["gain_margin"].as_f64().unwrap(),
        );
        assert!((model / sweep - 1.0).abs() < 0.2, "{v}");
    }
    // each set plant's runs say in their manifest which plant of the set they played
    for (k, v) in set.iter().enumerate().skip(1) {
        let dir = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| {
                let n = p.file_name().unwrap().to_string_lossy().into_owned();
                n.starts_with(&format!("set-{k}-inject-"))
            })
            .unwrap_or_else(|| panic!("no folder for set plant {k}"));
        let mf = json(&dir.join("manifest.json"));
        assert_eq!(mf["plant_variation"], v["name"], "{}", dir.display());
    }
    let nominal = json(&out.join("inject-5hz").join("manifest.json"));
    assert!(nominal.get("plant_variation").is_none());
    let b = &m["bound"];
    assert_eq!(b["worst"], "coupling.k_n_m x2", "{b}");
    // bench.toml's Gcf3 bound is the set's, with Gcf2's factor, rounded down to 0.05
    let bench = std::fs::read_to_string(repo("bench-profiles/bench.toml")).unwrap();
    let value = |key: &str| -> f64 {
        bench
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next())
            .unwrap()
            .parse()
            .unwrap()
    };
    let (shipped, k_max) = (value("max_gain_ratio = "), value("k_adapt_max_pa = "));
    let bound = b["allowed_factor"].as_f64().unwrap() / (1.0 + k_max / (2.0 * (1e7 - 5e5)));
    assert!(
        shipped <= bound && shipped > bound - 0.05,
        "shipped {shipped}, derived {bound}"
    );

    // a reused output folder is refused with what to do, the first test's files stay; with
    // --new-subfolder the study goes into a new subfolder of it
    let again = hivc(&["margin", "--out", out.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2), "a used folder is bad input");
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("already holds a margin study") && err.contains("--new-subfolder"),
        "{err}"
    );
    assert!(out.join("gain-1.00").join("manifest.json").exists());
    let sub = hivc(&["margin", "--out", out.to_str().unwrap(), "--new-subfolder"]);
    assert!(
        sub.status.success(),
        "{}",
        String::from_utf8_lossy(&sub.stderr)
    );
    let studies: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("gain-1.00").join("manifest.json").exists())
        .collect();
    assert_eq!(studies.len(), 1, "one new subfolder with its own study");
    let text = String::from_utf8_lossy(&sub.stdout);
    assert!(
        text.contains("coupling.k_n_m x2") && text.contains(": within"),
        "{text}"
    );
    assert!(out.join("gain-1.00").join("manifest.json").exists());
}

/// Without --out, each study gets its own `runs/margin-<UTC time>` folder: twice in a row
/// just works.
#[test]
fn margin_twice_without_out_writes_two_folders() {
    let cwd = tmp("margin-cwd");
    let _ = std::fs::remove_dir_all(&cwd);
    std::fs::create_dir_all(&cwd).unwrap();
    for _ in 0..2 {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
            .current_dir(&cwd)
            .args(["margin"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let studies: Vec<String> = std::fs::read_dir(cwd.join("runs"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(studies.len(), 2, "{studies:?}");
    assert!(
        studies.iter().all(|s| s.starts_with("margin-")),
        "{studies:?}"
    );
    let _ = std::fs::remove_dir_all(&cwd);
}

#[test]
fn bad_margin_arguments_are_refused_before_anything_runs() {
    for args in [["--step", "0"], ["--max", "nan"], ["--max", "100"]] {
        let out = tmp("margin-bad");
        let mut a = vec!["margin", "--out", out.to_str().unwrap()];
        a.extend_from_slice(&args);
        let o = hivc(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(!out.exists(), "{args:?} created {}", out.display());
    }
}

/// `loopbench` measures the real-time loop and says whether each goal is met, in words.
#[test]
fn loopbench_gives_a_verdict() {
    let out = tmp("loopbench");
    let _ = std::fs::remove_dir_all(&out);
    let o = hivc(&[
        "loopbench",
        "--seconds",
        "0.5",
        "--trials",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("compute p99 over 1 trials"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.ends_with("goal <= 5 us: met") || line.ends_with("goal <= 5 us: NOT met"),
        "{line}"
    );
    let _ = std::fs::remove_dir_all(&out);
}
