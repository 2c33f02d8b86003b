//! Test profiles: a campaign of runs, as a list and/or a matrix, expanded and validated into
//! a `RunPlan` before anything moves. Errors carry file, line, column and what is wrong.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::Spanned;
use vcan_sim::faults::Fault;

use crate::config::{BenchConfig, LIMIT_NAMES, Limit};
use crate::control::Mode;
use crate::reference::Disturbance;

/// A profile error: where and what.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileError {
    pub file: PathBuf,
    pub line: usize,
    pub col: usize,
    pub message: String,
}

impl std::fmt::Display for ProfileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}:{}:{}: {}",
            self.file.display(),
            self.line,
            self.col,
            self.message
        )
    }
}

impl std::error::Error for ProfileError {}

/// Line and column (1-based) of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// The force set-point: constant, or a sine about an offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ForceSetpoint {
    Constant(f64),
    Sine {
        offset_n: f64,
        amplitude_n: f64,
        frequency_hz: f64,
    },
}

impl ForceSetpoint {
    /// The set-point at `t_s` into the disturbance window.
    pub fn at(&self, t_s: f64) -> f64 {
        match *self {
            ForceSetpoint::Constant(f) => f,
            ForceSetpoint::Sine {
                offset_n,
                amplitude_n,
                frequency_hz,
            } => offset_n + amplitude_n * libm::sin(std::f64::consts::TAU * frequency_hz * t_s),
        }
    }

    /// The value the ramp goes to before the disturbance starts.
    pub fn initial(&self) -> f64 {
        self.at(0.0)
    }
}

/// The paper's reference ratios for a cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperRef {
    pub mean_pct: Option<f64>,
    pub peak_pct: Option<f64>,
}

/// Settings every run inherits unless it sets its own.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Defaults {
    #[serde(default)]
    force_setpoint_n: Option<ForceSetpoint>,
    #[serde(default)]
    preload_s: Option<f64>,
    #[serde(default)]
    settle_s: Option<f64>,
    #[serde(default)]
    repetitions: Option<u32>,
}

/// One run as written in a profile's `[[runs]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRun {
    #[serde(default)]
    name: Option<String>,
    disturbance: Spanned<Disturbance>,
    mode: Spanned<String>,
    #[serde(default)]
    force_setpoint_n: Option<ForceSetpoint>,
    #[serde(default)]
    preload_s: Option<f64>,
    #[serde(default)]
    settle_s: Option<f64>,
    #[serde(default)]
    repetitions: Option<u32>,
    #[serde(default)]
    paper: Option<PaperRef>,
    #[serde(default)]
    plant: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    faults: Vec<Fault>,
}

/// A matrix: every combination of amplitudes, frequencies (sines) and modes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMatrix {
    disturbance: Spanned<String>,
    amplitude_mm: Vec<Spanned<f64>>,
    #[serde(default)]
    frequency_hz: Vec<Spanned<f64>>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    at_s: Option<f64>,
    #[serde(default)]
    hold_s: Option<f64>,
    mode: Vec<Spanned<String>>,
    #[serde(default)]
    plant: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    plant_variations: Vec<BTreeMap<String, Spanned<f64>>>,
}

/// A paper value for one cell of a matrix.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPaper {
    disturbance: String,
    amplitude_mm: f64,
    #[serde(default)]
    frequency_hz: Option<f64>,
    mode: String,
    #[serde(default)]
    mean_pct: Option<f64>,
    #[serde(default)]
    peak_pct: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProfile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default = "default_seed")]
    seed: u64,
    #[serde(default)]
    defaults: Option<Defaults>,
    #[serde(default)]
    runs: Vec<RawRun>,
    #[serde(default)]
    matrix: Vec<RawMatrix>,
    #[serde(default)]
    paper: Vec<RawPaper>,
    #[serde(default)]
    limits: BTreeMap<String, Spanned<Limit>>,
}

fn default_seed() -> u64 {
    1
}

/// One run, fully specified.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSpec {
    pub index: usize,
    pub name: String,
    pub disturbance: Disturbance,
    pub mode: Mode,
    pub force_setpoint: ForceSetpoint,
    pub preload_s: f64,
    pub settle_s: f64,
    pub repetition: u32,
    pub seed: u64,
    pub paper: Option<PaperRef>,
    /// Plant parameter factors (robustness campaigns), recorded in the manifest.
    pub plant_overrides: BTreeMap<String, f64>,
    pub faults: Vec<Fault>,
}

