//! Every error path of `hivc-bench check`, each with its exact message (after `file:`), so an
//! engineer can rely on what the tool says: the line and column point at the offending
//! value, for profiles, CSV trajectories, bench.toml and plant.toml alike. Bad input exits 2.

use crate::common::{self, hivc, repo, tmp};

const STEP: &str =
    r#"disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }"#;

/// Runs `check` on `text` as a profile; returns stderr after `error: FILE:`.
fn check(name: &str, text: &str) -> String {
    let p = tmp(&format!("check-{name}.toml"));
    std::fs::write(&p, text).unwrap();
    let o = hivc(&["check", p.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{name}: bad input exits 2");
    let err = String::from_utf8_lossy(&o.stderr).trim_end().to_string();
    let prefix = format!("error: {}:", p.display());
    assert!(err.starts_with(&prefix), "{name}: names the file: {err}");
    err.replace(&prefix, "")
}

fn run(d: &str) -> String {
    format!("name = \"x\"\n[[runs]]\ndisturbance = {d}\nmode = \"none\"\n")
}

#[test]
fn every_profile_error_has_its_exact_message() {
    let cases: Vec<(&str, String, &str)> = vec![
        ("syntax", "name = \"x\"\n[[runs]\n".into(), "2:8: unclosed array table, expected `]`"),
        ("no-name", format!("[[runs]]\n{STEP}\nmode = \"none\"\n"), "1:1: missing field `name`"),
        ("unknown-key", format!("name = \"x\"\ncolour = 1\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "2:1: unknown field `colour`, expected one of `name`, `description`, `seed`, `defaults`, `runs`, `matrix`, `paper`, `limits`"),
        ("misspelt-key", format!("name = \"x\"\ndescripton = \"d\"\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "2:1: unknown field `descripton`, expected one of `name`, `description`, `seed`, `defaults`, `runs`, `matrix`, `paper`, `limits`; did you mean `description`?"),
        ("misspelt-type", run(r#"{ type = "sinus", amplitude_mm = 1.0 }"#), "3:24: unknown variant `sinus`, expected one of `sine`, `step`, `ramp`, `chirp`, `multisine`, `csv`; did you mean `sine`?"),
        ("no-runs", "name = \"x\"\n".into(), "1:1: the profile has no runs ([[runs]] or [[matrix]])"),
        ("unsafe-name", format!("name = \"../../x\"\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "1:8: name: `../../x` is not a safe profile name (1-100 of A-Z a-z 0-9 . _ -, not starting with . or -)"),
        ("unsafe-run-name", format!("name = \"x\"\n[[runs]]\nname = \"a/b\"\n{STEP}\nmode = \"none\"\n"), "3:8: runs[#1].name: `a/b` is not a safe run name (1-100 of A-Z a-z 0-9 . _ -, not starting with . or -)"),
        ("mode", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"dob\"\n"), "4:8: runs[#1].mode: unknown compensation mode `dob` (this build has: none, gcf1, gcf2_gcf3, compound, cross_ff, own_motion_ff)"),
        ("type", run(r#"{ type = "square", amplitude_mm = 1.0 }"#), "3:24: unknown variant `square`, expected one of `sine`, `step`, `ramp`, `chirp`, `multisine`, `csv`"),
        ("missing-field", run(r#"{ type = "sine", amplitude_mm = 1.0 }"#), "3:15: missing field `frequency_hz`"),
        ("stroke", run(r#"{ type = "sine", amplitude_mm = 30.0, frequency_hz = 1.0, cycles = 2 }"#), "3:47: runs[#1].disturbance.amplitude_mm: amplitude 30 mm is outside the ±25 mm stroke half"),
        ("limit", run(r#"{ type = "sine", amplitude_mm = 21.0, frequency_hz = 1.0, cycles = 2 }"#), "3:47: runs[#1].disturbance.amplitude_mm: amplitude 21 mm exceeds the position limit position_d_abs_m = 20 mm"),
        ("zero", run(r#"{ type = "step", amplitude_mm = 0.0, at_s = 0.5, hold_s = 1.0 }"#), "3:47: runs[#1].disturbance.amplitude_mm: amplitude_mm must not be 0 (no motion: nothing to measure)"),
        ("nan-amplitude", run(r#"{ type = "step", amplitude_mm = nan, at_s = 0.5, hold_s = 1.0 }"#), "3:47: runs[#1].disturbance.amplitude_mm: amplitude_mm must be a finite number of mm, got NaN"),
        ("inf-amplitude", run(r#"{ type = "step", amplitude_mm = inf, at_s = 0.5, hold_s = 1.0 }"#), "3:47: runs[#1].disturbance.amplitude_mm: amplitude_mm must be a finite number of mm, got inf"),
        ("freq", run(r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = -1.0, cycles = 2 }"#), "3:67: runs[#1].disturbance.frequency_hz: -1 must be positive and at most 250"),
        ("freq-high", run(r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = 300.0, cycles = 2 }"#), "3:67: runs[#1].disturbance.frequency_hz: 300 must be positive and at most 250"),
        ("cycles", run(r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 0 }"#), "3:81: runs[#1].disturbance.cycles: cycles must be at least 1"),
        ("cycles-huge", run(r#"{ type = "sine", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 1000000000 }"#), "3:81: runs[#1].disturbance.cycles: 1000000000 cycles at 1 Hz last 1000000000 s"),
        ("at", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = -1.0, hold_s = 1.0 }"#), "3:59: runs[#1].disturbance.at_s: -1 is outside [0, 1e7] (a finite number is needed)"),
        ("at-nan", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = nan, hold_s = 1.0 }"#), "3:59: runs[#1].disturbance.at_s: NaN is outside [0, 1e7] (a finite number is needed)"),
        ("at-inf", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = inf, hold_s = 1.0 }"#), "3:59: runs[#1].disturbance.at_s: inf is outside [0, 1e7] (a finite number is needed)"),
        ("hold", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 0.0 }"#), "3:73: runs[#1].disturbance.hold_s: 0 must be positive and at most 1e7"),
        ("hold-nan", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = nan }"#), "3:73: runs[#1].disturbance.hold_s: NaN must be positive and at most 1e7"),
        ("ramp", run(r#"{ type = "ramp", amplitude_mm = 1.0, duration_s = 1.0, hold_s = -1.0 }"#), "3:79: runs[#1].disturbance.hold_s: -1 is outside [0, 1e7] (a finite number is needed)"),
        ("chirp", run(r#"{ type = "chirp", amplitude_mm = 1.0, f0_hz = 0.0, f1_hz = 2.0, duration_s = 4.0 }"#), "3:61: runs[#1].disturbance.f0_hz: 0 must be positive and at most 250"),
        ("chirp-tiny-f0", run(r#"{ type = "chirp", amplitude_mm = 1.0, f0_hz = 1e-192, f1_hz = 2.0, duration_s = 4.0 }"#), "3:61: runs[#1].disturbance.f0_hz: f0_hz = 1.000e-192 makes the default lead-in (one period) 1.000e192 s; set lead_in_s or raise f0_hz"),
        ("csv-missing", run(r#"{ type = "csv", file = "/nonexistent/x.csv" }"#), "3:38: runs[#1].disturbance.file: /nonexistent/x.csv: cannot read: No such file or directory (os error 2)"),
        ("csv-dev-zero", run(r#"{ type = "csv", file = "/dev/zero" }"#), "3:38: runs[#1].disturbance.file: /dev/zero: a device, not a regular file; a configuration or trajectory file must be one"),
        ("settle-inf", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nsettle_s = inf\n"), "5:12: runs[#1].settle_s: inf is outside [0, 86400] (a finite number is needed)"),
        ("transient-too-long", "name = \"x\"\n[defaults]\ntransient_s = 1.5\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 2 }\nmode = \"none\"\n".to_string(), "3:15: defaults.transient_s: transient_s = 1.5 s leaves no whole period after it in sine-1mm-1hz (2 s at full amplitude, periods of 1 s); lower it or play more cycles"),
        ("setpoint-text", format!("name = \"x\"\n[defaults]\nforce_setpoint_n = \"1 kN\"\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:20: defaults.force_setpoint_n: invalid type: string \"1 kN\", expected a force in N (a number such as 1000.0) or a sine table { offset_n, amplitude_n, frequency_hz }"),
        ("setpoint-sine-field", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nforce_setpoint_n = {{ offset_n = 0.0, amplitude = 1.0, frequency_hz = 1.0 }}\n"), "5:38: unknown field `amplitude`, expected one of `offset_n`, `amplitude_n`, `frequency_hz`; did you mean `amplitude_n`?"),
        ("setpoint-integer", format!("name = \"x\"\n[defaults]\nforce_setpoint_n = 9500\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:20: defaults.force_setpoint_n: the set-point reaches 9500 N, beyond the force limit force_abs_n = 8000 N"),
        ("setpoint-nan", format!("name = \"x\"\n[defaults]\nforce_setpoint_n = nan\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:20: defaults.force_setpoint_n: NaN is not a finite force"),
        ("setpoint-sine-nan", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nforce_setpoint_n = {{ offset_n = 0.0, amplitude_n = nan, frequency_hz = 1.0 }}\n"), "5:52: runs[#1].force_setpoint_n.amplitude_n: NaN is not a finite force"),
        ("setpoint-over-limit", format!("name = \"x\"\n[defaults]\nforce_setpoint_n = 9500.0\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:20: defaults.force_setpoint_n: the set-point reaches 9500 N, beyond the force limit force_abs_n = 8000 N"),
        // (p_s - p_0) * A_p of the bench's [control.plant]: 9.5 MPa * 3.368 cm2 = 3199.6 N
        ("setpoint-beyond-stall", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nforce_setpoint_n = 3300.0\n"), "5:20: runs[#1].force_setpoint_n: the set-point reaches 3300 N, more than the tested cylinder can hold: (p_s - p_0) * A_p = 3199.6 N with the bench's [control.plant] (p_s 1e7 Pa, p_0 500000 Pa, A_p 0.0003368 m2)"),
        ("duplicate-runs", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "5:1: runs[#2]: run 2 (step-1mm-none) plays run 1 (step-1mm-none, from runs[#1]) again: the same condition, mode and repetition; for repeats give repetitions = N"),
        // -0 N is 0 N: the same run twice
        ("minus-zero", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nforce_setpoint_n = 0.0\n[[runs]]\n{STEP}\nmode = \"none\"\nforce_setpoint_n = -0.0\n"), "6:1: runs[#2]: run 2 (step-1mm-none-0n) plays run 1 (step-1mm-none-0n, from runs[#1]) again: the same condition, mode and repetition; for repeats give repetitions = N"),
        ("nominal-twice", "name = \"x\"\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nfrequency_hz = [1.0]\ncycles = 1\nmode = [\"none\"]\nplant_variations = [{}]\n".to_string(), "8:21: matrix[#1].plant_variations[#1]: the matrix's own plant again (no factor other than 1): it is always played; leave this variation out"),
        ("setpoint-over-narrowed", format!("name = \"x\"\n[limits]\nforce_abs_n = {{ max = 1000.0 }}\n[[runs]]\n{STEP}\nmode = \"none\"\nforce_setpoint_n = {{ offset_n = 800.0, amplitude_n = 300.0, frequency_hz = 1.0 }}\n"), "7:20: runs[#1].force_setpoint_n: the set-point reaches 1100 N, beyond the force limit force_abs_n = 1000 N"),
        ("limit-unknown", format!("name = \"x\"\n[limits]\nspeed = {{ max = 1.0, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:1: unknown field `speed`, expected one of `force_abs_n`, `force_error_abs_n`, `position_t_abs_m`, `position_d_abs_m`, `chamber_pressure_max_pa`, `supply_pressure_min_pa`, `valve_command_abs_v`, `force_rate_abs_n_s`, `oscillation_rms_n`"),
        ("limit-wider", format!("name = \"x\"\n[limits]\nforce_abs_n = {{ max = 9000.0, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:23: limits.force_abs_n.max: 9000 is wider than the bench's 8000; a profile may only narrow limits"),
        ("limit-nan", format!("name = \"x\"\n[limits]\nforce_abs_n = {{ max = nan, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:23: limits.force_abs_n.max: NaN is not a finite bound"),
        ("limit-min-on-upper", format!("name = \"x\"\n[limits]\nforce_abs_n = {{ min = 10.0, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:23: limits.force_abs_n.min: `force_abs_n` is an upper limit: it takes `max`, not `min`"),
        ("limit-min-wider", format!("name = \"x\"\n[limits]\nsupply_pressure_min_pa = {{ min = 5e6, action = \"stop\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:34: limits.supply_pressure_min_pa.min: 5000000 is wider than the bench's 7000000; a profile may only narrow limits"),
        ("limit-weaker", format!("name = \"x\"\n[limits]\nforce_abs_n = {{ max = 5000.0, action = \"indicate\" }}\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "3:40: limits.force_abs_n.action: `indicate` is weaker than the bench's `stop`; a profile may only strengthen actions"),
        ("plant-unknown", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nplant = {{ \"fluid.viscosity\" = 1.1 }}\n"), "5:31: runs[#1].plant.\"fluid.viscosity\": unknown plant parameter `fluid.viscosity` (allowed: fluid.beta_e_pa, fluid.p_s_pa, coupling.k_n_m, coupling.b_n_s_m, sensors.noise; and per side cylinder.a_p_m2, cylinder.v_g1_m3, cylinder.v_g2_m3, cylinder.c_ip_m3_s_pa, cylinder.mass_kg, valve.k_sv_m_per_v, valve.k_d, valve.omega_rad_s, valve.zeta, valve.u_sat_v, friction.coulomb_n, friction.static_n, friction.viscous_n_s_m, each also as `tested.<name>` or `disturbance.<name>`)"),
        ("plant-range", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nplant = {{ \"fluid.beta_e_pa\" = 3.0 }}\n"), "5:31: runs[#1].plant.\"fluid.beta_e_pa\": plant factor fluid.beta_e_pa = 3 is outside 0.5..2"),
        ("matrix-freq", "name = \"x\"\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nmode = [\"none\"]\n".into(), "3:15: matrix[#1].disturbance: a sine matrix needs frequency_hz"),
        ("matrix-kind", "name = \"x\"\n[[matrix]]\ndisturbance = \"ramp\"\namplitude_mm = [1.0]\nmode = [\"none\"]\n".into(), "3:15: matrix[#1].disturbance: matrix disturbance `ramp`: only sine and step matrices exist; use [[runs]] for ramp, chirp and csv"),
        ("matrix-huge", format!("name = \"x\"\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [{}]\nfrequency_hz = [{}]\nmode = [\"none\", \"gcf1\", \"compound\", \"gcf2_gcf3\", \"cross_ff\"]\n", ["1.0"; 100].join(", "), ["1.0"; 400].join(", ")), "1:1: the profile expands to 200000 runs, more than caps.max_runs = 100000 of the bench"),
        ("repetitions", format!("name = \"x\"\n[defaults]\nrepetitions = 4294967295\n[[runs]]\n{STEP}\nmode = \"none\"\n"), "1:1: the profile expands to 4294967295 runs, more than caps.max_runs = 100000 of the bench"),
        ("fault-sensor-invalid", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"sensor_invalid\", device = \"position_t\", at_s = 1.0 }}]\n"), "5:47: runs[#1].faults[#1].device: sensor_invalid needs a CiA 404 input: force or supply"),
        ("fault-no-boot-up-late", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"no_boot_up\", at_s = 0.5 }}]\n"), "5:41: runs[#1].faults[#1].at_s: 0.5: no_boot_up acts only at the bench's power-on, so at_s = 0"),
        ("fault", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"melt\", at_s = 1.0 }}]\n"), "5:20: unknown variant `melt`, expected one of `dropout`, `stuck`, `noise_burst`, `late_tpdo`, `wrong_dlc`, `unknown_flood`, `valve_fault`, `supply_loss`, `supply_sag`, `heartbeat_loss`, `sensor_invalid`, `bus_off`, `reboot`, `no_boot_up`, `controller_panic`, `controller_stall`"),
        ("fault-at-nan", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"dropout\", at_s = nan }}]\n"), "5:38: runs[#1].faults[#1].at_s: NaN is outside [0, 86400] (a finite number is needed)"),
        ("fault-noise-huge", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"noise_burst\", at_s = 0.5, value = 1e300 }}]\n"), "5:55: runs[#1].faults[#1].value: 1e300 is outside [0, 1000] (noise sigma factor of `noise_burst`)"),
        ("fault-stall-huge", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"controller_stall\", at_s = 0.5, value = 1e12 }}]\n"), "5:60: runs[#1].faults[#1].value: 1e12 is outside [1, 100000] (extra microseconds per cycle of `controller_stall`)"),
        ("fault-flood-huge", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"unknown_flood\", at_s = 0.5, value = 1e9 }}]\n"), "5:57: runs[#1].faults[#1].value: 1e9 is outside [1, 400] (frames per cycle of `unknown_flood`)"),
        // no silent zero (issue #21): below one position step, a period of too few cycles, a
        // hold shorter than the loop can play, a fault after its run's end
        ("amp-tiny", run(r#"{ type = "sine", amplitude_mm = 5e-324, frequency_hz = 1.0, cycles = 2 }"#), "3:47: runs[#1].disturbance.amplitude_mm: amplitude 5e-324 mm is less than one step of the disturbance rod's position sensor; the smallest is 0.0001 mm"),
        ("amp-below-step", run(r#"{ type = "step", amplitude_mm = -0.00005, at_s = 0.5, hold_s = 1.0 }"#), "3:47: runs[#1].disturbance.amplitude_mm: amplitude -5e-5 mm is less than one step of the disturbance rod's position sensor; the smallest is 0.0001 mm"),
        ("multisine-period-tiny", run(r#"{ type = "multisine", amplitude_mm = 1.0, frequencies_hz = [1.0], period_s = 5e-324, periods = 2 }"#), "3:92: runs[#1].disturbance.period_s: period_s = 5e-324 s is fewer than 4 loop cycles; the smallest is 0.004 s"),
        ("multisine-below-grid", run(r#"{ type = "multisine", amplitude_mm = 1.0, frequencies_hz = [1e-9, 1.0], period_s = 1.0, periods = 2, lead_in_s = 1.0 }"#), "3:75: runs[#1].disturbance.frequencies_hz[#1]: 1e-9 Hz is below the period's grid (1/period_s = 1 Hz); the lowest line is 1/period_s"),
        ("hold-tiny", run(r#"{ type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 5e-324 }"#), "3:73: runs[#1].disturbance.hold_s: 5e-324 s is fewer than 10 loop cycles; the smallest is 0.01 s"),
        ("ramp-hold-short", run(r#"{ type = "ramp", amplitude_mm = 1.0, duration_s = 0.1, hold_s = 0.0099999 }"#), "3:79: runs[#1].disturbance.hold_s: 0.0099999 s is fewer than 10 loop cycles; the smallest is 0.01 s"),
        ("ramp-short", run(r#"{ type = "ramp", amplitude_mm = 1.0, duration_s = 0.009, hold_s = 0.5 }"#), "3:65: runs[#1].disturbance.duration_s: 0.009 s is fewer than 10 loop cycles; the smallest is 0.01 s"),
        ("chirp-short", run(r#"{ type = "chirp", amplitude_mm = 1.0, f0_hz = 1.0, f1_hz = 5.0, duration_s = 0.001 }"#), "3:92: runs[#1].disturbance.duration_s: 0.001 s is fewer than 10 loop cycles; the smallest is 0.01 s"),
        ("fault-after-end", format!("name = \"x\"\n[defaults]\nsettle_s = 0.1\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"dropout\", device = \"force\", at_s = 100.0 }}]\n"), "7:56: runs[#1].faults[#1].at_s: the fault at 100 s starts after its run ends (2.117 s planned, without holds); it would never act"),
        ("fault-bus", format!("name = \"x\"\n[[runs]]\n{STEP}\nmode = \"none\"\nfaults = [{{ kind = \"bus_off\", at_s = 0.5, value = 2 }}]\n"), "5:51: runs[#1].faults[#1].value: 2 is outside [0, 1] (bus index of `bus_off`)"),
    ];
    let mut failed = Vec::new();
    for (name, text, want) in &cases {
        let got = check(name, text);
        if got != *want {
            failed.push(format!("{name}:\n  got  {got:?}\n  want {want:?}"));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
    println!("{} profile error paths checked", cases.len());
}

/// A person fixes a file in one go: every error of it at once, in the file's order, each at
/// its own line — type errors (serde alone stops at the first), a misspelt field, a wrong
/// type in another run, an error in `[defaults]` (which once hid the matrix's), an amplitude
/// beyond the stroke at its element of `amplitude_mm` (it once pointed at the frequency's
/// line) and a frequency beyond a quarter of the loop rate at its element.
#[test]
fn every_error_of_a_profile_is_said_at_once_each_at_its_line() {
    let text = r#"name = "bad"
[defaults]
settle_s = -1.0
transient_s = "x"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0, 400.0]
frequency_hz = [0.5,
  9000.0]
cycles = 2
mode = ["none", "gcf1"]
[[runs]]
disturbance = { type = "sine", amplitude_mm = 1.0, frequncy_hz = 2.0, cycles = 2 }
mode = "none"
force_setpoint_n = "1 kN"
"#;
    let err = check("all-at-once", text);
    let lines: Vec<&str> = err.lines().collect();
    let want = [
        "3:12: defaults.settle_s: -1 is outside [0, 86400] (a finite number is needed)",
        "4:15: defaults.transient_s: invalid type: string \"x\", expected a number",
        "7:22: matrix[#1].amplitude_mm[#2]: amplitude 400 mm is outside the ±25 mm stroke half",
        "9:3: matrix[#1].frequency_hz[#2]: 9000 must be positive and at most 250",
        "13:52: unknown field `frequncy_hz`",
        "15:20: runs[#1].force_setpoint_n: invalid type: string \"1 kN\", expected a force in N",
    ];
    assert_eq!(lines.len(), want.len(), "{err}");
    for (got, want) in lines.iter().zip(want) {
        assert!(got.starts_with(want), "got  {got}\nwant {want}");
    }
}

/// A run taken out for its type error does not shift the names and lines of the errors
/// after it (run 3's errors were once said as run 2's, at run 2's lines), a matrix field of
/// the other kind is refused, a [defaults] error is said once (not again at every run that
/// inherits it), and a negative limit is refused where it is written.
#[test]
fn errors_after_a_bad_run_keep_their_runs_and_lines() {
    let text = r#"name = "shift"
[defaults]
repetitions = 0
[limits]
force_abs_n = { max = -5.0 }
[[runs]]
disturbance = { type = "sine", amplitude_mm = "2.0", frequency_hz = 1.0, cycles = 2 }
mode = 7
[[runs]]
disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 2 }
mode = "none"
[[runs]]
disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = -1.0, cycles = 2 }
mode = "gcf7"
[[matrix]]
disturbance = "step"
amplitude_mm = [1.0]
lead_out_s = 1.0
mode = ["none"]
"#;
    let err = check("shift", text);
    let want = [
        "3:15: defaults.repetitions: 0 is outside",
        "5:23: limits.force_abs_n.max: -5 must be positive",
        "7:47: runs[#1].disturbance.amplitude_mm: invalid type: string \"2.0\", expected a number",
        "8:8: runs[#1].mode: invalid type: integer `7`, expected a string",
        "13:67: runs[#3].disturbance.frequency_hz: -1 must be positive and at most 250",
        "14:8: runs[#3].mode: unknown compensation mode `gcf7`",
        "18:14: matrix[#1].lead_out_s: `lead_out_s` is a sine matrix's field; this matrix is a step one",
    ];
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), want.len(), "{err}");
    for (got, want) in lines.iter().zip(want) {
        assert!(got.starts_with(want), "got  {got}\nwant {want}");
    }
}

/// The paper's values are checked like the rest: a mode this build has, a sine or step
/// cell, finite percentages of at most 100 (NaN once reached the terminal's table).
#[test]
fn paper_values_are_checked() {
    let text = r#"name = "paper"
[[runs]]
disturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 2 }
mode = "none"
[[paper]]
disturbance = "sinus"
amplitude_mm = 1.0
mode = "gcf11"
mean_pct = nan
peak_pct = inf
[[paper]]
disturbance = "step"
amplitude_mm = 1.0
mode = "gcf1"
mean_pct = 120.0
peak_pct = -30.0
"#;
    let err = check("paper", text);
    let want = [
        "6:15: paper[#1].disturbance: `sinus`: a paper value belongs to a sine or step matrix cell",
        "8:8: paper[#1].mode: unknown compensation mode `gcf11`",
        "9:12: paper[#1].mean_pct: NaN is not an enhancement in %",
        "10:12: paper[#1].peak_pct: inf is not an enhancement in %",
        "15:12: paper[#2].mean_pct: 120 is not an enhancement in %",
    ];
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), want.len(), "{err}");
    for (got, want) in lines.iter().zip(want) {
        assert!(got.starts_with(want), "got  {got}\nwant {want}");
    }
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
            "text",
            "t_s,x_mm\n0,0\n1,abc\n",
            "text.csv:3: expected two finite numbers t_s,x_mm",
        ),
        (
            "nan",
            "t_s,x_mm\n0,0\n1,nan\n",
            "nan.csv:3: expected two finite numbers t_s,x_mm",
        ),
        (
            "nan-time",
            "t_s,x_mm\n0,0\nnan,1\n",
            "nan-time.csv:3: expected two finite numbers t_s,x_mm",
        ),
        (
            "header",
            "t,x\n0,0\n1,1\n",
            "header.csv:1: the header must name the columns and their units: `t_s,x_mm` or `t_s,x_m`, got `t,x`",
        ),
        (
            "far",
            "t_s,x_mm\n0,0\n1,22\n",
            "far.csv: |x| reaches 22 mm, beyond the position limit 20 mm",
        ),
        (
            "far-m",
            "t_s,x_m\n0,0\n1,0.022\n",
            "far-m.csv: |x| reaches 22 mm, beyond the position limit 20 mm",
        ),
    ] {
        std::fs::write(dir.join(format!("{name}.csv")), body).unwrap();
        // relative to the profile's folder
        let prof = dir.join(format!("{name}.toml"));
        std::fs::write(
            &prof,
            format!("name = \"x\"\n[[runs]]\ndisturbance = {{ type = \"csv\", file = \"{name}.csv\" }}\nmode = \"none\"\n"),
        )
        .unwrap();
        let o = hivc(&["check", prof.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let got = String::from_utf8_lossy(&o.stderr).trim_end().to_string();
        assert!(
            got.contains(":3:38: runs[#1].disturbance.file: ") && got.ends_with(want),
            "{name}: {got}"
        );
    }
}

/// bench.toml and plant.toml errors, syntax and semantics, name their file, line and column.
#[test]
fn bench_and_plant_errors_name_the_file_line_and_column() {
    let bench = std::fs::read_to_string(common::repo("bench-profiles/bench.toml")).unwrap();
    let plant = std::fs::read_to_string(common::repo("bench-profiles/plant.toml")).unwrap();
    let line_of = |text: &str, s: &str| text.lines().position(|l| l.starts_with(s)).unwrap() + 1;
    let cases: Vec<(&str, bool, &str, &str, String)> = vec![
        (
            "nodes",
            true,
            "force = 32",
            "force = 16",
            format!(
                "{}:1: nodes: node ID 16 is used twice",
                line_of(&bench, "[nodes]")
            ),
        ),
        (
            "rate",
            true,
            "rate_hz = 1000",
            "rate_hz = 0",
            format!(
                "{}:11: loop.rate_hz: 0 is outside [10, 10000] (a finite number is needed)",
                line_of(&bench, "rate_hz")
            ),
        ),
        (
            "cutoff",
            true,
            "cutoff_hz = 4.0",
            "cutoff_hz = 900.0",
            format!(
                "{}:13: gcf1.cutoff_hz: 900 must be positive and at most 250",
                line_of(&bench, "cutoff_hz")
            ),
        ),
        (
            "gain-ratio",
            true,
            "max_gain_ratio = 1.1 ",
            "max_gain_ratio = nan ",
            format!(
                "{}:18: gcf3.max_gain_ratio: NaN is outside [1, 10] (a finite number is needed)",
                line_of(&bench, "max_gain_ratio")
            ),
        ),
        (
            "taper",
            true,
            "taper_s = 0.2",
            "taper_s = inf",
            format!(
                "{}:11: sequence.taper_s: inf is outside [0.001, 10] (a finite number is needed)",
                line_of(&bench, "taper_s")
            ),
        ),
        (
            "kp",
            true,
            "kp = 0.25 ",
            "kp = -0.25 ",
            format!(
                "{}:6: force_loop.kp: -0.25 must be positive and at most 100",
                line_of(&bench, "kp = ")
            ),
        ),
        (
            "interfaces",
            true,
            "interfaces = [\"sim\"]",
            "interfaces = []",
            format!(
                "{}:14: bus.interfaces: needs one or two interfaces (\"sim\" or SocketCAN names), got 0",
                line_of(&bench, "interfaces")
            ),
        ),
        (
            "p0",
            true,
            "p_0_pa = 5.0e5",
            "p_0_pa = 2.0e7",
            format!(
                "{}:10: plant_constants.p_0_pa: 20000000 Pa must be below p_s_pa (10000000 Pa)",
                line_of(&bench, "p_0_pa")
            ),
        ),
        (
            "hb",
            true,
            "heartbeat_timeout_s = 0.35",
            "heartbeat_timeout_s = 0.12",
            format!(
                "{}:23: timeouts.heartbeat_timeout_s: 0.12 s must be at least 1.5 heartbeat periods (0.15000000000000002 s), or every heartbeat looks lost",
                line_of(&bench, "heartbeat_timeout_s")
            ),
        ),
        (
            "typo",
            true,
            "[force_loop]",
            "[force_loops]",
            format!(
                "{}:2: unknown field `force_loops`, expected one of `bus`, `nodes`, `loop`, `timeouts`, `force_loop`, `disturbance_loop`, `plant_constants`, `gcf1`, `gcf2`, `gcf3`, `cross_ff`, `own_ff`, `sequence`, `limits`, `caps`, `devices`, `pdo`, `tare`; did you mean `force_loop`?",
                line_of(&bench, "[force_loop]")
            ),
        ),
        (
            "limit-missing",
            true,
            "force_abs_n = { max = 8000.0, action = \"stop\" }\n",
            "",
            format!(
                "{}:1: limits.force_abs_n: the bench must set every limit; `force_abs_n` is missing (max = ..., action = ...)",
                line_of(&bench, "[limits]")
            ),
        ),
        (
            "plant-field",
            false,
            "paper_mode = false",
            "paper_mode = false\nbogus = 1",
            format!(
                "{}:1: unknown field `bogus`, expected one of `tested`, `disturbance`, `fluid`, `coupling`, `sensors`, `integrator`, `paper_mode`",
                line_of(&plant, "paper_mode") + 1
            ),
        ),
        (
            "plant-type",
            false,
            "beta_e_pa = 8.0e8",
            "beta_e_pa = \"stiff\"",
            format!(
                "{}:13: fluid.beta_e_pa: invalid type: string \"stiff\", expected a number",
                line_of(&plant, "beta_e_pa")
            ),
        ),
        (
            "plant-step",
            false,
            "max_step_s = 1.0e-4",
            "max_step_s = 1e-12",
            format!(
                "{}:14: integrator.max_step_s: 1e-12 is outside [1e-7, 0.001] (a finite number is needed)",
                line_of(&plant, "max_step_s")
            ),
        ),
        (
            "plant-p0",
            false,
            "p_0_pa = 5.0e5",
            "p_0_pa = 2.0e7",
            format!(
                "{}:10: fluid.p_0_pa: 20000000 Pa must be below fluid.p_s_pa (10000000 Pa)",
                line_of(&plant, "p_0_pa")
            ),
        ),
    ];
    let mut failed = Vec::new();
    for (name, is_bench, from, to, want) in &cases {
        let text = if *is_bench { &bench } else { &plant };
        assert!(text.contains(from), "{name}: {from}");
        let p = tmp(&format!("cfg-{name}.toml"));
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
        let flag = if *is_bench { "--bench" } else { "--plant" };
        let o = hivc(&[
            "check",
            "bench-profiles/smoke.toml",
            flag,
            p.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr).trim_end().to_string();
        let want = format!("error: {}:{want}", p.display());
        if o.status.code() != Some(2) || !err.lines().any(|l| l == want) {
            failed.push(format!("{name}:\n  got  {err:?}\n  want {want:?}"));
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
    // an unreadable file is named, without a made-up line
    let o = hivc(&["check", "/nonexistent/p.toml"]);
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim_end(),
        "error: /nonexistent/p.toml: cannot read: No such file or directory (os error 2)"
    );
    let o = hivc(&["check", "bench-profiles/smoke.toml", "--bench", "/etc"]);
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim_end(),
        "error: /etc: a folder, not a regular file; a configuration or trajectory file must be one"
    );
}

/// `check` takes every option `run` takes and refuses what `run` would refuse.
#[test]
fn check_takes_the_options_of_run() {
    let o = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--bus",
        "sim",
        "--plant",
        "bench-profiles/plant.toml",
        "--seed",
        "3",
        "--lockstep",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.starts_with("bench-profiles/smoke.toml: ok (smoke, lock-step): 4 runs, bench time "),
        "{text}"
    );
    assert!(
        text.contains(" cycles at 1000 Hz") && text.contains("; CSVs about "),
        "{text}"
    );
    // a map that loads a bus beyond 100 % is refused, above 60 % warned
    let fast = common::bench_with("fast", &[("rate_hz = 1000", "rate_hz = 1200")]);
    let o = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--bench",
        fast.to_str().unwrap(),
        "--bus",
        "can0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("bus.map: the CAN map loads bus 0 to 111 % at 1200 Hz")
    );
    let o = hivc(&["busload", "--bus", "can0"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("on 1 bus,") && out.contains("bus 0: 92.8 % load") && !out.contains("bus 1:"),
        "{out}"
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("warning: the CAN map loads bus 0 to 93 %")
    );
    for ok in [
        "bench-profiles/smoke.toml",
        "bench-profiles/paper-table2.toml",
        "bench-profiles/paper-table3.toml",
        "bench-profiles/robustness.toml",
        "bench-profiles/off-grid.toml",
    ] {
        let o = hivc(&["check", ok]);
        assert!(
            o.status.success(),
            "{ok}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

/// Every shipped bench configuration (the VM's 100 Hz one included) passes `check`: a default
/// that does not fit a low loop rate is caught here rather than inside the VM.
#[test]
fn every_shipped_bench_config_checks() {
    for (bench, plant) in [
        ("bench-profiles/bench.toml", "bench-profiles/plant.toml"),
        (
            "bench-profiles/bench-vm-realtime.toml",
            "bench-profiles/plant-vm-realtime.toml",
        ),
    ] {
        let out = tmp(&format!("shipped-{}", bench.len()));
        let o = hivc(&[
            "check",
            "bench-profiles/smoke.toml",
            "--bench",
            bench,
            "--plant",
            plant,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            o.status.success(),
            "{bench}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

/// A run's plant factors are checked on the configured plant as the plant file is: a plant
/// near the integrator's limit (a friction sign smoothed over 35 µm/s: 686 RK4 steps per
/// 1 ms) is accepted, the same plant with half the piston mass (1372 steps) refused by
/// `check` and `run` before anything moves, naming the run and why.
#[test]
fn a_plant_factor_that_makes_the_plant_too_stiff_is_refused() {
    let plant = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    let stiff = plant.replace("smoothing_m_s = 0.002 ", "smoothing_m_s = 0.000035 ");
    assert_ne!(stiff, plant);
    let plant_file = tmp("stiff-plant.toml");
    std::fs::write(&plant_file, stiff).unwrap();
    let profile = tmp("stiff-factor.toml");
    std::fs::write(
        &profile,
        "name = \"stiff\"\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 0.5 }\nmode = \"none\"\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 0.5 }\nmode = \"none\"\nplant = { \"cylinder.mass_kg\" = 0.5 }\n",
    )
    .unwrap();
    let (p, pf) = (profile.to_str().unwrap(), plant_file.to_str().unwrap());
    let out = tmp("stiff-out");
    let _ = std::fs::remove_dir_all(&out);
    for args in [
        vec!["check", p, "--plant", pf],
        vec!["run", p, "--plant", pf, "--out", out.to_str().unwrap()],
    ] {
        let o = hivc(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("its plant factors on")
                && err.contains("stiffest motion")
                && err.contains("at most 1000 are allowed"),
            "{args:?}: {err}"
        );
    }
    assert!(!out.exists(), "nothing was written");
    // the plant itself, without the factor, checks
    let alone = tmp("stiff-alone.toml");
    std::fs::write(
        &alone,
        "name = \"stiff\"\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 0.5 }\nmode = \"none\"\n",
    )
    .unwrap();
    let o = hivc(&["check", alone.to_str().unwrap(), "--plant", pf]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Every file's errors at once: the bench's type and range errors together (a required
/// field of the wrong type no longer hides the rest of its file), the profile's type errors
/// beside a bad bench, the plant's and the profile's errors together; a type error inside an
/// internally tagged disturbance is said at its field.
#[test]
fn the_bench_plant_and_profile_errors_are_said_together() {
    let bench = std::fs::read_to_string(repo("bench-profiles/bench.toml")).unwrap();
    let plant = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    let swap = |text: &str, from: &str, to: &str| {
        assert!(text.contains(from), "{from}");
        text.replacen(from, to, 1)
    };
    let bad_bench = swap(&bench, "bitrate_bps = 1000000", "bitrate_bps = \"fast\"");
    let bad_bench = swap(&bad_bench, "max_hold_s = 10.0", "max_hold_s = -1.0");
    let bad_plant = swap(&plant, "zeta = 0.77", "zeta = -0.77");
    let bad_plant = swap(&bad_plant, "omega_rad_s = 628.0", "omega_rad_s = \"fast\"");
    // the same bad value on both sides: said at both (the second once went unsaid)
    assert_eq!(bad_plant.matches("coulomb_n = 40.0").count(), 2);
    let bad_plant = bad_plant.replace("coulomb_n = 40.0", "coulomb_n = -40.0");
    let profile = run(r#"{ type = "sine", amplitude_mm = "x", frequency_hz = 1.0, cycles = 2 }"#);
    let files = [
        ("bench", bad_bench),
        ("plant", bad_plant),
        ("profile", profile),
    ];
    let paths: Vec<_> = files
        .iter()
        .map(|(name, text)| {
            let p = tmp(&format!("together-{name}.toml"));
            std::fs::write(&p, text).unwrap();
            p
        })
        .collect();
    // what `check` says, each file named by its part (bench, plant, profile)
    let said = |args: &[&str]| {
        let o = hivc(args);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr).to_string();
        paths.iter().zip(&files).fold(e, |e, (p, (name, _))| {
            e.replace(&p.display().to_string(), name)
        })
    };
    let [bench_p, plant_p, profile_p] = [0, 1, 2].map(|i| paths[i].to_str().unwrap().to_string());
    let with_bench = said(&["check", &profile_p, "--bench", &bench_p]);
    let lines: Vec<&str> = with_bench.lines().collect();
    assert!(
        lines.iter().any(|l| l.contains("bench:")
            && l.contains("bus.bitrate_bps: invalid type: string \"fast\", expected a number")),
        "{with_bench}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.contains("bench:") && l.contains("timeouts.max_hold_s: -1 is outside")),
        "{with_bench}"
    );
    assert!(
        lines.iter().any(|l| l.contains(
            "profile:3:47: runs[#1].disturbance.amplitude_mm: invalid type: string \"x\""
        )),
        "{with_bench}"
    );
    // a bad bench: the plant's type errors are said too (its ranges need the bench's period)
    let all = said(&[
        "check", &profile_p, "--bench", &bench_p, "--plant", &plant_p,
    ]);
    assert!(all.contains("bench:7:15: bus.bitrate_bps"), "{all}");
    assert!(
        all.contains("plant:12:15: tested.valve.omega_rad_s: invalid type"),
        "{all}"
    );
    assert!(
        all.contains("profile:3:47: runs[#1].disturbance.amplitude_mm"),
        "{all}"
    );
    let with_plant = said(&["check", &profile_p, "--plant", &plant_p]);
    assert!(
        with_plant.contains("tested.valve.omega_rad_s: invalid type: string \"fast\""),
        "{with_plant}"
    );
    assert!(
        with_plant.contains("tested.valve.zeta: -0.77 must be positive"),
        "{with_plant}"
    );
    assert!(
        with_plant.contains("profile:3:47: runs[#1].disturbance.amplitude_mm"),
        "{with_plant}"
    );
    for side in ["tested", "disturbance"] {
        let want = format!("{side}.friction.coulomb_n: -40 is outside");
        assert!(with_plant.contains(&want), "{with_plant}");
    }
}

/// A `[defaults]` value is checked once, where it is written: runs that inherit it do not
/// say its error again; a run that writes its own bad value is said at the run.
#[test]
fn an_inherited_default_is_said_once_at_its_line() {
    let text = format!(
        "name = \"x\"\n[defaults]\nsettle_s = -1.0\npreload_s = -2.0\n[[runs]]\n{STEP}\nmode = \"none\"\n[[runs]]\n{STEP}\nmode = \"gcf1\"\nsettle_s = -3.0\n"
    );
    let err = check("inherited", &text);
    let lines: Vec<&str> = err.lines().collect();
    let want = [
        "3:12: defaults.settle_s: -1 is outside",
        "4:13: defaults.preload_s: -2 is outside",
        "11:12: runs[#2].settle_s: -3 is outside",
    ];
    assert_eq!(lines.len(), want.len(), "{err}");
    for (got, want) in lines.iter().zip(want) {
        assert!(got.starts_with(want), "got  {got}\nwant {want}");
    }
}
