//! The force loop under a preload (issue #20): with P control, the oil that leaks across the
//! piston at a held load can only be replaced through a force error. The leakage
//! feed-forward opens the valve from the set-point instead; at 0 N it does nothing at all.

use crate::common::*;

/// A 3 s settle at `force_n`, then a short step (a run needs a disturbance).
fn preload_profile(force_n: f64) -> String {
    preload_profile_in(force_n, "none")
}

/// As `preload_profile`, the run in `mode`.
fn preload_profile_in(force_n: f64, mode: &str) -> String {
    format!(
        r#"name = "preload"
seed = 3
[defaults]
settle_s = 3.0
force_setpoint_n = {force_n:.1}
[[runs]]
disturbance = {{ type = "step", amplitude_mm = 0.5, at_s = 0.2, hold_s = 0.2 }}
mode = "{mode}"
"#
    )
}

/// The mean force error (N) over the last second of the settle phase of the only run.
fn static_error_n(dir: &std::path::Path) -> f64 {
    let csv = Csv::read(&csvs(dir)[0]);
    let phase = csv.column("phase");
    let err = csv.numbers("force_error_n");
    let settle: Vec<f64> = (0..err.len())
        .filter(|&k| phase[k] == "settle")
        .map(|k| err[k])
        .collect();
    assert!(settle.len() >= 2000, "a 3 s settle at 1 kHz");
    let last = &settle[settle.len() - 1000..];
    last.iter().sum::<f64>() / last.len() as f64
}

/// The static error a P loop has, from Table 1 and the orifice law alone (not this
/// project's code): the valve must pass the leak C_ip·p_L, p_L = F/A_p at the force actually
/// held, through both metering edges, ps − p1 = p2 − p0 = (ps − p0 − p_L)/2, and only
/// kp·K_F·e volts open it.
fn p_control_static_error_n(force_ref_n: f64) -> f64 {
    let (c_ip, a_p, k_sv, k_d, p_s, p_0) = (2.38e-13, 3.368e-4, 4.5e-4, 1.248e-4, 1e7, 5e5);
    let (kp, k_f) = (0.25, 7.7e-4);
    // a fixed point: the error lowers the load the valve works against
    let mut e = 0.0f64;
    for _ in 0..50 {
        let p_l = (force_ref_n - e) / a_p;
        let k_q = k_sv * k_d * ((p_s - p_0 - p_l.abs()) / 2.0).sqrt();
        e = c_ip * p_l / k_q / (kp * k_f);
    }
    e
}

