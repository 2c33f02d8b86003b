//! Text tables for the terminal and the README: results in the paper's layout, bus load.

use std::fmt::Write;

use bench_config::BenchConfig;

use crate::output::summary::SummaryEntry;
use crate::rt::control::Mode;

fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), crate::output::decimal::one)
}

fn num(v: Option<f64>) -> String {
    v.map_or("-".into(), crate::output::decimal::one)
}

/// What the tables need of a summary entry: made from one, or read back from a campaign's
/// `summary.json` (the field names are the summary's).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct Row {
    pub index: usize,
    pub name: String,
    pub disturbance: String,
    pub mode: Mode,
    #[serde(default)]
    pub plant_overrides: std::collections::BTreeMap<String, f64>,
    /// The set-point as the summary has it (a number, or the sine's table); absent in
    /// summaries written before it was recorded.
    #[serde(default)]
    pub force_setpoint_n: serde_json::Value,
    pub mean_abs_error_n: Option<f64>,
    pub peak_abs_error_n: Option<f64>,
    pub mean_enhancement_pct: Option<f64>,
    pub peak_enhancement_pct: Option<f64>,
    pub paper_mean_pct: Option<f64>,
    pub paper_peak_pct: Option<f64>,
    pub validity_text: String,
}

impl From<&SummaryEntry> for Row {
    fn from(e: &SummaryEntry) -> Self {
        Row {
            index: e.index,
            name: e.name.clone(),
            disturbance: e.disturbance.clone(),
            mode: e.mode,
            plant_overrides: e.plant_overrides.clone(),
            force_setpoint_n: serde_json::to_value(e.force_setpoint_n).unwrap_or_default(),
            mean_abs_error_n: e.mean_abs_error_n,
            peak_abs_error_n: e.peak_abs_error_n,
            mean_enhancement_pct: e.mean_enhancement_pct,
            peak_enhancement_pct: e.peak_enhancement_pct,
            paper_mean_pct: e.paper_mean_pct,
            paper_peak_pct: e.paper_peak_pct,
            validity_text: e.validity_text.clone(),
        }
    }
}

/// The rows of summary entries.
pub fn rows(entries: &[SummaryEntry]) -> Vec<Row> {
    entries.iter().map(Row::from).collect()
}

/// One line per run: condition, mode, errors, our ratios and the paper's.
pub fn results_table(entries: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<34} {:<13} {:>9} {:>9} {:>7} {:>7} {:>7} {:>7}  validity",
        "condition", "mode", "mean|e|N", "peak|e|N", "mean%", "paper", "peak%", "paper"
    );
    for e in entries {
        let cond = e
            .name
            .trim_end_matches(&format!("-{}", e.mode.name()))
            .to_string();
        let cond = if e.mode == Mode::None {
            e.name.trim_end_matches("-none").to_string()
        } else {
            cond
        };
        let line = format!(
            "{:<34} {:<13} {:>9} {:>9} {:>7} {:>7} {:>7} {:>7}  {}",
            cond.replace(&format!("-{}", e.mode.name()), ""),
            e.mode.name(),
            num(e.mean_abs_error_n),
            num(e.peak_abs_error_n),
            pct(e.mean_enhancement_pct),
            pct(e.paper_mean_pct),
            pct(e.peak_enhancement_pct),
            pct(e.paper_peak_pct),
            e.validity_text
        );
        let _ = writeln!(s, "{}", line.trim_end());
    }
    s
}

