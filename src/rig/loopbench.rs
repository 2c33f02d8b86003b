//! `hivc-bench loopbench`: the real-time loop at the configured rate on the in-process
//! emulator, its wake-up lateness and compute time, and (with `--cyclictest`) cyclictest's
//! latency at the same priority and period. The two run in alternating trials, so that the
//! host's own stalls hit both alike; the report gives each trial, the median ratio of the p99
//! latenesses and its spread. Overruns are counted, not tripped on.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use bench_config::BenchConfig;
use bench_config::located::ConfigErrors;

use crate::campaign::play::{self as campaign, Options};
use crate::output::outdir::{OutDir, OutError, Reuse};
use crate::plan::profile;
use crate::rt::stats::TimingSummary;

/// A benchmark that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum LoopbenchError {
    #[error("--seconds {0} must be in (0, 3600]")]
    Seconds(f64),
    #[error("--trials {0} must be in 1..=100")]
    Trials(usize),
    #[error("the bench config for the benchmark: {0}")]
    Config(String),
    #[error(transparent)]
    Profile(#[from] ConfigErrors),
    #[error(transparent)]
    Out(#[from] OutError),
    #[error("cannot run cyclictest (apt-get install rt-tests): {0}")]
    Cyclictest(std::io::Error),
    #[error("cyclictest printed no histogram")]
    NoHistogram,
    #[error("the benchmark campaign: {0}")]
    Campaign(String),
}

/// Latency quantiles (µs) from cyclictest's histogram output (`-h`): lines `LAT COUNT`, plus
/// overflows beyond the histogram (counted at the histogram's end).
pub fn parse_cyclictest(text: &str) -> Option<(f64, f64, f64)> {
    let mut hist: Vec<(u64, u64)> = Vec::new();
    let mut max = None;
    let mut overflow = 0u64;
    for line in text.lines() {
        let line = line.trim();
        if let Some(v) = line.strip_prefix("# Max Latencies:") {
            max = v
                .split_whitespace()
                .next()
                .and_then(|x| x.parse::<u64>().ok());
        } else if let Some(v) = line.strip_prefix("# Histogram Overflows:") {
            overflow = v
                .split_whitespace()
                .next()
                .and_then(|x| x.parse().ok())
                .unwrap_or(0);
        } else if !line.starts_with('#') {
            let mut it = line.split_whitespace();
            if let (Some(a), Some(b), None) = (it.next(), it.next(), it.next())
                && let (Ok(lat), Ok(n)) = (a.parse::<u64>(), b.parse::<u64>())
            {
                hist.push((lat, n));
            }
        }
    }
    let max = max? as f64;
    let total: u64 = hist.iter().map(|h| h.1).sum::<u64>() + overflow;
    if total == 0 {
        return None;
    }
    let q = |q: f64| {
        let target = (q * total as f64).ceil() as u64;
        let mut seen = 0;
        for &(lat, n) in &hist {
            seen += n;
            if seen >= target {
                return lat as f64;
            }
        }
        max
    };
    Some((q(0.5), q(0.99), max))
}

/// One trial of the loop.
#[derive(Debug, Clone, Copy)]
struct LoopTrial {
    lateness: TimingSummary,
    compute: TimingSummary,
    cycles: u64,
    overruns: u64,
}

/// The median of `v` (sorted in place) and its range.
fn median_and_range(v: &mut [f64]) -> Option<(f64, f64, f64)> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let med = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    Some((med, v[0], v[n - 1]))
}

/// The bench config for the benchmark: the in-process emulator, overruns counted only.
fn bench_for(cfg: &BenchConfig) -> Result<BenchConfig, LoopbenchError> {
    let mut raw = cfg.raw().clone();
    raw.bus.interfaces = vec!["sim".into()];
    raw.timeouts.overrun_burst = 0;
    raw.validate().map_err(|e| {
        LoopbenchError::Config(
            e.iter()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join("; "),
        )
    })
}

fn cyclictest(cfg: &BenchConfig, cycles: u64) -> Result<(f64, f64, f64), LoopbenchError> {
    let period_us = (cfg.period_s() * 1e6).round() as u64;
    let o = Command::new("cyclictest")
        .args([
            "-q",
            "-m",
            "-p",
            &cfg.loop_().priority.to_string(),
            "-i",
            &period_us.to_string(),
        ])
        .args(["-l", &cycles.to_string(), "-h", "5000"])
        .output()
        .map_err(LoopbenchError::Cyclictest)?;
    parse_cyclictest(&String::from_utf8_lossy(&o.stdout)).ok_or(LoopbenchError::NoHistogram)
}

