//! `hivc-bench loopbench`: the real-time loop for N seconds at the configured rate on the
//! in-process emulator, its wake-up lateness and compute time, and (with `--cyclictest`)
//! cyclictest's latency at the same priority and period, measured in the same invocation,
//! with the ratio of the two p99s.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use drivers::config::BenchConfig;

use super::campaign::{self, Options};
use super::outdir::{OutDir, Reuse};
use crate::plan::profile;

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

/// Runs the benchmark; returns the report.
pub fn run(
    cfg: &BenchConfig,
    seconds: f64,
    cyclictest: bool,
    out: &Path,
    plant: vcan_sim::PlantParams,
) -> Result<String, String> {
    let mut raw = cfg.raw().clone();
    raw.bus.interfaces = vec!["sim".into()];
    // a benchmark measures the whole duration: overruns are counted, not tripped on
    raw.timeouts.overrun_burst = 0;
    let cfg = raw.validate().map_err(|e| format!("{e:?}"))?;
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
        return Err(format!("--seconds {seconds} must be in (0, 3600]"));
    }
    let cycles = (seconds / cfg.period_s()).round() as u64;
    let mut report = String::new();
    let reference = if cyclictest {
        let period_us = (cfg.period_s() * 1e6).round() as u64;
        let o = Command::new("cyclictest")
            .args([
                "-q",
                "-m",
                "-p",
                &cfg.loop_().priority.to_string(),
                "-i",
                &period_us.to_string(),
                "-l",
                &cycles.to_string(),
                "-h",
                "5000",
            ])
            .output()
            .map_err(|e| format!("cannot run cyclictest (apt-get install rt-tests): {e}"))?;
        let text = String::from_utf8_lossy(&o.stdout);
        let q = parse_cyclictest(&text).ok_or("cyclictest printed no histogram")?;
        let _ = writeln!(
            report,
            "cyclictest -m -p {} -i {period_us} -l {cycles}: lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            cfg.loop_().priority,
            q.0,
            q.1,
            q.2
        );
        Some(q)
    } else {
        None
    };
    let text = format!(
        "name = \"loopbench\"\n[defaults]\nsettle_s = 0.1\n[[runs]]\ndisturbance = {{ type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = {} }}\nmode = \"compound\"\n",
        seconds.ceil().max(1.0) as u32
    );
    let plan = profile::parse(&text, Path::new("loopbench"), &cfg).map_err(|e| e.to_string())?;
    let opts = Options {
        lockstep: false,
        seed: None,
        plant,
        config_hash: String::new(),
        files: Default::default(),
        screen: None,
        flags: Default::default(),
    };
    let mut dir = OutDir::open(out, Reuse::NewSubfolder).map_err(|e| e.to_string())?;
    let o = campaign::run_campaign(&plan, &cfg, &opts, &mut dir, &mut |_, _| {})
        .map_err(|e| e.to_string())?;
    let e = o.entries.first().ok_or("no run")?;
    let l = &e.loop_stats;
    let _ = writeln!(
        report,
        "hivc-bench loop at {} Hz, {} cycles: lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us; compute p50 {:.1} us, p99 {:.1} us, max {:.1} us; overruns {}",
        cfg.loop_().rate_hz,
        l.cycles,
        l.lateness_us.p50_us,
        l.lateness_us.p99_us,
        l.lateness_us.max_us,
        l.compute_us.p50_us,
        l.compute_us.p99_us,
        l.compute_us.max_us,
        l.overruns
    );
    if let Some((_, p99, _)) = reference {
        let _ = writeln!(
            report,
            "lateness p99 ratio hivc-bench / cyclictest: {:.2} (goal <= 1.2)",
            l.lateness_us.p99_us / p99.max(1.0)
        );
    }
    Ok(report)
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
}
