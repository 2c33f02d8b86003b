//! The force loop's stability margin, measured by the bench itself (a stepped-gain test, as
//! an operator would run it on a rig): the whole PID (Kp, Ki, Kd together, as Gcf3 scales
//! them) is multiplied by a rising factor, each factor plays a 1 mm disturbance step with the
//! uncompensated loop, and the first factor whose hold still oscillates is the critical gain.
//! The gain margin is that factor, its oscillation frequency the phase-crossover frequency.
//! Then a loop-gain sweep: a small sine is added to the valve command at each of a list of
//! frequencies, and the controller's own answer C against what was sent U gives the loop gain
//! L(jω) = −C/U; where |L| crosses 1 the phase margin is 180° + ∠L, where ∠L crosses −180°
//! the sweep's own gain margin is 1/|L| (a cross-check of the stepped gain). Gcf3's gain bound
//! is derived from the stepped-gain margin. The analysis is pure; `run` is the shell.

use std::path::Path;

use crate::analysis::stability::{self, AdaptiveBound, Variation};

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
/// A hold whose force error spreads this much (N) at the bench's own gains rings already
/// (the load cell's noise is 2 N rms): the loop has no margin to measure.
pub const RINGING_AT_GAIN_ONE_N: f64 = 20.0;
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
    /// None: no factor up to the largest tried made the loop oscillate, or the bench's own
    /// gains already do (`oscillates_at_own_gains`).
    pub gain_margin: Option<f64>,
    /// The first trial, at the bench's own gains, rang: there is no margin.
    pub oscillates_at_own_gains: bool,
    pub gain_margin_db: Option<f64>,
    pub phase_crossover_hz: Option<f64>,
    /// The loop gain measured at each injected frequency.
    pub loop_gain: Vec<LoopGainPoint>,
    /// Where |L| crosses 1, and 180° + ∠L there.
    pub gain_crossover_hz: Option<f64>,
    pub phase_margin_deg: Option<f64>,
    /// 1/|L| where ∠L crosses −180° (the sweep's cross-check of `gain_margin`).
    pub sweep_gain_margin: Option<f64>,
    pub sweep_phase_crossover_hz: Option<f64>,
    /// The largest `gcf3.max_gain_ratio` the plant set allows with Gcf2's bound (`run`);
    /// `analyse` alone gives the single plant's gain margin / `GCF3_RESERVE`, at least 1.
    pub suggested_gcf3_max_gain_ratio: Option<f64>,
    /// The plant set (`analysis::stability`): each plant's sweep margin (on the emulator)
    /// and the model's, the first the plant given.
    pub plant_set: Vec<Variation>,
    /// What the set allows Gcf2 and Gcf3 together, against the bench's bounds; or why no
    /// bound can be given.
    pub bound: Option<AdaptiveBound>,
    pub bound_error: Option<String>,
    /// The model's margins with a shorter command delay (the transport as a design choice).
    pub delay_study: Vec<stability::DelayStudy>,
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

/// One frequency of the loop-gain sweep.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LoopGainPoint {
    pub frequency_hz: f64,
    pub magnitude: f64,
    pub magnitude_db: f64,
    /// Unwrapped along the sweep, degrees.
    pub phase_deg: f64,
}

/// The injected sine's amplitude: small against the valve's 0.09 V linear range, large
/// against the load cell's noise (about 100 N of force at 50 Hz).
pub const INJECTION_V: f64 = 0.01;

/// The sweep's frequencies (below a quarter of the 1 kHz loop rate).
pub const SWEEP_HZ: [f64; 16] = [
    5.0, 7.0, 10.0, 14.0, 20.0, 28.0, 35.0, 40.0, 50.0, 60.0, 70.0, 85.0, 100.0, 125.0, 160.0,
    200.0,
];