impl RunSpec {
    /// The condition this run belongs to (disturbance and plant variation), for pairing a
    /// mode's run with the `none` run of the same condition.
    pub fn condition_key(&self) -> String {
        let plant: Vec<String> = self
            .plant_overrides
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        format!(
            "{}|{}|{}",
            self.disturbance.label(),
            plant.join(","),
            self.repetition
        )
    }
}

/// A validated campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunPlan {
    pub name: String,
    pub description: String,
    pub file: PathBuf,
    pub seed: u64,
    pub runs: Vec<RunSpec>,
    /// The limits in force (bench config narrowed by the profile).
    pub limits: BTreeMap<String, Limit>,
}

/// Reads, expands and validates a profile against the bench configuration.
pub fn load(path: &Path, bench: &BenchConfig) -> Result<RunPlan, ProfileError> {
    let text = std::fs::read_to_string(path).map_err(|e| ProfileError {
        file: path.into(),
        line: 0,
        col: 0,
        message: format!("cannot read: {e}"),
    })?;
    parse(&text, path, bench)
}

/// `load` on text already read.
pub fn parse(text: &str, path: &Path, bench: &BenchConfig) -> Result<RunPlan, ProfileError> {
    let at = |offset: usize, message: String| {
        let (line, col) = line_col(text, offset);
        ProfileError {
            file: path.into(),
            line,
            col,
            message,
        }
    };
    let raw: RawProfile = toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        at(offset, e.message().trim().to_string())
    })?;
    let d = raw.defaults.clone();
    let def_force = d
        .as_ref()
        .and_then(|d| d.force_setpoint_n)
        .unwrap_or(ForceSetpoint::Constant(0.0));
    let def_preload = d.as_ref().and_then(|d| d.preload_s).unwrap_or(0.0);
    let def_settle = d.as_ref().and_then(|d| d.settle_s).unwrap_or(0.5);
    let def_reps = d.as_ref().and_then(|d| d.repetitions).unwrap_or(1);

    let mut limits = bench.limits.clone();
    for (name, lim) in &raw.limits {
        let span = lim.span().start;
        let lim = *lim.get_ref();
        let Some(base) = bench.limits.get(name) else {
            return Err(at(
                span,
                format!("unknown limit `{name}` (known: {})", LIMIT_NAMES.join(", ")),
            ));
        };
        if let (Some(m), Some(b)) = (lim.max, base.max)
            && m > b
        {
            return Err(at(
                span,
                format!(
                    "limit `{name}`: max {m} is wider than the bench's {b}; a profile may only narrow limits"
                ),
            ));
        }
        if let (Some(m), Some(b)) = (lim.min, base.min)
            && m < b
        {
            return Err(at(
                span,
                format!(
                    "limit `{name}`: min {m} is wider than the bench's {b}; a profile may only narrow limits"
                ),
            ));
        }
        if lim.action < base.action {
            return Err(at(
                span,
                format!(
                    "limit `{name}`: action {:?} is weaker than the bench's {:?}",
                    lim.action, base.action
                ),
            ));
        }
        limits.insert(name.clone(), lim);
    }

    let mut runs = Vec::new();
    let check_plant =
        |plant: &BTreeMap<String, Spanned<f64>>| -> Result<BTreeMap<String, f64>, ProfileError> {
            let mut out = BTreeMap::new();
            for (k, v) in plant {
                let mut p = vcan_sim::PlantParams::default();
                p.scale(k, *v.get_ref())
                    .map_err(|e| at(v.span().start, e))?;
                if !(0.5..=1.5).contains(v.get_ref()) {
                    return Err(at(
                        v.span().start,
                        format!("plant factor {k} = {} is outside 0.5..1.5", v.get_ref()),
                    ));
                }
                out.insert(k.clone(), *v.get_ref());
            }
            Ok(out)
        };
    let parse_mode =
        |m: &Spanned<String>| Mode::parse(m.get_ref()).map_err(|e| at(m.span().start, e));

    for r in &raw.runs {
        let mode = parse_mode(&r.mode)?;
        let dist = r.disturbance.get_ref().clone();
        dist.validate(bench)
            .map_err(|e| at(r.disturbance.span().start, e))?;
        let plant = check_plant(&r.plant)?;
        for rep in 0..r.repetitions.unwrap_or(def_reps) {
            runs.push(RunSpec {
                index: 0,
                name: r
                    .name
                    .clone()
                    .unwrap_or_else(|| format!("{}-{}", dist.label(), mode.name())),
                disturbance: dist.clone(),
                mode,
                force_setpoint: r.force_setpoint_n.unwrap_or(def_force),
                preload_s: r.preload_s.unwrap_or(def_preload),
                settle_s: r.settle_s.unwrap_or(def_settle),
                repetition: rep,
                seed: raw.seed,
                paper: r.paper,
                plant_overrides: plant.clone(),
                faults: r.faults.clone(),
            });
        }
    }
    for m in &raw.matrix {
        let modes: Vec<Mode> = m.mode.iter().map(parse_mode).collect::<Result<_, _>>()?;
        let base_plant = check_plant(&m.plant)?;
        let mut variations = vec![base_plant.clone()];
        for v in &m.plant_variations {
            let mut p = base_plant.clone();
            p.extend(check_plant(v)?);
            variations.push(p);
        }
        let kind = m.disturbance.get_ref().as_str();
        let freqs: Vec<Option<&Spanned<f64>>> = if kind == "sine" {
            m.frequency_hz.iter().map(Some).collect()
        } else {
            vec![None]
        };
        if kind == "sine" && freqs.is_empty() {
            return Err(at(
                m.disturbance.span().start,
                "a sine matrix needs frequency_hz".into(),
            ));
        }
        for plant in &variations {
            for f in &freqs {
                for a in &m.amplitude_mm {
                    let dist = match kind {
                        "sine" => {
                            let f = f.expect("sine frequency");
                            let dur = m.duration_s.unwrap_or(6.0);
                            Disturbance::Sine {
                                amplitude_mm: *a.get_ref(),
                                frequency_hz: *f.get_ref(),
                                cycles: (dur * f.get_ref()).ceil().max(1.0) as u32,
                            }
                        }
                        "step" => Disturbance::Step {
                            amplitude_mm: *a.get_ref(),
                            at_s: m.at_s.unwrap_or(0.5),
                            hold_s: m.hold_s.unwrap_or(1.0),
                        },
                        other => {
                            return Err(at(
                                m.disturbance.span().start,
                                format!(
                                    "matrix disturbance `{other}`: only sine and step matrices exist; use [[runs]] for ramp, chirp and csv"
                                ),
                            ));
                        }
                    };
                    dist.validate(bench).map_err(|e| at(a.span().start, e))?;
                    for &mode in &modes {
                        let paper = raw
                            .paper
                            .iter()
                            .find(|p| {
                                p.disturbance == kind
                                    && p.amplitude_mm == *a.get_ref()
                                    && p.frequency_hz == f.map(|f| *f.get_ref())
                                    && p.mode == mode.name()
                            })
                            .map(|p| PaperRef {
                                mean_pct: p.mean_pct,
                                peak_pct: p.peak_pct,
                            });
                        for rep in 0..def_reps {
                            runs.push(RunSpec {
                                index: 0,
                                name: format!("{}-{}", dist.label(), mode.name()),
                                disturbance: dist.clone(),
                                mode,
                                force_setpoint: def_force,
                                preload_s: def_preload,
                                settle_s: def_settle,
                                repetition: rep,
                                seed: raw.seed,
                                paper,
                                plant_overrides: plant.clone(),
                                faults: Vec::new(),
                            });
                        }
                    }
                }
            }
        }
    }
    if runs.is_empty() {
        return Err(at(
            0,
            "the profile has no runs ([[runs]] or [[matrix]])".into(),
        ));
    }
    for (i, r) in runs.iter_mut().enumerate() {
        r.index = i;
        if !r.plant_overrides.is_empty() {
            let tag: Vec<String> = r
                .plant_overrides
                .iter()
                .map(|(k, v)| format!("{}x{v}", k.rsplit('.').next().unwrap_or(k)))
                .collect();
            r.name = format!("{}-{}", r.name, tag.join("-"));
        }
    }
    Ok(RunPlan {
        name: raw.name,
        description: raw.description,
        file: path.into(),
        seed: raw.seed,
        runs,
        limits,
    })
}
