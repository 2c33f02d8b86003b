//! Gcf2 and Gcf3 learn from the force error beyond its noise (issue #20): four times the
//! shipped sensor noise on a sine whose error is mostly that noise must not drive Gcf3's Kp to
//! its bound (it did, 1.100 × nominal all window long), while a larger error still raises it.
//! The expectation is the dead zone's purpose, not a figure of the code: noise alone, near
//! nominal; the error, up.

use crate::common::*;

/// The mean of Gcf3's Kp over the evaluation window of each gcf2_gcf3 run, as a ratio of the
/// shipped Kp (0.25), by disturbance label.
fn kp_ratios(dir: &std::path::Path) -> Vec<(String, f64)> {
    let s = json(&dir.join("summary.json"));
    s["runs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["mode"] == "gcf2_gcf3")
        .map(|r| {
            let log = Csv::read(&dir.join(r["csv"].as_str().expect("a log")));
            let window = log.column("window");
            let kp = log.numbers("kp_gain");
            let inside: Vec<f64> = kp
                .iter()
                .zip(&window)
                .filter(|(_, w)| **w == "true")
                .map(|(k, _)| k / 0.25)
                .collect();
            let mean = inside.iter().sum::<f64>() / inside.len() as f64;
            (r["disturbance_label"].as_str().unwrap().to_string(), mean)
        })
        .collect()
}

#[test]
fn noise_alone_does_not_drive_gcf3_to_its_bound() {
    let plant_file = plant_with_four_times_the_noise("adapt-noise4");
    let profile = "name = \"adapt\"\nseed = 1\n[defaults]\nsettle_s = 0.5\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [0.5]\nfrequency_hz = [0.2, 0.5]\nduration_s = 6.0\nmode = [\"none\", \"gcf2_gcf3\"]\n";
    let play = |name: &str, bench: Option<&std::path::Path>| {
        let mut args = vec!["--plant", plant_file.to_str().unwrap()];
        if let Some(b) = bench {
            args.extend(["--bench", b.to_str().unwrap()]);
        }
        let (o, dir) = run_profile(name, profile, &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        kp_ratios(&dir)
    };
    let shipped = play("adapt-shipped", None);
    println!("dead zone 3 sigma: {shipped:?}");
    let (noise_only, larger) = (shipped[0].1, shipped[1].1);
    assert!(noise_only < 1.03, "0.5 mm 0.2 Hz: Kp x{noise_only:.3}");
    assert!(larger > noise_only + 0.02, "0.5 mm 0.5 Hz: Kp x{larger:.3}");
    // without the dead zone the same noise holds it at its bound
    let off = bench_with(
        "adapt-off",
        &[(
            "dead_zone_sigmas = 3.0        #",
            "dead_zone_sigmas = 0.0        #",
        )],
    );
    let pinned = play("adapt-off", Some(&off));
    println!("no dead zone: {pinned:?}");
    assert!(pinned[0].1 > 1.09, "{pinned:?}");
}