/// One sweep point's profile: the disturbance holds still (a 0.01 mm step at 50 ms, the
/// smallest the profile allows) while the sine is injected for 1 s.
pub fn injection_profile(frequency_hz: f64) -> String {
    format!(
        "name = \"loop-gain\"\nseed = 1\n[defaults]\nforce_setpoint_n = 0.0\nsettle_s = 0.5\n\
         [[runs]]\nname = \"inject-{frequency_hz}hz\"\n\
         disturbance = {{ type = \"step\", amplitude_mm = 0.01, at_s = 0.05, hold_s = 1.0 }}\n\
         mode = \"none\"\ninjection = {{ amplitude_v = {INJECTION_V}, frequency_hz = {frequency_hz} }}\n"
    )
}

/// The complex amplitude (re, im) of `x` at `f_hz` over its last whole periods within the
/// last `span_s` seconds.
fn phasor(x: &[f64], f_hz: f64, ts: f64, span_s: f64) -> (f64, f64) {
    let periods = (span_s * f_hz).floor().max(1.0);
    let n = ((periods / f_hz / ts).round() as usize).min(x.len());
    let start = x.len() - n;
    let (mut re, mut im) = (0.0, 0.0);
    for (k, v) in x[start..].iter().enumerate() {
        let ph = std::f64::consts::TAU * f_hz * (start + k) as f64 * ts;
        re += v * ph.cos();
        im -= v * ph.sin();
    }
    (2.0 * re / n.max(1) as f64, 2.0 * im / n.max(1) as f64)
}

/// L(jω) = −C/U at `f_hz` from the controller's output `c` and the command sent `u`:
/// (magnitude, phase in degrees, wrapped).
pub fn loop_gain(c: &[f64], u: &[f64], f_hz: f64, ts: f64) -> (f64, f64) {
    let (cr, ci) = phasor(c, f_hz, ts, 0.6);
    let (ur, ui) = phasor(u, f_hz, ts, 0.6);
    let d = ur * ur + ui * ui;
    // −C/U = −(C·conj U)/|U|²
    let (lr, li) = (-(cr * ur + ci * ui) / d, -(ci * ur - cr * ui) / d);
    ((lr * lr + li * li).sqrt(), li.atan2(lr).to_degrees())
}

/// The sweep's points with the phase unwrapped along frequency.
pub fn unwrap(points: &[(f64, f64, f64)]) -> Vec<LoopGainPoint> {
    let mut out: Vec<LoopGainPoint> = Vec::new();
    for &(f, mag, ph) in points {
        let mut p = ph;
        if let Some(prev) = out.last() {
            while p - prev.phase_deg > 180.0 {
                p -= 360.0;
            }
            while p - prev.phase_deg < -180.0 {
                p += 360.0;
            }
        }
        out.push(LoopGainPoint {
            frequency_hz: f,
            magnitude: mag,
            magnitude_db: 20.0 * mag.log10(),
            phase_deg: p,
        });
    }
    out
}

/// A crossover: its frequency and the margin there (degrees of phase, or a gain factor).
pub type Crossover = Option<(f64, f64)>;

/// (gain crossover Hz, phase margin °) and (phase crossover Hz, gain margin), interpolated
/// between the sweep points that bracket them (log frequency, log magnitude).
pub fn crossovers(pts: &[LoopGainPoint]) -> (Crossover, Crossover) {
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let mut gain_x = None;
    let mut phase_x = None;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (la, lb) = (a.magnitude.ln(), b.magnitude.ln());
        let (fa, fb) = (a.frequency_hz.ln(), b.frequency_hz.ln());
        if gain_x.is_none() && la >= 0.0 && lb < 0.0 {
            let t = la / (la - lb);
            gain_x = Some((
                lerp(fa, fb, t).exp(),
                180.0 + lerp(a.phase_deg, b.phase_deg, t),
            ));
        }
        if phase_x.is_none() && a.phase_deg > -180.0 && b.phase_deg <= -180.0 {
            let t = (a.phase_deg + 180.0) / (a.phase_deg - b.phase_deg);
            phase_x = Some((lerp(fa, fb, t).exp(), 1.0 / lerp(la, lb, t).exp()));
        }
    }
    (gain_x, phase_x)
}

