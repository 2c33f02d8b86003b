//! `hivc-bench margin`: the stepped-gain test finds the force loop's gain margin on the
//! emulator, and the Gcf3 bound shipped in bench.toml is the one it derives (issue #12).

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
    // bench.toml's bound is the derived one, rounded down to 0.05
    let bound = m["suggested_gcf3_max_gain_ratio"].as_f64().unwrap();
    let bench = std::fs::read_to_string(repo("bench-profiles/bench.toml")).unwrap();
    let shipped: f64 = bench
        .lines()
        .find_map(|l| l.strip_prefix("max_gain_ratio = "))
        .and_then(|v| v.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        shipped <= bound && shipped > bound - 0.05,
        "shipped {shipped}, derived {bound}"
    );
    // a reused output folder is refused, the first test's files stay
    let again = hivc(&["margin", "--out", out.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2), "a used folder is bad input");
    assert!(out.join("gain-1.00").join("manifest.json").exists());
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
