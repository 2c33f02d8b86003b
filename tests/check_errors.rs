//! Every error path of `hivc-bench check`, each with its exact message (after `file:`), so an
//! engineer can rely on what the tool says. The line and column point at the offending value.

mod common;
use common::{hivc, tmp};

const STEP: &str =
    r#"disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }"#;

fn check(name: &str, text: &str) -> String {
    let p = tmp(&format!("check-{name}.toml"));
    std::fs::write(&p, text).unwrap();
    let o = hivc(&["check", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{name}: bad input exits 2");
    let err = String::from_utf8_lossy(&o.stderr).trim_end().to_string();
    let prefix = format!("error: {}:", p.display());
    assert!(err.starts_with(&prefix), "{name}: names the file: {err}");
    err[prefix.len()..].to_string()
}

#[test]
fn every_profile_error_has_its_exact_message() {
    let run = |d: &str| format!("name = \"x\"\n[[runs]]\ndisturbance = {d}\nmode = \"none\"\n");
    let cases: Vec<(&str, String, &str)> = vec![
        ("syntax", "name = \"x\"\n[[runs]\n".into(), "2:8: unclosed array table, expected `]`"),
        ("no-name", format!("[[runs]]\n{STEP}\nmode = \"none\"\n"), "1:1: missing field `name`"),
        ("unknown-key", format!("name = \"x\"\ncolour = 1\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "2:1: unknown field `colour`, expected one of `name`, `description`, `seed`, `defaults`, `runs`, `matrix`, `paper`, `limits`"),
        ("no-runs", "name = \"x\"\n".into(), "1:1: the profile has no runs ([[runs]] or [[matrix]])"),
        ("mode", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"dob\"\n"), "4:8: unknown compensation mode `dob` (this build has: none, gcf1, gcf2_gcf3, compound, cross_ff)"),
        ("type", run(r#"{ type = "square", amplitude_mm = 1.0 }"#), "3:24: unknown variant `square`, expected one of `sine`, `step`, `ramp`, `chirp`, `csv`"),
        ("missing-field", run(r#"{ type = "sine", amplitude_mm = 1.0 }"#), "3:15: missing field `frequency_hz`"),
        ("stroke", run(r#"{ type = "sine", amplitude_mm = 30.0, frequency_hz = 1.0, cycles = 2 }"#), "3:15: amplitude 30 mm is outside the ±25 mm stroke half"),
        ("limit", run(r#"{ type = "sine", amplitude_mm = 21.0, frequency_hz = 1.0, cycles = 2 }"#), "3:15: amplitude 21 mm exceeds the position limit position_d_abs_m = 20 mm"),
        ("zero", run(r#"{ type = "step", amplitude_mm = 0.0, at_s = 0.5, hold_s = 1.0 }"#), "3:15: amplitude_mm must be a non-zero number, got 0"),
        ("freq", run(r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = -1.0, cycles = 2 }"#), "3:15: frequency_hz must be positive, got -1"),
        ("freq-high", run(r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = 300.0, cycles = 2 }"#), "3:15: frequency 300 Hz is above a quarter of the loop rate"),
        ("cycles", run(r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 0 }"#), "3:15: cycles must be at least 1"),
        ("at", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = -1.0, hold_s = 1.0 }"#), "3:15: at_s must not be negative, got -1"),
        ("hold", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 0.0 }"#), "3:15: hold_s must be positive, got 0"),
        ("ramp", run(r#"{ type = "ramp", amplitude_mm = 1.0, duration_s = 1.0, hold_s = -1.0 }"#), "3:15: hold_s must not be negative, got -1"),
        ("chirp", run(r#"{ type = "chirp", amplitude_mm = 1.0, f0_hz = 0.0, f1_hz = 2.0, duration_s = 4.0 }"#), "3:15: f0_hz must be positive, got 0"),
        ("csv-missing", run(r#"{ type = "csv", file = "/nonexistent/x.csv" }"#), "3:15: /nonexistent/x.csv: No such file or directory (os error 2)"),
        ("limit-unknown", format!("name = \"x\"\n[limits]\nspeed = {{ max = 1.0, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:9: unknown limit `speed` (known: force_abs_n, force_error_abs_n, position_t_abs_m, position_d_abs_m, chamber_pressure_max_pa, supply_pressure_min_pa, valve_command_abs_v, force_rate_abs_n_s)"),
        ("limit-wider", format!("name = \"x\"\n[limits]\nforce_abs_n = {{ max = 9000.0, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:15: limit `force_abs_n`: max 9000 is wider than the bench's 8000; a profile may only narrow limits"),
        ("limit-min-wider", format!("name = \"x\"\n[limits]\nsupply_pressure_min_pa = {{ min = 5e6, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:26: limit `supply_pressure_min_pa`: min 5000000 is wider than the bench's 7000000; a profile may only narrow limits"),
        ("limit-weaker", format!("name = \"x\"\n[limits]\nforce_abs_n = {{ max = 5000.0, action = \"indicate\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:15: limit `force_abs_n`: action Indicate is weaker than the bench's Stop"),
        ("plant-unknown", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nplant = {{ \"fluid.viscosity\" = 1.1 }}\n"), "5:31: unknown plant parameter `fluid.viscosity` (allowed: fluid.beta_e_pa, fluid.p_s_pa, coupling.k_n_m, coupling.b_n_s_m, cylinder.v_g1_m3, cylinder.v_g2_m3, valve.k_d, cylinder.c_ip_m3_s_pa, friction.coulomb_n)"),
        ("plant-range", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nplant = {{ \"fluid.beta_e_pa\" = 3.0 }}\n"), "5:31: plant factor fluid.beta_e_pa = 3 is outside 0.5..1.5"),
        ("matrix-freq", "name = \"x\"\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nmode = [\"none\"]\n".into(), "3:15: a sine matrix needs frequency_hz"),
        ("matrix-kind", "name = \"x\"\n[[matrix]]\ndisturbance = \"ramp\"\namplitude_mm = [1.0]\nmode = [\"none\"]\n".into(), "3:15: matrix disturbance `ramp`: only sine and step matrices exist; use [[runs]] for ramp, chirp and csv"),
        ("fault", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"melt\", at_s = 1.0 }}]\n"), "5:20: unknown variant `melt`, expected one of `dropout`, `stuck`, `noise_burst`, `late_tpdo`, `wrong_dlc`, `unknown_flood`, `valve_fault`, `supply_loss`, `heartbeat_loss`, `bus_off`, `controller_panic`, `controller_stall`"),
    ];
    let mut failed = Vec::new();
    for (name, text, want) in &cases {
        let got = check(name, text);
        if got != *want {
            failed.push(format!("{name}:\n  got  {got:?}\n  want {want:?}"));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
    println!("{} error paths checked", cases.len());
}

#[test]
fn csv_trajectory_errors_name_the_csv_line() {
    let dir = tmp("csvs");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, body, want) in [
        (
            "order",
            "t_s,x_mm\n0,0\n0,1\n",
            "order.csv:3: time must increase",
        ),
        (
            "short",
            "t_s,x_mm\n0,0\n",
            "short.csv: needs at least two rows",
        ),
        (
            "nan",
            "t_s,x_mm\n0,0\n1,abc\n",
            "nan.csv:3: expected two numbers t_s,x_mm",
        ),
        (
            "far",
            "t_s,x_mm\n0,0\n1,22\n",
            "far.csv: |x| reaches 22 mm, beyond the position limit 20 mm",
        ),
    ] {
        let f = dir.join(format!("{name}.csv"));
        std::fs::write(&f, body).unwrap();
        let got = check(
            name,
            &format!(
                "name = \"x\"\n[[runs]]\ndisturbance = {{ type = \"csv\", file = \"{}\" }}\nmode = \"none\"\n",
                f.display()
            ),
        );
        assert!(
            got.starts_with("3:15: ") && got.ends_with(want),
            "{name}: {got}"
        );
    }
}

#[test]
fn bench_config_errors_name_the_file_and_line() {
    let bench = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/bench-profiles/bench.toml"
    ))
    .unwrap();
    for (name, from, to, want) in [
        (
            "nodes",
            "force = 32",
            "force = 16",
            "[nodes]: node ID 16 is used twice",
        ),
        (
            "rate",
            "rate_hz = 1000",
            "rate_hz = 0",
            "[loop] rate_hz 0 must be in (0, 10000]",
        ),
        (
            "cutoff",
            "cutoff_hz = 4.0",
            "cutoff_hz = 900.0",
            "gcf1.cutoff_hz 900 must be in (0, 500)",
        ),
        (
            "typo",
            "[force_loop]",
            "[force_loops]",
            "unknown field `force_loops`",
        ),
    ] {
        let p = tmp(&format!("bench-{name}.toml"));
        assert!(bench.contains(from), "{from}");
        std::fs::write(&p, bench.replacen(from, to, 1)).unwrap();
        let o = hivc(&[
            "check",
            "bench-profiles/smoke.toml",
            "--bench",
            p.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(&p.display().to_string()) && err.contains(want),
            "{name}: {err}"
        );
    }
}
