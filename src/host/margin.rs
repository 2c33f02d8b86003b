//! The force loop's stability margin, measured by the bench itself (a stepped-gain test, as
//! an operator would run it on a rig): the whole PID (Kp, Ki, Kd together, as Gcf3 scales
//! them) is multiplied by a rising factor, each factor plays a 1 mm disturbance step with the
//! uncompensated loop, and the first factor whose hold still oscillates is the critical gain.
//! The gain margin is that factor, its oscillation frequency the phase-crossover frequency;
//! the phase margin is estimated from the nominal response's damping. Gcf3's gain bound is
//! derived from the gain margin. The analysis is pure; `run` is the shell.

use std::path::Path;

/// The excitation: a 1 mm step of the disturbance, uncompensated loop, 1 s hold.
pub const MARGIN_PROFILE: &str = r#"name = "margin"
description = "stepped-gain test of the force loop"
seed = 1
[defaults]
force_setpoint_n = 0.0
settle_s = 0.5
[[runs]]
name = "step-1mm"
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 1.0 }
mode = "none"
"#;

/// A hold oscillates when the force error's spread in its last 400 ms is this many times
/// the nominal loop's (the load cell's noise and nothing else).
pub const OSCILLATION_FACTOR: f64 = 4.0;
/// The bound on Gcf3's gain ratio keeps this factor of the measured gain margin in reserve
/// (1.3: about 2.3 dB).
pub const GCF3_RESERVE: f64 = 1.3;

/// What one factor's run showed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GainTrial {
    pub factor: f64,
    /// Standard deviation of the force error over the hold's last 400 ms.
    pub tail_std_n: f64,
    /// Its dominant frequency (zero crossings).
    pub tail_hz: f64,
    pub oscillates: bool,
}

/// The result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Margin {
    pub trials: Vec<GainTrial>,
    /// None: no factor up to the largest tried made the loop oscillate.
    pub gain_margin: Option<f64>,
    pub gain_margin_db: Option<f64>,
    pub phase_crossover_hz: Option<f64>,
    /// Estimated from the nominal response's damping ratio ζ (log decrement of its first
    /// half-swing), PM ≈ 100·ζ degrees: a second-order approximation, not a measurement.
    pub damping_ratio: Option<f64>,
    pub phase_margin_deg_estimate: Option<f64>,
    /// gain margin / `GCF3_RESERVE`, at least 1.
    pub suggested_gcf3_max_gain_ratio: Option<f64>,
}

/// Standard deviation of `x` (0 when empty).
fn std_dev(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt()
}