/// The margin from the stepped-gain trials (sorted by factor, the first one nominal) and
/// the loop-gain sweep.
pub fn analyse(trials: Vec<GainTrial>, loop_gain: Vec<LoopGainPoint>) -> Margin {
    let first = trials.iter().find(|t| t.oscillates).copied();
    let at_own = trials.first().is_some_and(|t| t.oscillates);
    let gm = first.map(|t| t.factor).filter(|_| !at_own);
    let (gx, px) = crossovers(&loop_gain);
    Margin {
        gain_margin: gm,
        oscillates_at_own_gains: at_own,
        gain_margin_db: gm.map(|g| 20.0 * g.log10()),
        phase_crossover_hz: first.map(|t| t.tail_hz),
        gain_crossover_hz: gx.map(|x| x.0),
        phase_margin_deg: gx.map(|x| x.1),
        sweep_phase_crossover_hz: px.map(|x| x.0),
        sweep_gain_margin: px.map(|x| x.1),
        suggested_gcf3_max_gain_ratio: gm.map(|g| (g / GCF3_RESERVE).max(1.0)),
        trials,
        loop_gain,
        plant_set: Vec::new(),
        bound: None,
        bound_error: None,
        delay_study: Vec::new(),
    }
}

/// Whether a hold oscillates, against the nominal loop's tail.
pub fn oscillates(tail_std_n: f64, nominal_tail_std_n: f64) -> bool {
    tail_std_n > OSCILLATION_FACTOR * nominal_tail_std_n.max(0.5)
}

/// The window's values of the CSV `path`'s columns `names` (NaN where unreadable).
pub fn window_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, csv::Error> {
    let mut r = csv::Reader::from_path(path)?;
    let h = r.headers()?.clone();
    let col = |name: &str| h.iter().position(|c| c == name);
    let idx: Vec<Option<usize>> = names.iter().map(|n| col(n)).collect();
    let mut out = vec![Vec::new(); names.len()];
    let Some(w) = col("window") else {
        return Ok(out);
    };
    for rec in r.records() {
        let rec = rec?;
        if rec.get(w) != Some("true") {
            continue;
        }
        for (o, i) in out.iter_mut().zip(&idx) {
            let v = i.and_then(|i| rec.get(i)).and_then(|v| v.parse().ok());
            o.push(v.unwrap_or(f64::NAN));
        }
    }
    Ok(out)
}

/// Why the test could not be made.
#[derive(Debug, thiserror::Error)]
pub enum MarginError {
    #[error("{0}")]
    Config(#[from] bench_config::located::ConfigErrors),
    #[error("{0}")]
    Out(#[from] crate::output::outdir::OutError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("cannot read {}: {source}", path.display())]
    Csv {
        path: std::path::PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("the run {name} did not complete: {reason}")]
    Aborted { name: String, reason: String },
}

/// The bench under test: its configuration text and where it came from, the `--bus`
/// override, the campaign options and the output root.
pub struct Rig<'a> {
    pub bench_path: &'a Path,
    pub bench_text: &'a str,
    pub bus: Option<&'a str>,
    pub opts: &'a crate::campaign::play::Options,
    pub out: &'a Path,
}

impl Rig<'_> {
    /// The bench configuration with the PID scaled by `factor`.
    fn config(&self, factor: f64) -> Result<bench_config::BenchConfig, MarginError> {
        self.config_for(factor, 1.0)
    }

    /// As `config`, with the supply's lower limit scaled by `supply_factor` (a plant of the
    /// set with a lower supply is that plant, not a failing pump).
    fn config_for(
        &self,
        factor: f64,
        supply_factor: f64,
    ) -> Result<bench_config::BenchConfig, MarginError> {
        let bus = self.bus;
        Ok(bench_config::BenchConfig::parse_edited(
            self.bench_text,
            self.bench_path,
            |raw| {
                if let Some(b) = bus {
                    raw.bus.interfaces = b.split(',').map(str::to_string).collect();
                }
                if let Some(l) = &mut raw.limits.supply_pressure_min_pa
                    && let Some(min) = &mut l.min
                {
                    *min *= supply_factor.min(1.0);
                }
                raw.force_loop.kp *= factor;
                raw.force_loop.ki *= factor;
                raw.force_loop.kd *= factor;
            },
        )?)
    }