/// Bus load of the configured map, and the rates the map allows.
pub fn busload_report(cfg: &BenchConfig) -> String {
    use drivers::busload::*;
    use drivers::nodes::BusMap;
    let to = cfg.timeouts();
    let hb = 1.0 / to.heartbeat_period_s.min(to.device_heartbeat_period_s);
    let rate = cfg.loop_().rate_hz;
    let br = cfg.bus().bitrate_bps;
    let mut s = String::new();
    // the map as it is used: folded onto the buses configured
    let map = cfg.bus_map();
    let frames = bench_frames(&map, rate, hb);
    let _ = writeln!(
        s,
        "CAN map at {rate} Hz on {} bus{}, {} {} kbit/s, worst-case bit stuffing:",
        cfg.bus_count(),
        if cfg.bus_count() > 1 { "es" } else { "" },
        if cfg.bus().fd {
            "CAN FD, nominal"
        } else {
            "classic CAN"
        },
        br / 1e3
    );
    for f in &frames {
        let _ = writeln!(
            s,
            "  bus {} {:<24} {:>2} bytes {:>7.1} Hz {:>4} bits",
            f.bus,
            f.name,
            f.len,
            f.rate_hz,
            classic_frame_bits(f.len)
        );
    }
    for (b, l) in cfg.raw().bus_load_pct().iter().enumerate() {
        let _ = writeln!(s, "  bus {b}: {l:.1} % load");
    }
    let two = max_loop_hz(60.0, |hz| classic_load_pct(&bench_frames(&map, hz, hb), br));
    let one = max_loop_hz(60.0, |hz| {
        classic_load_pct(&bench_frames(&BusMap::SINGLE, hz, hb), br)
    });
    let fd = max_loop_hz(60.0, |hz| fd_load_pct(&fd_packed_frames(hz, hb), 1e6, 5e6));
    let fd_map = max_loop_hz(60.0, |hz| {
        fd_load_pct(&bench_frames(&BusMap::SINGLE, hz, hb), 1e6, 5e6)
    });
    let _ = writeln!(s, "Highest loop rate at <= 60 % load per bus:");
    let _ = writeln!(s, "  classic, one bus:              {:.0} Hz", one);
    let _ = writeln!(s, "  classic, two buses (this map): {:.0} Hz", two);
    let _ = writeln!(
        s,
        "  CAN FD 1/5 Mbit/s, one bus, same frames: {:.0} Hz",
        fd_map
    );
    let _ = writeln!(
        s,
        "  CAN FD 1/5 Mbit/s, one bus, packed frames: {:.0} Hz",
        fd
    );
    s
}

/// A set-point as summary.json records it, in words for a table or a figure: `at 2000 N`,
/// `at 1000 ± 500 N, 1 Hz`; nothing for 0 N or a summary without it.
pub fn setpoint_text(v: &serde_json::Value) -> Option<String> {
    let num = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    match v {
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(f) if f != 0.0 => Some(format!("at {f} N")),
            _ => None,
        },
        serde_json::Value::Object(_) => Some(format!(
            "at {} ± {} N, {} Hz",
            num("offset_n"),
            num("amplitude_n"),
            num("frequency_hz")
        )),
        _ => None,
    }
}

/// Robustness summary: per plant variation and mode, the range of mean enhancement over the
/// sine cells and of peak enhancement over the step cells, and whether all are positive.
pub fn variation_table(entries: &[Row]) -> String {
    let mut s = String::new();
    let mut variations: Vec<String> = Vec::new();
    for e in entries {
        let v = variation_name(e);
        if !variations.contains(&v) {
            variations.push(v);
        }
    }
    if variations.len() < 2 {
        return s;
    }
    let _ = writeln!(
        s,
        "{:<36} {:<13} {:>17} {:>17} {:>9}",
        "plant", "mode", "sine mean% min..max", "step peak% min..max", "all > 0"
    );
    for v in &variations {
        for mode in Mode::ALL.iter().filter(|m| **m != Mode::None) {
            let of = |kind: &str, peak: bool| -> Vec<f64> {
                entries
                    .iter()
                    .filter(|e| variation_name(e) == *v && e.mode == *mode && e.disturbance == kind)
                    .filter_map(|e| {
                        if peak {
                            e.peak_enhancement_pct
                        } else {
                            e.mean_enhancement_pct
                        }
                    })
                    .collect()
            };
            let (sines, steps) = (of("sine", false), of("step", true));
            if sines.is_empty() && steps.is_empty() {
                continue;
            }
            let range = |x: &[f64]| {
                if x.is_empty() {
                    "-".to_string()
                } else {
                    format!(
                        "{}..{}",
                        crate::output::decimal::one(
                            x.iter().cloned().fold(f64::INFINITY, f64::min)
                        ),
                        crate::output::decimal::one(
                            x.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                        )
                    )
                }
            };
            let all = sines.iter().chain(&steps).all(|&x| x > 0.0);
            let _ = writeln!(
                s,
                "{:<36} {:<13} {:>17} {:>17} {:>9}",
                v,
                mode.name(),
                range(&sines),
                range(&steps),
                if all { "yes" } else { "NO" }
            );
        }
    }
    s
}

fn variation_name(e: &Row) -> String {
    let mut parts: Vec<String> = e
        .plant_overrides
        .iter()
        .map(|(k, v)| format!("{k} x{v}"))
        .collect();
    parts.extend(setpoint_text(&e.force_setpoint_n));
    if parts.is_empty() {
        "nominal".into()
    } else {
        parts.join(", ")
    }
}
