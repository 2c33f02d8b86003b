//! A structured arbitrary profile and bench config: if `check` accepts them, a short
//! lock-step campaign runs on the in-process emulator. It must not panic (libFuzzer aborts on
//! a panic in any thread), it must end, its manifest must be valid JSON with a final outcome,
//! and every CSV line must be whole. Numbers come as any f64 (NaN, ±inf, huge, tiny).
//! Left out: `controller_panic` (a panic on purpose) and `controller_stall` (it only spins).
#![no_main]

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use hivc_bench::campaign::play::{self as campaign, Options};
use hivc_bench::output::runlog::{CsvOptions, CsvRows};
use hivc_bench::output::outdir::{OutDir, Reuse};
use bench_config::RawBench;
use hivc_bench::plan::profile;
use libfuzzer_sys::arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;

/// Most cycles of a campaign worth running per case.
const MAX_CYCLES: u64 = 4000;

/// A float the way TOML writes it.
fn t(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:?}")
    }
}

/// Mostly plausible numbers, sometimes anything.
fn num(u: &mut Unstructured, lo: f64, hi: f64) -> Result<f64> {
    Ok(match u.int_in_range(0..=9u8)? {
        0 => u.arbitrary::<f64>()?,
        1 => [f64::NAN, f64::INFINITY, -1.0, 0.0, 1e300, -1e-300][u.choose_index(6)?],
        _ => lo + (hi - lo) * (u.int_in_range(0..=1000u32)? as f64 / 1000.0),
    })
}

fn disturbance(u: &mut Unstructured) -> Result<String> {
    let a = num(u, -4.0, 4.0)?;
    Ok(match u.int_in_range(0..=4u8)? {
        0 => format!(
            "{{ type = \"sine\", amplitude_mm = {}, frequency_hz = {}, cycles = {} }}",
            t(a),
            t(num(u, 0.5, 20.0)?),
            u.int_in_range(0..=4u32)?
        ),
        1 => format!(
            "{{ type = \"step\", amplitude_mm = {}, at_s = {}, hold_s = {} }}",
            t(a),
            t(num(u, 0.0, 0.5)?),
            t(num(u, 0.0, 0.5)?)
        ),
        2 => format!(
            "{{ type = \"ramp\", amplitude_mm = {}, duration_s = {}, hold_s = {} }}",
            t(a),
            t(num(u, 0.0, 0.5)?),
            t(num(u, 0.0, 0.5)?)
        ),
        4 => format!(
            "{{ type = \"multisine\", amplitude_mm = {}, frequencies_hz = [{}, {}], period_s = {}, periods = {} }}",
            t(a),
            t(num(u, 0.0, 3.0)?),
            t(num(u, 0.0, 6.0)?),
            t(num(u, 0.0, 2.0)?),
            u.int_in_range(0..=3u32)?
        ),
        _ => format!(
            "{{ type = \"chirp\", amplitude_mm = {}, f0_hz = {}, f1_hz = {}, duration_s = {} }}",
            t(a),
            t(num(u, 0.1, 5.0)?),
            t(num(u, 0.1, 30.0)?),
            t(num(u, 0.0, 1.0)?)
        ),
    })
}

fn faults(u: &mut Unstructured) -> Result<String> {
    const KINDS: [&str; 11] = [
        "dropout", "stuck", "noise_burst", "late_tpdo", "wrong_dlc", "unknown_flood",
        "valve_fault", "supply_loss", "supply_sag", "heartbeat_loss", "bus_off",
    ];
    const DEVICES: [&str; 6] = ["valve_t", "valve_d", "force", "position_t", "position_d", "supply"];
    let mut v = Vec::new();
    for _ in 0..u.int_in_range(0..=2u8)? {
        let mut fields = vec![
            format!("kind = \"{}\"", KINDS[u.choose_index(KINDS.len())?]),
            format!("at_s = {}", t(num(u, 0.0, 1.5)?)),
        ];
        if u.arbitrary()? {
            fields.push(format!("device = \"{}\"", DEVICES[u.choose_index(DEVICES.len())?]));
        }
        if u.arbitrary()? {
            fields.push(format!("duration_s = {}", t(num(u, 0.0, 1.0)?)));
        }
        if u.arbitrary()? {
            fields.push(format!("value = {}", t(num(u, 0.0, 50.0)?)));
        }
        v.push(format!("{{ {} }}", fields.join(", ")));
    }
    Ok(format!("faults = [{}]", v.join(", ")))
}

fn limits(u: &mut Unstructured) -> Result<String> {
    const NAMES: [(&str, &str); 8] = [
        ("force_abs_n", "max"),
        ("force_error_abs_n", "max"),
        ("position_t_abs_m", "max"),
        ("position_d_abs_m", "max"),
        ("chamber_pressure_max_pa", "max"),
        ("supply_pressure_min_pa", "min"),
        ("valve_command_abs_v", "max"),
        ("force_rate_abs_n_s", "max"),
    ];
    const ACTIONS: [&str; 4] = ["indicate", "hold", "stop", "estop"];
    let mut s = String::from("[limits]\n");
    for _ in 0..u.int_in_range(0..=3u8)? {
        let (name, key) = NAMES[u.choose_index(8)?];
        let scale = match name {
            "position_t_abs_m" | "position_d_abs_m" => 0.02,
            "valve_command_abs_v" => 9.5,
            "supply_pressure_min_pa" | "chamber_pressure_max_pa" => 1e7,
            "force_rate_abs_n_s" => 2e6,
            _ => 8000.0,
        };
        s += &format!(
            "{name} = {{ {key} = {}, action = \"{}\" }}\n",
            t(num(u, 0.0, scale)?),
            ACTIONS[u.choose_index(4)?]
        );
    }
    Ok(s)
}

