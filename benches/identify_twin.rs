//! #24 point 5, the twin's proof on rigs it was not tuned on. Per seed: a plant with every
//! parameter identify fits moved by a random factor in 0.7–1.3 (a seeded splitmix64; the
//! load cell's offset by ±3 N), the identification profile recorded on it lock-step,
//! `identify` from the shipped plant, then
//! - every parameter the report calls identified within 10 % of the rig's (the rig is the
//!   moved plant file, which identify never sees),
//! - the held-out runs' force NRMSE ≤ 5 %,
//! - the compensators' mean enhancement on the twin within 3 points of the rig's (2 mm sines
//!   at 0.5, 1 and 2 Hz, gcf1, gcf2_gcf3 and compound against none),
//! - the identification's wall time (goal: a two-minute recording in under a minute).
//!
//! It reports, met / NOT met per goal; it does not fail on a goal.
//! Run: `cargo bench --bench identify_twin` (HIVC_SEEDS=N, default 3; HIVC_BENCH_SMOKE=1:
//! one seed, 20 segments in the fit, no ratios).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// (section, key, what identify calls it) of every moved parameter.
const MOVED: [(&str, &str, &str); 15] = [
    (
        "[tested.valve]",
        "k_sv_m_per_v",
        "tested.valve.k_sv_m_per_v",
    ),
    ("[tested.valve]", "u_sat_v", "tested.valve.u_sat_v"),
    ("[tested.valve]", "omega_rad_s", "tested.valve.omega_rad_s"),
    (
        "[tested.cylinder]",
        "c_ip_m3_s_pa",
        "tested.cylinder.c_ip_m3_s_pa",
    ),
    (
        "[tested.friction]",
        "coulomb_n",
        "tested.friction.coulomb_n",
    ),
    (
        "[tested.friction]",
        "viscous_n_s_m",
        "tested.friction.viscous_n_s_m",
    ),
    (
        "[disturbance.valve]",
        "k_sv_m_per_v",
        "disturbance.valve.k_sv_m_per_v",
    ),
    (
        "[disturbance.valve]",
        "u_sat_v",
        "disturbance.valve.u_sat_v",
    ),
    (
        "[disturbance.valve]",
        "omega_rad_s",
        "disturbance.valve.omega_rad_s",
    ),
    (
        "[disturbance.cylinder]",
        "c_ip_m3_s_pa",
        "disturbance.cylinder.c_ip_m3_s_pa",
    ),
    (
        "[disturbance.friction]",
        "coulomb_n",
        "disturbance.friction.coulomb_n",
    ),
    (
        "[disturbance.friction]",
        "viscous_n_s_m",
        "disturbance.friction.viscous_n_s_m",
    ),
    ("[fluid]", "beta_e_pa", "fluid.beta_e_pa"),
    ("[coupling]", "k_n_m", "coupling.k_n_m"),
    (
        "[sensors]",
        "force_zero_offset_n",
        "sensors.force_zero_offset_n",
    ),
];

const RATIOS_PROFILE: &str = r#"name = "twin-ratios"
[defaults]
settle_s = 0.5
[[matrix]]
disturbance = "sine"
amplitude_mm = [2.0]
frequency_hz = [0.5, 1.0, 2.0]
cycles = 4
mode = ["none", "gcf1", "gcf2_gcf3", "compound"]
"#;

/// splitmix64: a seeded stream of uniform numbers in [0, 1), the same on every machine.
struct Stream(u64);

impl Stream {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The shipped plant with each MOVED field set: a factor on the shipped value (static
/// friction with the Coulomb's), the offset in N. Returns the file and the rig's values.
fn rig(seed: u64, dir: &Path) -> (PathBuf, Vec<(String, f64)>) {
    let text = std::fs::read_to_string("bench-profiles/plant.toml").expect("plant.toml");
    let mut s = Stream(seed);
    let draws: Vec<f64> = MOVED.iter().map(|_| s.next()).collect();
    let mut values = Vec::new();
    let mut out = Vec::new();
    let mut section = String::new();
    for line in text.lines() {
        if line.starts_with('[') {
            section = line.trim().to_string();
            out.push(line.to_string());
            if section == "[sensors]" {
                let offset_n = 6.0 * draws[14] - 3.0;
                out.push(format!("force_zero_offset_n = {offset_n:e}"));
                values.push((MOVED[14].2.to_string(), offset_n));
            }
            continue;
        }
        let key = line.split('=').next().unwrap_or("").trim();
        let key = if key == "static_n" { "coulomb_n" } else { key };
        let found = MOVED.iter().position(|m| m.0 == section && m.1 == key);
        match found {
            Some(i) if i < 14 => {
                let v: f64 = line
                    .split('=')
                    .nth(1)
                    .and_then(|r| r.split('#').next())
                    .and_then(|v| v.trim().parse().ok())
                    .expect("a number");
                let f = 0.7 + 0.6 * draws[i];
                let name = line.split('=').next().unwrap_or("").trim();
                out.push(format!("{name} = {:e}", v * f));
                if name != "static_n" {
                    values.push((MOVED[i].2.to_string(), v * f));
                }
            }
            _ => out.push(line.to_string()),
        }
    }
    let path = dir.join(format!("rig-{seed}.toml"));
    std::fs::write(&path, out.join("\n") + "\n").expect("write the rig");
    (path, values)
}

fn hivc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("run hivc-bench")
}

fn ok(o: &std::process::Output, what: &str) -> bool {
    if !o.status.success() {
        eprintln!("{what}: {}", String::from_utf8_lossy(&o.stderr));
    }
    o.status.success()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("read json")).expect("json")
}