/// The dominant frequency of `x` sampled every `ts` s, from its mean crossings.
fn crossing_hz(x: &[f64], ts: f64) -> f64 {
    if x.len() < 2 {
        return 0.0;
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    let n = x
        .windows(2)
        .filter(|w| (w[0] - m).signum() != (w[1] - m).signum())
        .count();
    n as f64 / 2.0 / (x.len() as f64 * ts)
}

/// The tail statistics of one hold's force error (window samples, `ts` apart).
pub fn tail_of(error_n: &[f64], ts: f64) -> (f64, f64) {
    let n = ((0.4 / ts) as usize).min(error_n.len());
    let tail = &error_n[error_n.len() - n..];
    (std_dev(tail), crossing_hz(tail, ts))
}

/// ζ from the first half-swing after the peak of the error: r = |x₂/x₁| of the peak and the
/// next opposite extremum, ζ = −ln r / √(π² + ln² r). None when there is no swing back.
pub fn damping_ratio(error_n: &[f64]) -> Option<f64> {
    let (i1, x1) = error_n
        .iter()
        .copied()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
    let after = &error_n[i1..];
    let x2 = after
        .iter()
        .copied()
        .filter(|v| v.signum() != x1.signum())
        .max_by(|a, b| a.abs().total_cmp(&b.abs()))?;
    let r = (x2 / x1).abs();
    if !(r > 0.0 && r < 1.0) {
        return None;
    }
    let l = r.ln();
    Some(-l / (std::f64::consts::PI.powi(2) + l * l).sqrt())
}

/// The margin from the trials (sorted by factor, the first one nominal) and the nominal
/// run's error.
pub fn analyse(trials: Vec<GainTrial>, nominal_error_n: &[f64]) -> Margin {
    let first = trials.iter().find(|t| t.oscillates).copied();
    let gm = first.map(|t| t.factor);
    let zeta = damping_ratio(nominal_error_n);
    Margin {
        gain_margin: gm,
        gain_margin_db: gm.map(|g| 20.0 * g.log10()),
        phase_crossover_hz: first.map(|t| t.tail_hz),
        damping_ratio: zeta,
        phase_margin_deg_estimate: zeta.map(|z| (100.0 * z).min(90.0)),
        suggested_gcf3_max_gain_ratio: gm.map(|g| (g / GCF3_RESERVE).max(1.0)),
        trials,
    }
}

/// Whether a hold oscillates, against the nominal loop's tail.
pub fn oscillates(tail_std_n: f64, nominal_tail_std_n: f64) -> bool {
    tail_std_n > OSCILLATION_FACTOR * nominal_tail_std_n.max(0.5)
}

/// The window's force errors of the CSV `path`.
pub fn window_errors(path: &Path) -> Result<Vec<f64>, csv::Error> {
    let mut r = csv::Reader::from_path(path)?;
    let h = r.headers()?.clone();
    let col = |name: &str| h.iter().position(|c| c == name);
    let (Some(w), Some(e)) = (col("window"), col("force_error_n")) else {
        return Ok(vec![]);
    };
    let mut out = vec![];
    for rec in r.records() {
        let rec = rec?;
        if rec.get(w) == Some("true") {
            out.push(rec.get(e).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN));
        }
    }
    Ok(out)
}