/// The shipped bench with a few numbers changed.
fn bench(u: &mut Unstructured) -> Result<RawBench> {
    let mut b = RawBench::shipped();
    for _ in 0..u.int_in_range(0..=3u8)? {
        let v = num(u, 0.0, 2.0)?;
        match u.int_in_range(0..=11u8)? {
            0 => b.force_loop.kp = v,
            1 => b.force_loop.kd = v * 1e-3,
            2 => b.gcf3.max_gain_ratio = v,
            3 => b.gcf2.k_adapt_max_pa = v * 1e6,
            4 => b.sequence.taper_s = v,
            5 => b.sequence.ramp_s = v,
            6 => b.timeouts.max_hold_s = v * 5.0,
            7 => b.timeouts.hold_release_s = v,
            8 => b.loop_.rx_deadline_fraction = v,
            9 => b.plant_constants.p_0_pa = v * 1e7,
            10 => b.gcf1.cutoff_hz = v * 10.0,
            _ => b.disturbance_loop.kp_v_per_m = v * 150.0,
        }
    }
    Ok(b)
}

fn case(u: &mut Unstructured) -> Result<(RawBench, String)> {
    const MODES: [&str; 5] = ["none", "gcf1", "gcf2_gcf3", "compound", "cross_ff"];
    let b = bench(u)?;
    let mut p = format!(
        "name = \"fuzz\"\n[defaults]\nsettle_s = {}\nforce_setpoint_n = {}\n{}",
        t(num(u, 0.0, 0.3)?),
        t(num(u, -500.0, 500.0)?),
        limits(u)?
    );
    for _ in 0..u.int_in_range(1..=2u8)? {
        p += &format!(
            "[[runs]]\ndisturbance = {}\nmode = \"{}\"\n{}\n",
            disturbance(u)?,
            MODES[u.choose_index(5)?],
            faults(u)?
        );
    }
    Ok((b, p))
}

static CASE: AtomicU64 = AtomicU64::new(0);

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    let Ok((raw, text)) = case(&mut u) else { return };
    let Ok(cfg) = raw.clone().validate() else { return };
    let Ok(plan) = profile::parse(&text, Path::new("fuzz.toml"), &cfg) else { return };
    // HIVC_FUZZ_DUMP=DIR writes the case as bench.toml + profile.toml (to reproduce by hand)
    if let Some(d) = std::env::var_os("HIVC_FUZZ_DUMP") {
        let d = Path::new(&d);
        let _ = std::fs::create_dir_all(d);
        let _ = std::fs::write(d.join("bench.toml"), toml::to_string(&raw).unwrap_or_default());
        let _ = std::fs::write(d.join("profile.toml"), &text);
    }
    if plan.budget.cycles > MAX_CYCLES {
        return;
    }
    let root = std::env::temp_dir().join(format!("hivc-fuzz-{}", std::process::id()));
    let out = root.join(CASE.fetch_add(1, Ordering::Relaxed).to_string());
    let mut dir = OutDir::open(&out, Reuse::Refuse).expect("a fresh folder");
    // one job or two (the parallel path), every N-th row or all of them
    let jobs = 1 + (data.first().copied().unwrap_or(0) & 1) as usize;
    let rows = match data.get(1).copied().unwrap_or(0) % 3 {
        0 => CsvRows::Full,
        1 => CsvRows::Every(7),
        _ => CsvRows::Full,
    };
    let opts = Options {
        jobs,
        csv: CsvOptions { rows, gzip: false },
        ..Options::new(vcan_sim::PlantParams::default(), true)
    };
    let o = campaign::run_campaign(&plan, &cfg, &opts, &mut dir, &mut |_, _| {}).expect("the first manifest is written");
    drop(dir);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).expect("manifest")).expect("valid JSON");
    let outcome = m["outcome"].as_str().expect("an outcome");
    assert!(outcome == "completed" || outcome == "aborted", "{outcome}");
    assert_eq!(o.completed(), outcome == "completed");
    for e in std::fs::read_dir(&out).expect("out") {
        let p = e.expect("entry").path();
        // results.csv quotes its texts (reasons hold commas): read as CSV, a row per run
        if p.file_name().is_some_and(|f| f == "results.csv") {
            let mut r = csv::Reader::from_path(&p).expect("results.csv");
            let n = r.headers().expect("a header").len();
            let rows: Vec<csv::StringRecord> = r.records().map(|x| x.expect("a whole row")).collect();
            assert!(rows.iter().all(|x| x.len() == n), "rows as wide as the header");
            assert_eq!(rows.len(), o.entries.len(), "a row per run");
            continue;
        }
        if p.extension().is_some_and(|x| x == "csv") {
            let t = std::fs::read_to_string(&p).expect("csv");
            let mut lines = t.lines();
            let n = lines.next().map_or(0, |h| h.split(',').count());
            // a run's log has the cycle record's columns, the frequency response its own
            let response = p.file_name().is_some_and(|f| f == "frequency_response.csv");
            let want = hivc_bench::output::summary::FREQUENCY_RESPONSE_HEADER.split(',').count();
            assert!(if response { n == want } else { n > 20 }, "a header");
            assert!(t.ends_with('\n'), "the last line is whole");
            for l in lines {
                assert_eq!(l.split(',').count(), n, "a whole line: {l}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&out);
    // how many cases got past `check` and ran, for the record
    let _ = std::fs::write(root.join("campaigns-run"), CASE.load(Ordering::Relaxed).to_string());
});