fn loop_trial(
    cfg: &BenchConfig,
    seconds: f64,
    out: &Path,
    plant: vcan_sim::PlantParams,
) -> Result<LoopTrial, LoopbenchError> {
    let text = format!(
        "name = \"loopbench\"\n[defaults]\nsettle_s = 0.1\n[[runs]]\ndisturbance = {{ type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = {} }}\nmode = \"compound\"\n",
        seconds.ceil().max(1.0) as u32
    );
    let plan = profile::parse(&text, Path::new("loopbench"), cfg)?;
    let opts = Options::new(plant, false);
    let mut dir = OutDir::open(out, Reuse::NewSubfolder)?;
    let o = campaign::run_campaign(&plan, cfg, &opts, &mut dir, &mut |_, _| {})
        .map_err(|e| LoopbenchError::Campaign(e.to_string()))?;
    let e = o
        .entries
        .first()
        .ok_or_else(|| LoopbenchError::Campaign("no run".into()))?;
    let l = &e.loop_stats;
    Ok(LoopTrial {
        lateness: l.lateness_us,
        compute: l.compute_us,
        cycles: l.cycles,
        overruns: l.overruns,
    })
}

/// Runs `trials` alternating trials of `seconds` each; returns the report.
pub fn run(
    cfg: &BenchConfig,
    seconds: f64,
    trials: usize,
    with_cyclictest: bool,
    out: &Path,
    plant: vcan_sim::PlantParams,
) -> Result<String, LoopbenchError> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
        return Err(LoopbenchError::Seconds(seconds));
    }
    if !(1..=100).contains(&trials) {
        return Err(LoopbenchError::Trials(trials));
    }
    let cfg = bench_for(cfg)?;
    let cycles = (seconds / cfg.period_s()).round() as u64;
    let mut report = String::new();
    let (mut ratios, mut computes) = (Vec::new(), Vec::new());
    for i in 0..trials {
        let ct = if with_cyclictest {
            Some(cyclictest(&cfg, cycles)?)
        } else {
            None
        };
        let l = loop_trial(&cfg, seconds, out, plant)?;
        if let Some((p50, p99, max)) = ct {
            let _ = writeln!(
                report,
                "trial {}: cyclictest lateness p50 {p50:.1} us, p99 {p99:.1} us, max {max:.1} us",
                i + 1
            );
            ratios.push(l.lateness.p99_us / p99.max(1.0));
        }
        let _ = writeln!(
            report,
            "trial {}: hivc-bench {} cycles at {} Hz: lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us; compute p50 {:.1} us, p99 {:.1} us, max {:.1} us; overruns {}",
            i + 1,
            l.cycles,
            cfg.loop_().rate_hz,
            l.lateness.p50_us,
            l.lateness.p99_us,
            l.lateness.max_us,
            l.compute.p50_us,
            l.compute.p99_us,
            l.compute.max_us,
            l.overruns
        );
        computes.push(l.compute.p99_us);
    }
    if let Some((med, lo, hi)) = median_and_range(&mut computes) {
        let _ = writeln!(
            report,
            "compute p99 over {trials} trials: median {med:.1} us ({lo:.1}..{hi:.1}); goal <= 5 us: {}",
            verdict(med <= 5.0)
        );
    }
    if let Some((med, lo, hi)) = median_and_range(&mut ratios) {
        let _ = writeln!(
            report,
            "lateness p99 ratio hivc-bench / cyclictest over {trials} alternating trials: median {med:.2} ({lo:.2}..{hi:.2}); goal median <= 1.2: {}",
            verdict(med <= 1.2)
        );
    }
    Ok(report)
}

fn verdict(met: bool) -> &'static str {
    if met { "met" } else { "NOT met" }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclictest_histograms_parse_to_quantiles() {
        let text = "# Histogram\n000010 000050\n000011 000049\n000090 000001\n# Total: 000000100\n# Min Latencies: 00010\n# Max Latencies: 00090\n# Histogram Overflows: 00000\n";
        assert_eq!(parse_cyclictest(text), Some((10.0, 11.0, 90.0)));
        assert_eq!(parse_cyclictest("nothing"), None);
    }

    #[test]
    fn medians_of_odd_and_even_counts() {
        assert_eq!(
            median_and_range(&mut [3.0, 1.0, 2.0]),
            Some((2.0, 1.0, 3.0))
        );
        assert_eq!(
            median_and_range(&mut [4.0, 1.0, 2.0, 3.0]),
            Some((2.5, 1.0, 4.0))
        );
        assert_eq!(median_and_range(&mut []), None);
    }
}
