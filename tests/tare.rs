//! `hivc-bench tare` on the in-process emulator with a load cell whose zero is off: it
//! measures the zero, writes it into the bench file (comments kept, through a symlink), the
//! tared bench gives the results of an ideal load cell, and a loaded or unsteady cell is
//! refused with nothing written.

use crate::common::*;

fn plant_with_offset(name: &str, offset_n: f64) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo("bench-profiles/plant.toml")).unwrap();
    assert!(text.contains("force_sigma_n = "));
    let text = text.replace(
        "force_sigma_n = ",
        &format!("force_zero_offset_n = {offset_n}\nforce_sigma_n = "),
    );
    let p = tmp(&format!("{name}-plant.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

const PROFILE: &str = r#"name = "tare"
[[runs]]
disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 2.0, cycles = 2 }
mode = "compound"
"#;

/// The measured force before the loop closes (the bench at rest).
fn force_at_rest(out: &std::path::Path) -> f64 {
    let csv = Csv::read(&csvs(out)[0]);
    let f = csv.numbers("force_n");
    f[5..25].iter().sum::<f64>() / 20.0
}

#[test]
fn the_tare_removes_the_zero_error_and_is_kept_in_the_bench_file() {
    let plant = plant_with_offset("tare", 137.5);
    let bench = bench_with("tare", &[]);
    let link = tmp("tare-link.toml");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&bench, &link).unwrap();
    let (p, l) = (plant.to_str().unwrap(), link.to_str().unwrap());
    let o = hivc(&["tare", "--bench", l, "--plant", p, "--write"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("137.5"), "{text}");
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    let written = std::fs::read_to_string(&bench).unwrap();
    assert!(
        written.contains("# hivc-bench bench configuration"),
        "comments kept"
    );
    let cfg = bench_config::BenchConfig::load(&bench).unwrap();
    assert!(
        (cfg.tare().force_offset_n - 137.5).abs() < 0.3,
        "{:?}",
        cfg.tare()
    );
    // ideal cell, untared; offset cell, untared; offset cell, tared
    let (o1, ideal) = run_profile("tare-ideal", PROFILE, &[]);
    let (o2, off) = run_profile("tare-off", PROFILE, &["--plant", p]);
    let (o3, tared) = run_profile("tare-tared", PROFILE, &["--plant", p, "--bench", l]);
    assert!(o1.status.success() && o2.status.success() && o3.status.success());
    let (f1, f2, f3) = (
        force_at_rest(&ideal),
        force_at_rest(&off),
        force_at_rest(&tared),
    );
    assert!(f1.abs() < 2.0, "an ideal cell reads ~0 at rest: {f1}");
    assert!((f2 - 137.5).abs() < 2.0, "the zero error shows: {f2}");
    assert!((f3 - f1).abs() < 0.5, "tared like ideal: {f1} vs {f3}");
    let m = json(&tared.join("manifest.json"));
    assert!((m["tare"]["force_offset_n"].as_f64().unwrap() - 137.5).abs() < 0.3);
    assert_eq!(m["tare"]["force_sign"], 1.0);
}

#[test]
fn a_loaded_cell_or_bad_arguments_write_nothing() {
    let plant = plant_with_offset("loaded", 800.0);
    let bench = bench_with("loaded", &[]);
    let before = std::fs::read(&bench).unwrap();
    let b = bench.to_str().unwrap();
    let o = hivc(&[
        "tare",
        "--bench",
        b,
        "--plant",
        plant.to_str().unwrap(),
        "--write",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("reads 800."), "{err}");
    assert!(
        err.contains("that is a load, not a zero error; nothing written"),
        "{err}"
    );
    assert_eq!(std::fs::read(&bench).unwrap(), before);
    for args in [&["--sign", "2"][..], &["--samples", "0"][..]] {
        let mut a = vec!["tare", "--bench", b, "--write"];
        a.extend_from_slice(args);
        let o = hivc(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
    }
    assert_eq!(std::fs::read(&bench).unwrap(), before);
    // a bench file that is not a valid tare target is refused whole
    let o = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--bench",
        &bench_with(
            "sign",
            &[(
                "layout = \"hivc\"",
                "layout = \"hivc\"\n\n[tare]\nforce_sign = 0.5",
            )],
        )
        .to_string_lossy(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("tare.force_sign"));
}

#[test]
fn the_tare_judge_refuses_a_bench_that_is_not_at_rest() {
    use hivc_bench::rig::tare::{TareError, judge};
    let cfg = bench_config::BenchConfig::shipped();
    let wobbly: Vec<f64> = (0..1000).map(|k| 100.0 * (k as f64 * 0.1).sin()).collect();
    assert!(matches!(
        judge(&cfg, &wobbly, 1000),
        Err(TareError::NotAtRest { .. })
    ));
    assert!(matches!(
        judge(&cfg, &wobbly[..10], 1000),
        Err(TareError::Missing { got: 10, .. })
    ));
    let t = judge(&cfg, &[1.0, 3.0], 2).unwrap();
    assert_eq!((t.mean_n, t.std_n), (2.0, 1.0));
}

/// `tare --write` keeps every comment (end-of-line ones too), CRLF line endings and the file's
/// mode; a second `tare --write` of the file while the first measures is refused at once, and
/// a bench file edited while the tare measures is not overwritten (issue #21).
#[test]
fn tare_write_keeps_the_file_and_loses_no_race() {
    use std::os::unix::fs::PermissionsExt;
    let plant = plant_with_offset("tare-crlf", 61.25);
    let p = plant.to_str().unwrap();
    let text = std::fs::read_to_string(repo("bench-profiles/bench.toml")).unwrap()
        + "\n[tare]  # zeroed by hand\nforce_offset_n = 1.0   # 2026-01-01, before the new cell\nforce_sign = 1.0 # rod up\n";
    let bench = tmp("tare-crlf-bench.toml");
    std::fs::write(&bench, text.replace('\n', "\r\n")).unwrap();
    std::fs::set_permissions(&bench, std::fs::Permissions::from_mode(0o600)).unwrap();
    let b = bench.to_str().unwrap();
    let o = hivc(&["tare", "--bench", b, "--plant", p, "--write"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let written = std::fs::read_to_string(&bench).unwrap();
    for kept in [
        "[tare]  # zeroed by hand\r\n",
        "   # 2026-01-01, before the new cell\r\n",
        "force_sign = 1.0 # rod up\r\n",
        "# hivc-bench bench configuration",
    ] {
        assert!(written.contains(kept), "{kept:?} kept:\n{written}");
    }
    assert!(written.contains("force_offset_n = 61.2"), "{written}");
    assert_eq!(
        written.matches('\n').count(),
        written.matches("\r\n").count(),
        "CRLF kept"
    );
    assert_eq!(
        written.lines().count(),
        text.lines().count(),
        "no line added or lost"
    );
    let mode = std::fs::metadata(&bench).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);

    // two at once: the second is refused before it measures; the file has the first's value
    let slow = |plant: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args([
                "tare",
                "--bench",
                b,
                "--plant",
                plant,
                "--write",
                "--samples",
                "300000",
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let other = plant_with_offset("tare-other", -42.0);
    let first = slow(p);
    std::thread::sleep(std::time::Duration::from_millis(300));
    let started = std::time::Instant::now();
    let second = slow(other.to_str().unwrap()).wait_with_output().unwrap();
    let first_done = first.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(err.contains("another `tare --write` holds"), "{err}");
    assert!(started.elapsed().as_secs_f64() < 60.0);
    assert!(
        first_done.status.success(),
        "{}",
        String::from_utf8_lossy(&first_done.stderr)
    );
    assert!(String::from_utf8_lossy(&first_done.stdout).contains("written to"));
    let cfg = bench_config::BenchConfig::load(&bench).unwrap();
    assert!(
        (cfg.tare().force_offset_n - 61.25).abs() < 0.3,
        "{:?}",
        cfg.tare()
    );

    // an edit while the tare measures wins: the tare says so and writes nothing
    let racing = slow(other.to_str().unwrap());
    std::thread::sleep(std::time::Duration::from_millis(300));
    let edited = std::fs::read_to_string(&bench).unwrap() + "# edited meanwhile\r\n";
    std::fs::write(&bench, &edited).unwrap();
    let lost = racing.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&lost.stderr);
    assert_eq!(lost.status.code(), Some(1), "{err}");
    assert!(err.contains("changed while the tare measured"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&bench).unwrap(),
        edited,
        "the edit is kept"
    );
}