/// Why the test could not be made.
#[derive(Debug, thiserror::Error)]
pub enum MarginError {
    #[error("{0}")]
    Config(#[from] drivers::config::located::ConfigErrors),
    #[error("{0}")]
    Out(#[from] super::outdir::OutError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("cannot read {}: {source}", path.display())]
    Csv {
        path: std::path::PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("the run at gain factor {factor:.2} did not complete: {reason}")]
    Aborted { factor: f64, reason: String },
}

/// The shell: one campaign per factor (1, 1 + `step`, … up to `max`) in `out/gain-F`,
/// stopping at the first that oscillates. `bench_text` is bench.toml's text (from
/// `bench_path`, for error places), `bus` the `--bus` override, `opts` the campaign options
/// (plant, flags, pacing).
pub fn run(
    bench_path: &Path,
    bench_text: &str,
    bus: Option<&str>,
    opts: &super::campaign::Options,
    out: &Path,
    (step, max): (f64, f64),
) -> Result<Margin, MarginError> {
    let n = ((max - 1.0) / step).round().max(0.0) as usize;
    let (mut trials, mut nominal) = (Vec::new(), (Vec::new(), 0.0));
    for k in 0..=n {
        let factor = 1.0 + k as f64 * step;
        let cfg = crate::plan::BenchConfig::parse_edited(bench_text, bench_path, |raw| {
            if let Some(b) = bus {
                raw.bus.interfaces = b.split(',').map(str::to_string).collect();
            }
            raw.force_loop.kp *= factor;
            raw.force_loop.ki *= factor;
            raw.force_loop.kd *= factor;
        })?;
        let plan = crate::plan::profile::parse(MARGIN_PROFILE, Path::new("margin.toml"), &cfg)?;
        let dir_path = out.join(format!("gain-{factor:.2}"));
        let mut dir = super::outdir::OutDir::open(&dir_path, super::outdir::Reuse::Refuse)?;
        let o = super::campaign::run_campaign(&plan, &cfg, opts, &mut dir, &mut |_, _| {})?;
        let entry = o.entries.first().filter(|_| o.completed());
        let Some(entry) = entry else {
            let reason = o.reason.map_or("no run".into(), |r| r.to_string());
            return Err(MarginError::Aborted { factor, reason });
        };
        let csv_path = dir_path.join(&entry.csv);
        let e = window_errors(&csv_path).map_err(|source| MarginError::Csv {
            path: csv_path,
            source,
        })?;
        let (tail_std_n, tail_hz) = tail_of(&e, cfg.period_s());
        if k == 0 {
            nominal = (e, tail_std_n);
        }
        let osc = k > 0 && oscillates(tail_std_n, nominal.1);
        trials.push(GainTrial {
            factor,
            tail_std_n,
            tail_hz,
            oscillates: osc,
        });
        if osc {
            break;
        }
    }
    Ok(analyse(trials, &nominal.0))
}

/// The operator's report.
pub fn describe(m: &Margin) -> String {
    let mut s = String::from("factor  tail std (N)  tail (Hz)\n");
    for t in &m.trials {
        s += &format!(
            "{:6.2}  {:12.1}  {:9.1}{}\n",
            t.factor,
            t.tail_std_n,
            t.tail_hz,
            if t.oscillates { "  oscillates" } else { "" }
        );
    }
    match (m.gain_margin, m.gain_margin_db, m.phase_crossover_hz) {
        (Some(g), Some(db), Some(hz)) => {
            s += &format!("gain margin {g:.2} ({db:.1} dB), phase crossover ~{hz:.0} Hz\n");
        }
        _ => s += "gain margin: above every factor tried (raise --max)\n",
    }
    if let (Some(z), Some(pm)) = (m.damping_ratio, m.phase_margin_deg_estimate) {
        s += &format!(
            "phase margin ~{pm:.0} deg (estimate: nominal damping ratio {z:.2}, PM = 100 zeta)\n"
        );
    }
    if let Some(r) = m.suggested_gcf3_max_gain_ratio {
        s +=
            &format!("suggested gcf3.max_gain_ratio = {r:.2} (the gain margin / {GCF3_RESERVE})\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_decaying_swing_gives_its_damping_ratio() {
        // x(t) = e^{-ζωt} sin(ω_d t) sampled finely: the half-swing ratio is e^{-ζπ/√(1-ζ²)}
        let (z, w) = (0.3f64, 200.0f64);
        let wd = w * (1.0 - z * z).sqrt();
        let x: Vec<f64> = (0..2000)
            .map(|k| {
                let t = k as f64 * 1e-4;
                (-z * w * t).exp() * (wd * t).sin()
            })
            .collect();
        let got = damping_ratio(&x).unwrap();
        assert!((got - z).abs() < 0.01, "{got}");
    }

    #[test]
    fn the_tail_frequency_and_spread_of_a_sine() {
        let x: Vec<f64> = (0..1000)
            .map(|k| 10.0 * (std::f64::consts::TAU * 35.0 * k as f64 * 1e-3).sin())
            .collect();
        let (s, f) = tail_of(&x, 1e-3);
        assert!((s - 10.0 / 2f64.sqrt()).abs() < 0.1, "{s}");
        assert!((f - 35.0).abs() < 1.5, "{f}");
    }

    #[test]
    fn the_first_oscillating_factor_is_the_margin() {
        let t = |factor, oscillates| GainTrial {
            factor,
            tail_std_n: 1.0,
            tail_hz: 40.0,
            oscillates,
        };
        let m = analyse(vec![t(1.0, false), t(1.5, false), t(1.95, true)], &[]);
        assert_eq!(m.gain_margin, Some(1.95));
        assert_eq!(m.suggested_gcf3_max_gain_ratio, Some(1.95 / GCF3_RESERVE));
        assert_eq!(analyse(vec![t(1.0, false)], &[]).gain_margin, None);
        assert!(oscillates(10.0, 1.0) && !oscillates(3.0, 1.0));
    }
}