    /// Plays `profile` (one run) on `opts`' plant into `out/sub` and returns the window's
    /// `columns`.
    fn play(
        &self,
        opts: &crate::campaign::play::Options,
        cfg: &bench_config::BenchConfig,
        profile: &str,
        sub: &str,
        columns: &[&str],
    ) -> Result<Vec<Vec<f64>>, MarginError> {
        let plan = crate::plan::profile::parse(profile, Path::new("margin.toml"), cfg)?;
        let dir_path = self.out.join(sub);
        let mut dir =
            crate::output::outdir::OutDir::open(&dir_path, crate::output::outdir::Reuse::Refuse)?;
        let o = crate::campaign::play::run_campaign(&plan, cfg, opts, &mut dir, &mut |_, _| {})?;
        let csv = o
            .entries
            .first()
            .filter(|_| o.completed())
            .and_then(|e| e.csv.clone());
        let Some(csv) = csv else {
            let reason = o.reason.map_or("no run".into(), |r| r.to_string());
            return Err(MarginError::Aborted {
                name: sub.to_string(),
                reason,
            });
        };
        let csv_path = dir_path.join(csv);
        window_columns(&csv_path, columns).map_err(|source| MarginError::Csv {
            path: csv_path,
            source,
        })
    }

    /// The stepped-gain trials: 1, 1 + `step`, … up to `max`, stopping at the first that
    /// oscillates.
    fn stepped(&self, step: f64, max: f64) -> Result<Vec<GainTrial>, MarginError> {
        let n = ((max - 1.0) / step).round().max(0.0) as usize;
        let mut trials: Vec<GainTrial> = Vec::new();
        for k in 0..=n {
            let factor = 1.0 + k as f64 * step;
            let cfg = self.config(factor)?;
            let sub = format!("gain-{factor:.2}");
            let e = self.play(self.opts, &cfg, MARGIN_PROFILE, &sub, &["force_error_n"])?;
            let (tail_std_n, tail_hz) = tail_of(&e[0], cfg.period_s());
            // the nominal gains themselves may ring (a stiff plant): then there is no margin
            let osc = trials
                .first()
                .map_or(tail_std_n > RINGING_AT_GAIN_ONE_N, |n| {
                    oscillates(tail_std_n, n.tail_std_n)
                });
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
        Ok(trials)
    }

    /// The loop-gain sweep at the nominal gains on `plant` (`variation` of the set, named in
    /// the runs' manifests), its runs in folders named `prefix` + `inject-<f>hz`.
    fn sweep(
        &self,
        plant: &vcan_sim::PlantParams,
        variation: Option<&str>,
        prefix: &str,
    ) -> Result<Vec<LoopGainPoint>, MarginError> {
        let cfg = self.config_for(1.0, plant.fluid.p_s_pa / self.opts.plant.fluid.p_s_pa)?;
        let mut opts = crate::campaign::play::Options {
            plant: *plant,
            ..self.opts.clone()
        };
        opts.files.plant_variation = variation.map(str::to_string);
        let cols = ["u_pid_v", "u_cf1_v", "u_cf2_v", "u_ff_v", "u_t_v"];
        let mut raw = Vec::new();
        for f in SWEEP_HZ {
            let sub = format!("{prefix}inject-{f}hz");
            let v = self.play(&opts, &cfg, &injection_profile(f), &sub, &cols)?;
            let c: Vec<f64> = (0..v[0].len())
                .map(|k| v[0][k] + v[1][k] + v[2][k] + v[3][k])
                .collect();
            let (mag, ph) = loop_gain(&c, &v[4], f, cfg.period_s());
            raw.push((f, mag, ph));
        }
        Ok(unwrap(&raw))
    }
}

/// The shell: the stepped-gain test, then the loop-gain sweep, each run in its own folder
/// under `rig.out`.
pub fn run(rig: &Rig, (step, max): (f64, f64)) -> Result<Margin, MarginError> {
    let trials = rig.stepped(step, max)?;
    let sweep = rig.sweep(&rig.opts.plant, None, "")?;
    let mut m = analyse(trials, sweep);
    let cfg = rig.config(1.0)?;
    for (k, (name, plant)) in stability::plants(&rig.opts.plant).into_iter().enumerate() {
        let measured = if k == 0 {
            crossovers(&m.loop_gain).1
        } else if cfg.is_sim() {
            crossovers(&rig.sweep(&plant, Some(&name), &format!("set-{k}-"))?).1
        } else {
            // a rig is the plant it is: only the model can vary it
            None
        };
        m.plant_set.push(Variation {
            name,
            sweep_gain_margin: measured.map(|x| x.1),
            sweep_phase_crossover_hz: measured.map(|x| x.0),
            model: stability::model_margin(&cfg, &plant),
        });
    }
    match stability::bound(&m.plant_set, &cfg) {
        Ok(b) => m.bound = Some(b),
        Err(e) => m.bound_error = Some(e.to_string()),
    }
    m.delay_study = stability::delay_study(&cfg, &rig.opts.plant);
    // the suggestion is the set's, not the single plant's; none where the set leaves no room
    m.suggested_gcf3_max_gain_ratio = m
        .bound
        .as_ref()
        .map(|b| b.max_gain_ratio())
        .filter(|r| *r >= 1.0);
    Ok(m)
}

/// The operator's report.
pub fn describe(m: &Margin) -> String {
    let mut s = String::from("stepped gain\nfactor  tail std (N)  tail (Hz)\n");
    for t in &m.trials {
        s += &format!(
            "{:6.2}  {:12.1}  {:9.1}{}\n",
            t.factor,
            t.tail_std_n,
            t.tail_hz,
            if t.oscillates { "  oscillates" } else { "" }
        );
    }
    s += "loop gain L = -C/U (sine injected into the valve command)\n   Hz   |L| dB  phase deg\n";
    for p in &m.loop_gain {
        s += &format!(
            "{:5.0}  {:7.1}  {:9.1}\n",
            p.frequency_hz, p.magnitude_db, p.phase_deg
        );
    }
    match (m.gain_margin, m.gain_margin_db, m.phase_crossover_hz) {
        (_, _, Some(hz)) if m.oscillates_at_own_gains => {
            s += &format!(
                "no gain margin: the loop already oscillates at its own gains (~{hz:.0} Hz)\n"
            );
        }
        (Some(g), Some(db), Some(hz)) => {
            s += &format!("gain margin {g:.2} ({db:.1} dB), oscillating at ~{hz:.0} Hz\n");
        }
        _ => s += "gain margin: above every factor tried (raise --max)\n",
    }
    if let (Some(pm), Some(hz)) = (m.phase_margin_deg, m.gain_crossover_hz) {
        s += &format!("phase margin {pm:.0} deg at the gain crossover {hz:.0} Hz\n");
    }
    if let (Some(g), Some(hz)) = (m.sweep_gain_margin, m.sweep_phase_crossover_hz) {
        s += &format!("sweep cross-check: gain margin {g:.2} at the phase crossover {hz:.0} Hz\n");
    }
    s + &describe_set(m)
}

/// The plant set's margins side by side and the bound they allow.
fn describe_set(m: &Margin) -> String {
    let mut s = String::from(
        "gain margin over the plant set (loop-gain sweep | linearised whole bench)\nplant                              sweep     Hz   model     Hz\n",
    );
    let cell = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    for v in &m.plant_set {
        s += &format!(
            "{:<32} {:>7} {:>6} {:>7} {:>6}\n",
            v.name,
            cell(v.sweep_gain_margin, 2),
            cell(v.sweep_phase_crossover_hz, 0),
            cell(v.model.map(|x| x.gain_margin), 2),
            cell(v.model.map(|x| x.phase_crossover_hz), 0),
        );
    }
    if let Some(b) = &m.bound {
        let room = match m.suggested_gcf3_max_gain_ratio {
            _ if b.allowed_factor < 1.0 => "no room for Gcf2 and Gcf3 at all".to_string(),
            Some(r) => format!("gcf3.max_gain_ratio up to {r:.3}"),
            None => "Gcf2's bound alone is above it".to_string(),
        };
        s += &format!(
            "worst (the smaller of sweep and model): {} at {:.2}; Gcf2 x Gcf3 may raise the loop gain by at most {:.3} (/ {}): {room}; this bench: {:.3} = gcf3.max_gain_ratio x (1 + gcf2.k_adapt_max_pa / (2 (p_s - p_0))): {}\n",
            b.worst,
            b.worst_margin,
            b.allowed_factor,
            stability::SET_RESERVE,
            b.bench_factor,
            if b.within {
                "within"
            } else {
                "TOO HIGH for the measured set"
            }
        );
        // `check` cannot run the bench: it holds the bench to the model's column alone
        let model_worst = m
            .plant_set
            .iter()
            .filter_map(|v| v.model.map(|x| x.gain_margin))
            .reduce(f64::min);
        if let Some(w) = model_worst {
            let allowed = w / stability::SET_RESERVE;
            s += &format!(
                "`check` and `run` cannot sweep: they hold the bench to the model's column alone, Gcf2 x Gcf3 at most {allowed:.3} (gcf3.max_gain_ratio up to {:.3})\n",
                allowed / b.gcf2_factor
            );
        }
    }
    if let Some(e) = &m.bound_error {
        s += &format!("no Gcf2/Gcf3 bound: {e}\n");
    }
    s += "the command delay as a design choice (model): delay (periods)  margin  worst of the set  Gcf2 x Gcf3 allowed\n";
    for d in &m.delay_study {
        s += &format!(
            "{:>43.1} {:>7} {:>17} {:>20}\n",
            d.delay_periods,
            cell(d.nominal_margin, 2),
            cell(d.worst_margin, 2),
            cell(d.allowed_factor, 3),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A known loop: C = −L·U with L = g·e^{jφ} at the test frequency gives back g and φ.
    #[test]
    fn the_loop_gain_of_a_known_answer() {
        let (f, ts, g, phi) = (40.0f64, 1e-3, 2.5f64, -120f64.to_radians());
        let w = std::f64::consts::TAU * f;
        let u: Vec<f64> = (0..1000).map(|k| (w * k as f64 * ts).sin()).collect();
        let c: Vec<f64> = (0..1000)
            .map(|k| -g * (w * k as f64 * ts + phi).sin())
            .collect();
        let (mag, ph) = loop_gain(&c, &u, f, ts);
        assert!((mag - g).abs() < 1e-6, "{mag}");
        assert!((ph - phi.to_degrees()).abs() < 1e-6, "{ph}");
    }

    #[test]
    fn crossovers_are_interpolated_between_the_bracketing_points() {
        let pts = unwrap(&[
            (10.0, 4.0, -100.0),
            (20.0, 2.0, -130.0),
            (40.0, 0.5, -170.0),
            (80.0, 0.25, 170.0), // wrapped: -190
        ]);
        assert_eq!(pts[3].phase_deg, -190.0);
        let (g, p) = crossovers(&pts);
        let (gx_hz, pm) = g.unwrap();
        // |L| = 1 halfway (in logs) between 20 and 40 Hz
        assert!((gx_hz - (20.0f64 * 40.0).sqrt()).abs() < 1e-9);
        assert!((pm - (180.0 - 150.0)).abs() < 1e-9);
        let (px_hz, gm) = p.unwrap();
        assert!((px_hz - (40.0f64 * 80.0).sqrt()).abs() < 1e-9);
        assert!((gm - 1.0 / (0.5f64 * 0.25).sqrt()).abs() < 1e-9);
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
        let m = analyse(vec![t(1.0, false), t(1.5, false), t(1.95, true)], vec![]);
        assert_eq!(m.gain_margin, Some(1.95));
        assert_eq!(m.suggested_gcf3_max_gain_ratio, Some(1.95 / GCF3_RESERVE));
        assert_eq!(analyse(vec![t(1.0, false)], vec![]).gain_margin, None);
        assert!(oscillates(10.0, 1.0) && !oscillates(3.0, 1.0));
    }
}