#[test]
fn a_preload_costs_no_static_error_with_the_leakage_feed_forward() {
    for force_n in [2000.0, -2000.0] {
        let tag = format!("preload-{}", force_n as i64);
        let (o, with) = run_profile(&tag, &preload_profile(force_n), &["--lockstep"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let off = bench_with(&tag, &[("leakage_ff = 1.0 ", "leakage_ff = 0.0 ")]);
        let (o, without) = run_profile(
            &format!("{tag}-off"),
            &preload_profile(force_n),
            &["--lockstep", "--bench", off.to_str().unwrap()],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (e_with, e_without) = (static_error_n(&with), static_error_n(&without));
        let physics = p_control_static_error_n(force_n);
        // without it, the P loop's error is what the leak needs (the emulator's chambers,
        // null leakage and knee add a few per cent)
        assert!(
            (e_without / physics - 1.0).abs() < 0.15,
            "{force_n} N: P-only static error {e_without:.1} N, the orifice law says {physics:.1} N"
        );
        assert!(
            e_with.abs() < 0.05 * physics.abs(),
            "{force_n} N: static error {e_with:.2} N with the leakage feed-forward ({e_without:.1} N without)"
        );
        let _ = std::fs::remove_dir_all(&with);
        let _ = std::fs::remove_dir_all(&without);
    }
}

/// Bench-only `cross_ff` mirrors the disturbance valve's command; at a preload that
/// command also holds the disturbance cylinder against its own leak, which moves nothing:
/// mirrored whole it undid half the tested side's leakage term (43 N at 2 kN). Only the
/// motion part is mirrored, so the preload costs what it costs in `none`.
#[test]
fn cross_feed_forward_keeps_the_preload_without_a_static_error() {
    for force_n in [2000.0, -2000.0] {
        let tag = format!("cross-preload-{}", force_n as i64);
        let (o, dir) = run_profile(
            &tag,
            &preload_profile_in(force_n, "cross_ff"),
            &["--lockstep"],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let e = static_error_n(&dir);
        let physics = p_control_static_error_n(force_n);
        // `none` keeps 3.7 N, cross_ff 4.9 N (the disturbance side's own null leak and
        // chambers); mirrored whole, its holding command left 43 N
        assert!(
            e.abs() < 0.1 * physics.abs(),
            "{force_n} N: cross_ff static error {e:.2} N (P only: {physics:.1} N)"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// At a 0 N set-point (the paper's cells) the term acts only in the start-up ramp from the
/// rest force (a few µV): every run's figures are the same to the bit with it on and off,
/// and the force errors of the disturbance within 0.1 N. Gcf2 and Gcf3 play without their
/// noise dead zones here: with them they stay off their bounds and remember the ramp's
/// slightly different error for their leakage's 2 s (up to 2 N in the disturbance, 0.6 % of a
/// peak), which is the adaptation's memory, not the leakage term.
#[test]
fn at_zero_set_point_the_figures_are_bit_identical_with_and_without_it() {
    let profile = std::fs::read_to_string(repo("bench-profiles/smoke.toml")).unwrap();
    let no_dead_zones = [
        (
            "dead_zone_sigmas = 3.0        #",
            "dead_zone_sigmas = 0.0        #",
        ),
        (
            "dead_zone_sigmas = 3.0          #",
            "dead_zone_sigmas = 0.0          #",
        ),
    ];
    let on_bench = bench_with("leak-zero-on", &no_dead_zones);
    let (o, on) = run_profile(
        "leak-zero-on",
        &profile,
        &["--lockstep", "--bench", on_bench.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut edits = no_dead_zones.to_vec();
    edits.push(("leakage_ff = 1.0 ", "leakage_ff = 0.0 "));
    let off = bench_with("leak-zero", &edits);
    let (o, off_dir) = run_profile(
        "leak-zero-off",
        &profile,
        &["--lockstep", "--bench", off.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (
        json(&on.join("summary.json")),
        json(&off_dir.join("summary.json")),
    );
    let fields = [
        "mean_abs_error_n",
        "peak_abs_error_n",
        "mean_enhancement_pct",
        "peak_enhancement_pct",
        "tail_pp_n",
        "valid",
    ];
    let runs = a["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for (x, y) in runs.iter().zip(b["runs"].as_array().unwrap()) {
        for f in fields {
            assert_eq!(x[f], y[f], "run {}: {f}", x["index"]);
        }
    }
    let (ca, cb) = (csvs(&on), csvs(&off_dir));
    let mut ramp_differs = false;
    for (x, y) in ca.iter().zip(&cb) {
        let (x, y) = (Csv::read(x), Csv::read(y));
        assert_eq!(x.rows.len(), y.rows.len());
        let (phase, err) = (x.col("phase"), x.col("force_error_n"));
        for (rx, ry) in x.rows.iter().zip(&y.rows) {
            if rx[phase] == "ramp" {
                ramp_differs |= rx != ry;
            } else if rx[phase] == "disturbance" {
                // what the µV of the ramp leave in the adaptive states: below 0.1 N
                let d: f64 = rx[err].parse::<f64>().unwrap() - ry[err].parse::<f64>().unwrap();
                assert!(d.abs() < 0.1, "{d} N apart in the disturbance");
            }
        }
    }
    // the ramp from the rest force (about -0.6 N) to 0 N is a set-point too
    assert!(ramp_differs, "the term acts in the ramp");
    let _ = std::fs::remove_dir_all(&on);
    let _ = std::fs::remove_dir_all(&off_dir);
}
