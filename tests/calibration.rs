//! Calibration of the emulated bench against the paper (Section 2.2.2): the uncompensated
//! force loop (bench.toml's default PD) under 1 mm and 3 mm disturbance steps, closed
//! in-process in lock-step. Targets: 1 mm → ≈700 N, back in the 5 % band in ≈50 ms; 3 mm →
//! ≈1200 N, ≈80 ms, each within 15 %, and a peak that rises over 1, 2, 3 and 4 mm. Tuned to get
//! there, and only these (not in the paper): the coupling stiffness K and the valve input
//! limit with its soft knee (plant.toml), and the disturbance axis gain (bench.toml).

use std::process::Command;

fn step(amplitude_mm: f64) -> (f64, f64) {
    let dir = std::env::temp_dir().join(format!("hivc-cal-{}-{amplitude_mm}", std::process::id()));
    let prof = dir.with_extension("toml");
    std::fs::write(
        &prof,
        format!("name = \"cal\"\n[[runs]]\ndisturbance = {{ type = \"step\", amplitude_mm = {amplitude_mm}, at_s = 0.5, hold_s = 1.0 }}\nmode = \"none\"\n"),
    )
    .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let o = Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "run",
            prof.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("run-"))
                && p.extension().is_some_and(|e| e == "csv")
        })
        .unwrap();
    let text = std::fs::read_to_string(csv).unwrap();
    let rows: Vec<(f64, f64)> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[3] == "true")
        .map(|c| (c[1].parse().unwrap(), c[6].parse::<f64>().unwrap().abs()))
        .collect();
    let t0 = rows[0].0;
    let peak = rows.iter().map(|r| r.1).fold(0.0, f64::max);
    let last_out = rows
        .iter()
        .filter(|r| r.1 > 0.05 * peak)
        .map(|r| r.0)
        .fold(t0, f64::max);
    (peak, (last_out - t0) * 1e3)
}

fn within(v: f64, target: f64, tol: f64) -> bool {
    (v / target - 1.0).abs() <= tol
}

#[test]
fn step_impacts_look_like_the_papers_bench() {
    let steps: Vec<(f64, f64, f64)> = [1.0, 2.0, 3.0, 4.0]
        .iter()
        .map(|&mm| {
            let (peak, settle) = step(mm);
            println!("{mm} mm: {peak:.0} N, {settle:.0} ms");
            (mm, peak, settle)
        })
        .collect();
    let (p1, s1) = (steps[0].1, steps[0].2);
    let (p3, s3) = (steps[2].1, steps[2].2);
    assert!(within(p1, 700.0, 0.15), "1 mm peak {p1}");
    assert!(within(p3, 1200.0, 0.15), "3 mm peak {p3}");
    assert!(within(s3, 80.0, 0.15), "3 mm settling {s3} ms");
    assert!(within(s1, 50.0, 0.15), "1 mm settling {s1} ms");
    for w in steps.windows(2) {
        assert!(
            w[1].1 > w[0].1 * 1.02,
            "the uncompensated peak rises with the step: {} mm {:.0} N, {} mm {:.0} N",
            w[0].0,
            w[0].1,
            w[1].0,
            w[1].1
        );
    }
    assert!(
        p3 < 3.0 * p1,
        "the impact grows less than linearly with the step (the valve limits the speed)"
    );
}