/// Mean enhancement per (condition, mode) of a campaign.
fn ratios(dir: &Path) -> Vec<(String, f64)> {
    json(&dir.join("summary.json"))["runs"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|r| {
            Some((
                format!(
                    "{} {}",
                    r["disturbance_label"].as_str()?,
                    r["mode"].as_str()?
                ),
                r["mean_enhancement_pct"].as_f64()?,
            ))
        })
        .collect()
}

/// One seed: (parameters within 10 %, worst held-out force NRMSE, worst ratio gap, seconds).
fn one_seed(seed: u64, out: &Path, smoke: bool) -> Option<(bool, f64, f64, f64)> {
    let (plant, values) = rig(seed, out);
    let rec = out.join(format!("rec-{seed}"));
    let _ = std::fs::remove_dir_all(&rec);
    let p = plant.to_str()?;
    let o = hivc(&[
        "run",
        "bench-profiles/identify.toml",
        "--plant",
        p,
        "--out",
        rec.to_str()?,
        "--beyond-margin",
    ]);
    if !ok(&o, "record") {
        return None;
    }
    let twin = out.join(format!("twin-{seed}.toml"));
    let _ = std::fs::remove_file(&twin);
    let _ = std::fs::remove_dir_all(out.join(format!("twin-{seed}-identify")));
    let segs = if smoke { "20" } else { "60" };
    let start = Instant::now();
    let o = hivc(&[
        "identify",
        rec.to_str()?,
        "--out",
        twin.to_str()?,
        "--max-segments",
        segs,
    ]);
    let seconds = start.elapsed().as_secs_f64();
    if !ok(&o, "identify") {
        return None;
    }
    let report = json(&out.join(format!("twin-{seed}-identify/identify.json")));
    let mut within = true;
    for p in report["parameters"].as_array()? {
        let (name, det) = (p["name"].as_str()?, p["determination"].as_str()?);
        let Some(v) = p["value"].as_f64().filter(|_| det == "identified") else {
            continue;
        };
        let truth = values.iter().find(|(n, _)| n == name)?.1;
        let off = if name.ends_with("offset_n") {
            (v - truth).abs() / 20.0
        } else {
            (v / truth - 1.0).abs()
        };
        if off > 0.10 {
            within = false;
        }
        println!(
            "  seed {seed}: {name:40} rig {truth:.4e} twin {v:.4e} ({:+.1} %)",
            100.0 * (v / truth - 1.0)
        );
    }
    let nrmse = report["held_out"]
        .as_array()?
        .iter()
        .filter_map(|r| r["nrmse"]["force_n"].as_f64())
        .fold(0.0, f64::max);
    let gap = if smoke {
        f64::NAN
    } else {
        ratio_gap(seed, out, p, twin.to_str()?)?
    };
    Some((within, nrmse, gap, seconds))
}

/// The largest |twin − rig| of the mean enhancement over the ratios profile's cells.
fn ratio_gap(seed: u64, out: &Path, rig: &str, twin: &str) -> Option<f64> {
    let prof = out.join("twin-ratios.toml");
    std::fs::write(&prof, RATIOS_PROFILE).ok()?;
    let mut got = Vec::new();
    for (name, plant) in [("rig", rig), ("twin", twin)] {
        let dir = out.join(format!("ratios-{name}-{seed}"));
        let _ = std::fs::remove_dir_all(&dir);
        let o = hivc(&[
            "run",
            prof.to_str()?,
            "--plant",
            plant,
            "--out",
            dir.to_str()?,
            "--beyond-margin",
        ]);
        if !ok(&o, name) {
            return None;
        }
        got.push(ratios(&dir));
    }
    let mut worst: f64 = 0.0;
    for (cell, r) in &got[0] {
        if let Some((_, t)) = got[1].iter().find(|(c, _)| c == cell) {
            println!("  seed {seed}: {cell:28} rig {r:6.1} %  twin {t:6.1} %");
            worst = worst.max((r - t).abs());
        }
    }
    Some(worst)
}

fn main() {
    let smoke = std::env::var("HIVC_BENCH_SMOKE").is_ok();
    let seeds: u64 = if smoke {
        1
    } else {
        std::env::var("HIVC_SEEDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(3)
    };
    let out = std::env::temp_dir().join(format!("hivc-identify-twin-{}", std::process::id()));
    std::fs::create_dir_all(&out).expect("temp folder");
    let mut all = Vec::new();
    for seed in 1..=seeds {
        match one_seed(seed, &out, smoke) {
            Some(r) => all.push(r),
            None => println!("seed {seed}: failed (said above)"),
        }
    }
    let met = |b: bool| if b { "met" } else { "NOT met" };
    for (i, (within, nrmse, gap, s)) in all.iter().enumerate() {
        println!(
            "seed {}: identified within 10 %: {}; held-out force NRMSE {:.1} % ({}); ratio gap {:.1} points ({}); identify {s:.1} s ({})",
            i + 1,
            met(*within),
            100.0 * nrmse,
            met(*nrmse <= 0.05),
            gap,
            if gap.is_nan() {
                "not measured".to_string()
            } else {
                met(*gap <= 3.0).to_string()
            },
            met(*s < 60.0)
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
