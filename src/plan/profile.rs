//! Test profiles: a campaign of runs, as a list and/or a matrix, counted, expanded and
//! validated into a `RunPlan` before anything moves. Every number is checked (finite, in
//! range, against the narrowed limits); errors carry file, line, column and what is wrong.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bench_config::faults::Fault;
use bench_config::located::{self, Checker, ConfigErrors, FieldPath};
use bench_config::{BenchConfig, Limits, PlantConstants, RawLimits, limits};
use serde::{Deserialize, Serialize};

use super::budget::{self, Budget};
use super::disturbance::Disturbance;
use crate::rt::control::Mode;
use crate::rt::reference::{ForceSetpoint, Injection, Trajectory};
use crate::rt::sequencer::{Durations, Timing};

/// Checks a force set-point against the bench and the narrowed force limit.
fn validate_setpoint(
    sp: &ForceSetpoint,
    bench: &BenchConfig,
    limits: &Limits,
    path: &FieldPath,
    c: &mut Checker,
) {
    let bound = limits.force_abs_n.bound;
    let finite = |c: &mut Checker, p: FieldPath, v: f64| {
        c.rule(p, v.is_finite(), || format!("{v} is not a finite force"));
    };
    match *sp {
        ForceSetpoint::Constant(f) => finite(c, path.clone(), f),
        ForceSetpoint::Sine {
            offset_n,
            amplitude_n,
            frequency_hz,
        } => {
            finite(c, path.key("offset_n"), offset_n);
            finite(c, path.key("amplitude_n"), amplitude_n);
            c.positive(
                path.key("frequency_hz"),
                frequency_hz,
                0.25 * bench.loop_().rate_hz,
            );
        }
    }
    let peak = sp.peak_abs_n();
    c.rule(path.clone(), peak.is_nan() || peak <= bound, || {
        format!(
            "the set-point reaches {} N, beyond the force limit force_abs_n = {bound} N",
            located::num(peak)
        )
    });
    // what the tested cylinder can push at all: the whole supply across the piston (the
    // bench's [control.plant]); beyond it the force saturates and the loop winds up
    let k = bench.plant_constants();
    let stall_n = (k.p_s_pa - k.p_0_pa) * k.a_p_m2;
    c.rule(path.clone(), peak.is_nan() || peak > bound || peak <= stall_n, || {
        format!(
            "the set-point reaches {} N, more than the tested cylinder can hold: (p_s - p_0) * A_p = {} N with the bench's [control.plant] (p_s {} Pa, p_0 {} Pa, A_p {} m2)",
            located::num(peak),
            located::num((stall_n * 10.0).floor() / 10.0),
            located::num(k.p_s_pa),
            located::num(k.p_0_pa),
            located::num(k.a_p_m2),
        )
    });
}

/// Plant factors as TOML writes them: `"fluid.beta_e_pa" = 0.6` (a quoted key) and
/// `fluid.beta_e_pa = 0.6` (a dotted key, which TOML makes a nested table) are the same
/// factor; anything but a number at the end is said with what it is.
mod factors {
    use std::collections::BTreeMap;

    use serde::de::{Deserializer, MapAccess, SeqAccess, Visitor};

    struct Flat;

    impl<'de> Visitor<'de> for Flat {
        type Value = BTreeMap<String, f64>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a table of plant factors such as { \"fluid.beta_e_pa\" = 0.6 }")
        }

        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some(key) = map.next_key::<String>()? {
                match map.next_value::<Factor>()? {
                    Factor::One(x) => {
                        out.insert(key, x);
                    }
                    Factor::Nested(inner) => {
                        for (k, x) in inner {
                            out.insert(format!("{key}.{k}"), x);
                        }
                    }
                }
            }
            Ok(out)
        }
    }

    /// A factor, or a table of them under a dotted key's first parts.
    enum Factor {
        One(f64),
        Nested(BTreeMap<String, f64>),
    }

    impl<'de> serde::Deserialize<'de> for Factor {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            d.deserialize_any(FactorVisitor)
        }
    }

    struct FactorVisitor;

    impl<'de> Visitor<'de> for FactorVisitor {
        type Value = Factor;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a plant factor (a number such as 0.6)")
        }

        fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Factor, E> {
            Ok(Factor::One(v))
        }

        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Factor, E> {
            Ok(Factor::One(v as f64))
        }

        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Factor, E> {
            Ok(Factor::One(v as f64))
        }

        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Factor, A::Error> {
            Flat.visit_map(map).map(Factor::Nested)
        }
    }

    pub fn one<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        d.deserialize_map(Flat)
    }

    struct List;

    impl<'de> Visitor<'de> for List {
        type Value = Vec<BTreeMap<String, f64>>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a list of tables of plant factors")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut out = Vec::new();
            while let Some(m) = seq.next_element::<Table>()? {
                out.push(m.0);
            }
            Ok(out)
        }
    }

    struct Table(BTreeMap<String, f64>);

    impl<'de> serde::Deserialize<'de> for Table {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            one(d).map(Table)
        }
    }

    pub fn list<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<BTreeMap<String, f64>>, D::Error> {
        d.deserialize_seq(List)
    }
}

/// The paper's reference ratios for a cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PaperRef {
    /// The paper's mean-error enhancement for this run (%).
    pub mean_pct: Option<f64>,
    /// The paper's peak-error enhancement for this run (%).
    pub peak_pct: Option<f64>,
}

/// Settings every run inherits unless it sets its own.
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct Defaults {
    /// The force set-point: a number (N), or `{ offset_n, amplitude_n, frequency_hz }` for a
    /// sine about an offset.
    #[serde(default)]
    force_setpoint_n: Option<ForceSetpoint>,
    /// Extra settling at the set-point before the disturbance (added to `settle_s`).
    #[serde(default)]
    preload_s: Option<f64>,
    /// Time at the set-point after the ramp, before the disturbance starts.
    #[serde(default)]
    settle_s: Option<f64>,
    /// The start of a sine's full amplitude not evaluated (whole periods of at least this).
    #[serde(default)]
    transient_s: Option<f64>,
    /// How many times each run is played (seeds differ per repetition).
    #[serde(default)]
    repetitions: Option<u32>,
}

/// One run as written in a profile's `[[runs]]`.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawRun {
    /// The run's name in files and tables (default: its disturbance label and mode).
    #[serde(default)]
    name: Option<String>,
    /// What the disturbance rod plays (one of the kinds below).
    disturbance: Disturbance,
    /// Compensation: `none`, `gcf1`, `gcf2_gcf3`, `compound`, `cross_ff` (bench-only) or
    /// `own_motion_ff`.
    mode: String,
    /// As `defaults.force_setpoint_n`, for this run.
    #[serde(default)]
    force_setpoint_n: Option<ForceSetpoint>,
    /// As `defaults.preload_s`, for this run.
    #[serde(default)]
    preload_s: Option<f64>,
    /// As `defaults.settle_s`, for this run.
    #[serde(default)]
    settle_s: Option<f64>,
    /// As `defaults.repetitions`, for this run.
    #[serde(default)]
    repetitions: Option<u32>,
    /// The paper's values to print beside this run's ratios.
    #[serde(default)]
    paper: Option<PaperRef>,
    /// Plant factors for this run (`"fluid.beta_e_pa" = 1.1` multiplies it, quoted or as a dotted key; `model.<constant>`
    /// scales what the compensators assume instead; `sensors.noise` every sensor's noise σ).
    /// Each factor 0.5 … 2 (the stability bounds' plant set), `sensors.noise` 0.5 … 10.
    #[serde(default, deserialize_with = "factors::one")]
    plant: BTreeMap<String, f64>,
    /// Faults to inject (emulator only), each a table or the `vcan-sim --fault` text.
    #[serde(default)]
    faults: Vec<Fault>,
    /// A sine added to the tested valve command (the loop-gain measurement).
    #[serde(default)]
    injection: Option<Injection>,
}

/// A matrix: every combination of amplitudes, frequencies (sines) and modes.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawMatrix {
    /// `sine` or `step`: the kind every cell plays.
    disturbance: String,
    /// Amplitudes, one cell each.
    amplitude_mm: Vec<f64>,
    /// Sine frequencies, one cell each (a stepped sine).
    #[serde(default)]
    frequency_hz: Vec<f64>,
    /// Sine periods at full amplitude per cell.
    #[serde(default)]
    cycles: Option<u32>,
    /// Sine duration per cell instead of `cycles` (rounded up to whole periods).
    #[serde(default)]
    duration_s: Option<f64>,
    /// Sine fade-in (default one period).
    #[serde(default)]
    lead_in_s: Option<f64>,
    /// Sine fade-out after the full-amplitude periods (default the lead-in).
    #[serde(default)]
    lead_out_s: Option<f64>,
    /// Step time into the disturbance.
    #[serde(default)]
    at_s: Option<f64>,
    /// Time the step is held.
    #[serde(default)]
    hold_s: Option<f64>,
    /// Modes, one cell each.
    mode: Vec<String>,
    /// Plant factors for every cell (as `runs[].plant`).
    #[serde(default, deserialize_with = "factors::one")]
    plant: BTreeMap<String, f64>,
    /// Sets of plant factors, one cell each (robustness; as `runs[].plant`), beside the
    /// matrix's own plant, which is always played (`{}` would play it twice: refused).
    #[serde(default, deserialize_with = "factors::list")]
    plant_variations: Vec<BTreeMap<String, f64>>,
    /// As `defaults.force_setpoint_n`, for every cell (a preload); the cells' names say it.
    #[serde(default)]
    force_setpoint_n: Option<ForceSetpoint>,
}

/// A paper value for one cell of a matrix.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawPaper {
    /// The matrix kind the value belongs to (`sine` or `step`).
    disturbance: String,
    /// The cell's amplitude.
    amplitude_mm: f64,
    /// The cell's frequency (sines).
    #[serde(default)]
    frequency_hz: Option<f64>,
    /// The cell's mode.
    mode: String,
    /// The paper's mean-error enhancement (%).
    #[serde(default)]
    mean_pct: Option<f64>,
    /// The paper's peak-error enhancement (%).
    #[serde(default)]
    peak_pct: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct RawProfile {
    /// The campaign's name (safe for file names: A-Z a-z 0-9 . _ -).
    name: String,
    /// Free text, kept in the manifest.
    #[serde(default)]
    description: String,
    /// Seed of the emulator's noise (each run adds its repetition).
    #[serde(default = "default_seed")]
    seed: u64,
    /// What every run inherits unless it sets its own.
    #[serde(default)]
    defaults: Defaults,
    /// Runs, one by one.
    #[serde(default)]
    runs: Vec<RawRun>,
    /// Matrices, expanded to every combination.
    #[serde(default)]
    matrix: Vec<RawMatrix>,
    /// The paper's values, matched to matrix cells.
    #[serde(default)]
    paper: Vec<RawPaper>,
    /// Limits that narrow the bench's (a bound may only tighten, an action only strengthen).
    #[serde(default)]
    limits: RawLimits,
}

/// The JSON schema of a profile (the configuration reference).
pub fn schema() -> schemars::Schema {
    schemars::schema_for!(RawProfile)
}

fn default_seed() -> u64 {
    1
}

/// One run, fully specified and validated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSpec {
    pub index: usize,
    pub name: String,
    pub disturbance: Disturbance,
    /// The trajectory the loop plays (a CSV table is read once, by `check`).
    #[serde(skip)]
    pub trajectory: Arc<Trajectory>,
    pub mode: Mode,
    pub force_setpoint: ForceSetpoint,
    pub preload_s: f64,
    pub settle_s: f64,
    /// The start of a sine's full amplitude that the window leaves out.
    pub transient_s: f64,
    /// Which repetition of its run this is, from 1 (as every number people read).
    pub repetition: u32,
    /// The number of this run's condition in the campaign (runs of one condition are scored
    /// together and never split across shards).
    pub condition: usize,
    /// SHA-256 of `condition_key` (summary.json's `condition_sha256`, by which `compare`
    /// pairs two campaigns' runs), computed once at expansion.
    pub condition_sha256: String,
    pub seed: u64,
    pub paper: Option<PaperRef>,
    /// Plant parameter factors (robustness campaigns), recorded in the manifest.
    pub plant_overrides: BTreeMap<String, f64>,
    /// The run's timing in cycles (computed once, here).
    #[serde(skip)]
    pub timing: Timing,
    pub faults: Vec<Fault>,
    /// A sine added to the tested valve's command (loop-gain measurement), if any.
    pub injection: Option<Injection>,
}

/// A plant-variation key with this prefix scales the compensators' model of the plant
/// (bench.toml's [plant_constants]), not the emulated plant: `model.flow_gain = 0.8`.
pub const MODEL_PREFIX: &str = "model.";

impl RunSpec {
    /// The emulator's noise seed as played: the campaign's seed plus the repetitions before
    /// this one (the first plays the seed itself).
    pub fn played_seed(&self) -> u64 {
        self.seed
            .wrapping_add(self.repetition.saturating_sub(1) as u64)
    }

    /// The emulated plant's factors (every key but `model.*`).
    pub fn plant_factors(&self) -> impl Iterator<Item = (&str, f64)> {
        self.plant_overrides
            .iter()
            .filter(|(k, _)| !k.starts_with(MODEL_PREFIX))
            .map(|(k, v)| (k.as_str(), *v))
    }

    /// The compensators' model constants: the bench's, times this run's `model.*` factors
    /// (validated by `check`; an unknown one leaves the constant as it is).
    pub fn model_constants(&self, base: &PlantConstants) -> PlantConstants {
        self.plant_overrides
            .iter()
            .filter_map(|(k, v)| Some((k.strip_prefix(MODEL_PREFIX)?, *v)))
            .fold(*base, |k, (name, f)| k.scaled(name, f).unwrap_or(k))
    }

    /// The condition this run belongs to: everything that defines the run but its mode (the
    /// disturbance with all its fields, the trajectory it expands to, set-point, preload,
    /// settle and transient times, faults, injection, plant variation, repetition). A mode's
    /// run is scored against the `none` run of the same condition, or not at all.
    pub fn condition_key(&self) -> String {
        use sha2::Digest;
        #[derive(Serialize)]
        struct Key<'a> {
            disturbance: &'a Disturbance,
            trajectory_sha256: String,
            force_setpoint: &'a ForceSetpoint,
            preload_s: f64,
            settle_s: f64,
            transient_s: f64,
            faults: &'a [Fault],
            injection: &'a Option<Injection>,
            plant_overrides: &'a BTreeMap<String, f64>,
            repetition: u32,
        }
        // the trajectory as played (a CSV table's samples, not its file name), exactly
        let digest = sha2::Sha256::digest(format!("{:?}", self.trajectory).as_bytes());
        let key = Key {
            disturbance: &self.disturbance,
            trajectory_sha256: digest.iter().map(|b| format!("{b:02x}")).collect(),
            force_setpoint: &self.force_setpoint,
            preload_s: self.preload_s,
            settle_s: self.settle_s,
            transient_s: self.transient_s,
            faults: &self.faults,
            injection: &self.injection,
            plant_overrides: &self.plant_overrides,
            repetition: self.repetition,
        };
        serde_json::to_string(&key).unwrap_or_default()
    }
}

/// The timing in cycles of a run playing `traj` on `bench` (computed once, here: the loop,
/// the budget and the screen read it), with the run's settle, preload and
/// transient times.
pub fn timing(
    bench: &BenchConfig,
    traj: &Trajectory,
    settle_s: f64,
    preload_s: f64,
    transient_s: f64,
) -> Timing {
    let (sq, to) = (bench.sequence(), bench.timeouts());
    let d = Durations {
        startup_timeout_s: to.startup_timeout_s,
        enable_timeout_s: sq.enable_timeout_s,
        ramp_s: sq.ramp_s,
        settle_s: settle_s + preload_s,
        taper_s: sq.taper_s,
        hold_release_s: to.hold_release_s,
        max_hold_s: to.max_hold_s,
        transient_s,
    };
    Timing::new(bench.period_s(), &d, traj)
}

/// A validated campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunPlan {
    pub name: String,
    pub description: String,
    pub file: PathBuf,
    pub seed: u64,
    pub runs: Vec<RunSpec>,
    /// The limits in force: the bench's, narrowed by the profile.
    pub limits: Limits,
    /// Planned bench time, cycles and CSV size.
    pub budget: Budget,
    /// The part of the campaign this plan is, if it is one.
    pub shard: Option<ShardPart>,
}

/// A shard as played: which part, and of what campaign (`merge` checks every run against it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardPart {
    pub index: u32,
    pub count: u32,
    /// Conditions of the whole campaign; this shard holds every `count`-th from condition `index`.
    pub conditions: usize,
    /// Runs of the whole campaign (numbered 1..=campaign_runs).
    pub campaign_runs: usize,
}

/// A shard that would hold no run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "--shard {index}/{count}: the campaign has only {conditions} condition(s) (a disturbance with its plant variation and repetition; shards split conditions), so shard {index} would hold no run; use at most {conditions} shards"
)]
pub struct EmptyShard {
    pub index: u32,
    pub count: u32,
    pub conditions: usize,
}

/// One part of a campaign split across machines: `index` of `count` (1-based, `--shard 2/3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

/// A `--shard` value that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}`: --shard takes I/N with 1 <= I <= N <= 100000, e.g. 2/3")]
pub struct BadShard(pub String);

impl std::str::FromStr for Shard {
    type Err = BadShard;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || BadShard(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u32, u32) =
            (i.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
        if index >= 1 && index <= count && count <= 100_000 {
            Ok(Shard { index, count })
        } else {
            Err(bad())
        }
    }
}

impl RunPlan {
    /// The campaign with `seed` in place of the profile's (`--seed`), for every run.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        for r in &mut self.runs {
            r.seed = seed;
        }
        self
    }

    /// The shard `s` of this campaign: every `count`-th *condition* (a disturbance with its
    /// plant variation and repetition), all of its modes together, since each mode is scored
    /// against the `none` run of its condition. Runs keep their campaign-wide index (and so
    /// their CSV names); the budget is the shard's.
    pub fn shard(mut self, s: Shard, bench: &BenchConfig) -> Result<Self, EmptyShard> {
        let conditions = self.runs.iter().map(|r| r.condition).max().unwrap_or(0);
        let campaign_runs = self.runs.len();
        self.runs
            .retain(|r| (r.condition - 1) % s.count as usize == s.index as usize - 1);
        if self.runs.is_empty() {
            return Err(EmptyShard {
                index: s.index,
                count: s.count,
                conditions,
            });
        }
        self.budget = budget::of(bench, self.runs.iter().map(|r| &r.timing));
        self.shard = Some(ShardPart {
            index: s.index,
            count: s.count,
            conditions,
            campaign_runs,
        });
        Ok(self)
    }
}

/// Every fault starts before its run's planned end (its nominal cycles, without holds): one
/// later would never act.
fn faults_within(faults: &[Fault], timing: &Timing, ts: f64, path: &FieldPath, c: &mut Checker) {
    let end_s = timing.nominal_cycles() as f64 * ts;
    for (i, f) in faults.iter().enumerate() {
        c.rule(path.key("faults").index(i).key("at_s"), f.at_s < end_s, || {
            format!(
                "the fault at {} s starts after its run ends ({} s planned, without holds); it would never act",
                f.at_s,
                (end_s * 1e3).round() / 1e3
            )
        });
    }
}

/// Longest name of a profile or a run (file names must fit the file system).
pub const MAX_NAME: usize = 100;

/// Whether `s` is a safe name: 1–100 of `A-Z a-z 0-9 . _ -`, not starting with `.` or `-`.
pub fn is_safe_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= MAX_NAME
        && !s.starts_with(['.', '-'])
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
}

/// A generated name made safe: other characters become `_`, cut to `MAX_NAME`.
pub fn sanitize_name(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .take(MAX_NAME)
        .collect();
    if out.starts_with(['.', '-']) || out.is_empty() {
        out.insert(0, 'r');
        out.truncate(MAX_NAME);
    }
    out
}

/// Reads, expands and validates a profile against the bench configuration.
pub fn load(path: &Path, bench: &BenchConfig) -> Result<RunPlan, ConfigErrors> {
    let text = located::read_text(path)?;
    parse(&text, path, bench)
}

/// `load` on text already read from `path`.
pub fn parse(text: &str, path: &Path, bench: &BenchConfig) -> Result<RunPlan, ConfigErrors> {
    // every error at once: the type errors, then what the rest of the file says when checked
    let read = located::from_toml_lenient::<RawProfile>(path, text);
    let mut errors = read.errors;
    let Some(raw) = read.value else {
        return Err(ConfigErrors(errors));
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    match expand(&raw, path, dir, bench) {
        Ok(plan) if errors.is_empty() => Ok(plan),
        Ok(_) => Err(ConfigErrors(errors)),
        Err(mut e) => {
            // a run taken out for its type error would leave "no runs": a whole-profile
            // error says nothing once a part of the file was not read
            if !errors.is_empty() {
                e.retain(|e| !e.path.0.is_empty());
            }
            // named at their places in the file, not in what was read without the bad runs
            for x in &mut e {
                x.path = located::remap(&x.path, &read.taken_out);
            }
            errors.extend(located::place(path, text, e).0);
            located::sort_by_place(&mut errors);
            Err(ConfigErrors(errors))
        }
    }
}

/// The profile's type errors only (misspelt keys, wrong types): what can be said of it while
/// the bench it is checked against is itself invalid.
pub fn type_errors(text: &str, path: &Path) -> Vec<located::ConfigError> {
    located::from_toml_lenient::<RawProfile>(path, text).errors
}

/// A matrix cell's errors (named at the cell's own fields: `amplitude_mm`, `frequency_hz`,
/// `cycles`…) placed on the matrix's lines: an amplitude at its element of `amplitude_mm`,
/// a frequency at its element of `frequency_hz`, anything else at the matrix's key; each
/// said once however many cells share it. Warnings pass through once too.
fn place_cell_errors(
    cell: Checker,
    matrix: &FieldPath,
    fi: Option<usize>,
    ai: usize,
    c: &mut Checker,
) {
    use bench_config::located::Seg;
    for e in cell.errors {
        let mut segs = e.path.0.into_iter();
        let path = match segs.next() {
            Some(Seg::Key(k)) if k == "amplitude_mm" => matrix.key(&k).index(ai),
            Some(Seg::Key(k)) if k == "frequency_hz" && fi.is_some() => {
                matrix.key(&k).index(fi.unwrap_or(0))
            }
            Some(Seg::Key(k)) => matrix.key(&k),
            _ => matrix.clone(),
        };
        let placed = located::FieldError::new(path, e.message);
        if !c.errors.contains(&placed) {
            c.errors.push(placed);
        }
    }
    for w in cell.warnings {
        if !c.warnings.contains(&w) {
            c.warnings.push(w);
        }
    }
}

/// Paths of the profile document, for errors.
fn root() -> FieldPath {
    FieldPath::root()
}

fn expand(
    raw: &RawProfile,
    file: &Path,
    dir: &Path,
    bench: &BenchConfig,
) -> Result<RunPlan, Vec<located::FieldError>> {
    let mut c = Checker::default();
    c.rule("name", is_safe_name(&raw.name), || {
        format!(
            "`{}` is not a safe profile name (1-{MAX_NAME} of A-Z a-z 0-9 . _ -, not starting with . or -)",
            raw.name
        )
    });
    let limits = limits::narrow(bench.limits(), &raw.limits, &"limits".into(), &mut c);
    let caps = bench.caps();
    let def = run_defaults(&raw.defaults, bench, &limits, &mut c);
    check_matrix_shapes(raw, &mut c);
    check_paper(raw, &mut c);
    let count = count_runs(raw, def.repetitions);
    c.rule(root(), count > 0 || !c.ok(), || {
        "the profile has no runs ([[runs]] or [[matrix]])".into()
    });
    if count > caps.max_runs as u128 {
        c.rule(root(), false, || {
            format!(
                "the profile expands to {count} runs, more than caps.max_runs = {} of the bench",
                caps.max_runs
            )
        });
        return Err(c.errors);
    }
    let cx = Expand {
        bench,
        limits: &limits,
        dir,
        seed: raw.seed,
        def,
        paper: &raw.paper,
    };
    let (mut runs, origin) = cx.all_runs(raw, count as usize, &mut c);
    let mut keys: Vec<String> = Vec::new();
    for (i, r) in runs.iter_mut().enumerate() {
        // One numbering for people: runs and conditions count from 1 everywhere (screen,
        // messages, manifest, summary, results and log names).
        r.index = i + 1;
        let key = r.condition_key();
        r.condition_sha256 = {
            use sha2::Digest;
            let d = sha2::Sha256::digest(key.as_bytes());
            d.iter().map(|b| format!("{b:02x}")).collect()
        };
        r.condition = 1 + keys.iter().position(|k| *k == key).unwrap_or_else(|| {
            keys.push(key);
            keys.len() - 1
        });
    }
    if c.ok() {
        refuse_duplicates(&runs, &origin, &mut c);
    }
    let budget = budget::of(bench, runs.iter().map(|r| &r.timing));
    c.extend(budget.check(bench));
    c.finish(RunPlan {
        name: raw.name.clone(),
        description: raw.description.clone(),
        file: file.into(),
        seed: raw.seed,
        runs,
        limits,
        budget,
        shard: None,
    })
}

/// Two runs of one condition, mode and repetition (two identical entries, or one entry
/// twice): their baselines and any comparison could not tell them apart. Said once per entry,
/// at the later one.
fn refuse_duplicates(runs: &[RunSpec], origin: &[FieldPath], c: &mut Checker) {
    let mut seen: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let mut said: Vec<&FieldPath> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let key = format!("{}|{}|{}", r.condition_key(), r.mode.name(), r.repetition);
        let Some(&first) = seen.get(&key) else {
            seen.insert(key, i);
            continue;
        };
        let Some(at) = origin.get(i) else { continue };
        if said.contains(&at) {
            continue;
        }
        said.push(at);
        let f = &runs[first];
        c.rule(at.clone(), false, || {
            format!(
                "run {} ({}) plays run {} ({}{}) again: the same condition, mode and repetition; for repeats give repetitions = N",
                r.index,
                r.name,
                f.index,
                f.name,
                origin
                    .get(first)
                    .map_or(String::new(), |p| format!(", from {p}"))
            )
        });
    }
}

/// The `[defaults]` of every run, validated.
fn run_defaults(
    d: &Defaults,
    bench: &BenchConfig,
    limits: &Limits,
    c: &mut Checker,
) -> RunDefaults {
    let caps = bench.caps();
    let def = RunDefaults {
        force: d.force_setpoint_n.unwrap_or(ForceSetpoint::Constant(0.0)),
        preload_s: c.range(
            "defaults.preload_s",
            d.preload_s.unwrap_or(0.0),
            0.0,
            caps.max_run_s,
        ),
        settle_s: c.range(
            "defaults.settle_s",
            d.settle_s.unwrap_or(0.5),
            0.0,
            caps.max_run_s,
        ),
        transient_s: c.range(
            "defaults.transient_s",
            d.transient_s.unwrap_or(1.0),
            0.0,
            caps.max_run_s,
        ),
        transient_written: d.transient_s.is_some(),
        repetitions: d.repetitions.unwrap_or(1),
    };
    validate_setpoint(
        &def.force,
        bench,
        limits,
        &"defaults.force_setpoint_n".into(),
        c,
    );
    c.int("defaults.repetitions", def.repetitions, 1, u32::MAX);
    def
}

/// Each matrix is a sine (with frequencies) or a step matrix: checked before counting.
fn check_matrix_shapes(raw: &RawProfile, c: &mut Checker) {
    for (i, m) in raw.matrix.iter().enumerate() {
        let p = root().key("matrix").index(i).key("disturbance");
        let kind = m.disturbance.as_str();
        c.rule(p.clone(), kind == "sine" || kind == "step", || {
            format!("matrix disturbance `{kind}`: only sine and step matrices exist; use [[runs]] for ramp, chirp and csv")
        });
        c.rule(p, kind != "sine" || !m.frequency_hz.is_empty(), || {
            "a sine matrix needs frequency_hz".into()
        });
        // a field of the other kind is a mistake, not a value to ignore (as [[runs]] says)
        let sine_only = [
            ("frequency_hz", !m.frequency_hz.is_empty()),
            ("cycles", m.cycles.is_some()),
            ("duration_s", m.duration_s.is_some()),
            ("lead_in_s", m.lead_in_s.is_some()),
            ("lead_out_s", m.lead_out_s.is_some()),
        ];
        let step_only = [("at_s", m.at_s.is_some()), ("hold_s", m.hold_s.is_some())];
        let (foreign, of) = match kind {
            "sine" => (&step_only[..], "step"),
            "step" => (&sine_only[..], "sine"),
            _ => (&[][..], ""),
        };
        for (key, given) in foreign {
            c.rule(root().key("matrix").index(i).key(key), !given, || {
                format!("`{key}` is a {of} matrix's field; this matrix is a {kind} one")
            });
        }
    }
}

/// The paper's values: a sine or step cell, a mode this build has, enhancements that are
/// finite percentages (at most 100: no error is less than none). NaN once reached the
/// terminal's table.
fn check_paper(raw: &RawProfile, c: &mut Checker) {
    for (i, p) in raw.paper.iter().enumerate() {
        let path = root().key("paper").index(i);
        let kind = p.disturbance.as_str();
        c.rule(
            path.key("disturbance"),
            kind == "sine" || kind == "step",
            || format!("`{kind}`: a paper value belongs to a sine or step matrix cell"),
        );
        if let Err(e) = Mode::parse(&p.mode) {
            c.rule(path.key("mode"), false, || e.to_string());
        }
        c.rule(path.key("amplitude_mm"), p.amplitude_mm.is_finite(), || {
            format!("{} is not an amplitude in mm", located::num(p.amplitude_mm))
        });
        percentages(p.mean_pct, p.peak_pct, &path, c);
    }
    for (i, r) in raw.runs.iter().enumerate() {
        if let Some(p) = r.paper {
            let path = root().key("runs").index(i).key("paper");
            percentages(p.mean_pct, p.peak_pct, &path, c);
        }
    }
}

/// A paper value's mean and peak enhancement: finite, at most 100 %.
fn percentages(mean: Option<f64>, peak: Option<f64>, path: &FieldPath, c: &mut Checker) {
    for (key, v) in [("mean_pct", mean), ("peak_pct", peak)] {
        if let Some(v) = v {
            c.rule(path.key(key), v.is_finite() && v <= 100.0, || {
                format!(
                    "{} is not an enhancement in % (a finite number, at most 100)",
                    located::num(v)
                )
            });
        }
    }
}

/// Runs the profile asks for, counted without expanding anything (saturating).
fn count_runs(raw: &RawProfile, def_reps: u32) -> u128 {
    let runs: u128 = raw
        .runs
        .iter()
        .map(|r| r.repetitions.unwrap_or(def_reps) as u128)
        .sum();
    let matrices: u128 = raw
        .matrix
        .iter()
        .map(|m| {
            let freqs = if m.disturbance == "sine" {
                m.frequency_hz.len()
            } else {
                1
            };
            (1 + m.plant_variations.len() as u128)
                .saturating_mul(freqs as u128)
                .saturating_mul(m.amplitude_mm.len() as u128)
                .saturating_mul(m.mode.len() as u128)
                .saturating_mul(def_reps as u128)
        })
        .fold(0u128, u128::saturating_add);
    runs.saturating_add(matrices)
}

#[derive(Debug, Clone, Copy)]
struct RunDefaults {
    force: ForceSetpoint,
    preload_s: f64,
    settle_s: f64,
    transient_s: f64,
    /// Whether `[defaults]` writes `transient_s` (a default one that leaves a short sine no
    /// whole period after it lets the window take every period; a written one is refused).
    transient_written: bool,
    repetitions: u32,
}

/// What expansion needs besides the raw runs.
struct Expand<'a> {
    bench: &'a BenchConfig,
    limits: &'a Limits,
    dir: &'a Path,
    seed: u64,
    def: RunDefaults,
    paper: &'a [RawPaper],
}

/// What a profile may do to the emulated plant: each parameter within the plant set the
/// stability bounds are computed over (K × 0.5–2 is its widest), the sensors' noise from half
/// to ten times the shipped σ (a noise-free load cell looks stuck to its watchdog; `check`
/// also holds the noise to the oscillation limit).
fn factor_range(key: &str) -> (f64, f64) {
    if key == vcan_sim::params::NOISE_FIELD {
        (0.5, 10.0)
    } else {
        (0.5, 2.0)
    }
}

impl Expand<'_> {
    fn mode(&self, m: &str, path: FieldPath, c: &mut Checker) -> Option<Mode> {
        Mode::parse(m)
            .map_err(|e| c.rule(path, false, || e.to_string()))
            .ok()
    }

    fn plant(
        &self,
        plant: &BTreeMap<String, f64>,
        path: &FieldPath,
        c: &mut Checker,
    ) -> BTreeMap<String, f64> {
        let mut out = BTreeMap::new();
        for (k, &v) in plant {
            let p = path.key(k);
            if let Some(name) = k.strip_prefix(MODEL_PREFIX) {
                match self.bench.plant_constants().scaled(name, v) {
                    Err(e) => c.rule(p.clone(), false, || e.to_string()),
                    Ok(k) => c.rule(p.clone(), k.p_0_pa < k.p_s_pa, || {
                        format!("model factor {name} = {v} puts p_0 at or above p_s")
                    }),
                }
            } else {
                let mut params = vcan_sim::PlantParams::default();
                if let Err(e) = params.scale(k, v) {
                    c.rule(p.clone(), false, || e.to_string());
                }
            }
            let (lo, hi) = factor_range(k);
            c.rule(p, (lo..=hi).contains(&v), || {
                format!("plant factor {k} = {v} is outside {lo}..{hi}")
            });
            out.insert(k.clone(), v);
        }
        out
    }

    /// A loop-gain injection: a small sine below a quarter of the loop rate.
    fn injection(&self, inj: &Injection, p: &FieldPath, c: &mut Checker) {
        let fl = self.bench.force_loop();
        c.range(
            p.key("amplitude_v"),
            inj.amplitude_v,
            0.0,
            fl.output_limit_v.min(1.0),
        );
        c.positive(
            p.key("frequency_hz"),
            inj.frequency_hz,
            0.25 * self.bench.loop_().rate_hz,
        );
    }

    /// A run's faults, injection and name.
    fn run_extras(&self, r: &RawRun, path: &FieldPath, max_s: f64, c: &mut Checker) {
        for (i, f) in r.faults.iter().enumerate() {
            f.validate(
                &path.key("faults").index(i),
                self.bench.bus_count(),
                max_s,
                c,
            );
        }
        if let Some(inj) = &r.injection {
            self.injection(inj, &path.key("injection"), c);
        }
        if let Some(n) = &r.name {
            c.rule(path.key("name"), is_safe_name(n), || {
                format!("`{n}` is not a safe run name (1-{MAX_NAME} of A-Z a-z 0-9 . _ -, not starting with . or -)")
            });
        }
    }

    /// A written `transient_s` that leaves a sine no whole period after it is refused: the
    /// window would silently take the transient in (it takes every period then).
    fn check_transient(&self, traj: &Trajectory, label: &str, c: &mut Checker) {
        let Trajectory::Sine {
            f_hz,
            lead_s,
            duration_s,
            ..
        } = *traj
        else {
            return;
        };
        let t = self.def.transient_s;
        let (start, _) = crate::rt::sequencer::window_s(traj, t);
        let skipped = start > lead_s || t <= 0.0;
        c.rule("defaults.transient_s", !self.def.transient_written || skipped, || {
            format!(
                "transient_s = {t} s leaves no whole period after it in {label} ({} s at full amplitude, periods of {} s); lower it or play more cycles",
                located::num(duration_s - lead_s),
                located::num(1.0 / f_hz)
            )
        });
    }

    /// Every entry's runs, in the file's order, and each run's entry (for what is said of it).
    fn all_runs(
        &self,
        raw: &RawProfile,
        count: usize,
        c: &mut Checker,
    ) -> (Vec<RunSpec>, Vec<FieldPath>) {
        let mut runs = Vec::with_capacity(count);
        let mut origin: Vec<FieldPath> = Vec::with_capacity(count);
        for (i, r) in raw.runs.iter().enumerate() {
            let p = root().key("runs").index(i);
            self.run(r, &p, &mut runs, c);
            origin.resize(runs.len(), p);
        }
        for (i, m) in raw.matrix.iter().enumerate() {
            let p = root().key("matrix").index(i);
            self.matrix(m, &p, &mut runs, c);
            origin.resize(runs.len(), p);
        }
        (runs, origin)
    }

    fn run(&self, r: &RawRun, path: &FieldPath, runs: &mut Vec<RunSpec>, c: &mut Checker) {
        let mode = self.mode(&r.mode, path.key("mode"), c);
        let traj = r.disturbance.validate(
            self.bench,
            self.limits,
            self.dir,
            &path.key("disturbance"),
            c,
        );
        let plant = self.plant(&r.plant, &path.key("plant"), c);
        let force = r.force_setpoint_n.unwrap_or(self.def.force);
        if r.force_setpoint_n.is_some() {
            validate_setpoint(
                &force,
                self.bench,
                self.limits,
                &path.key("force_setpoint_n"),
                c,
            );
        }
        let max_s = self.bench.caps().max_run_s;
        // what the run writes is checked here; what it inherits was checked once, in
        // [defaults], and is not said again at every run
        // [defaults], and is not said again at every run (a throw-away checker still records
        // the field's range for the reference)
        let mut own_s = |key: &str, v: Option<f64>, inherited: f64| match v {
            Some(v) => c.range(path.key(key), v, 0.0, max_s),
            None => Checker::default().range(path.key(key), inherited, 0.0, max_s),
        };
        let preload_s = own_s("preload_s", r.preload_s, self.def.preload_s);
        let settle_s = own_s("settle_s", r.settle_s, self.def.settle_s);
        let reps = match r.repetitions {
            Some(n) => c.int(path.key("repetitions"), n, 1, u32::MAX),
            None => {
                Checker::default().int(path.key("repetitions"), self.def.repetitions, 1, u32::MAX)
            }
        };
        self.run_extras(r, path, max_s, c);
        let (Some(mode), Some(traj)) = (mode, traj) else {
            return;
        };
        if !c.ok() {
            return;
        }
        let name = r.name.clone().unwrap_or_else(|| {
            let name = named(&r.disturbance.label(), mode, &plant);
            with_setpoint(name, &force, r.force_setpoint_n.is_some())
        });
        self.check_transient(&traj, &r.disturbance.label(), c);
        let timing = timing(self.bench, &traj, settle_s, preload_s, self.def.transient_s);
        faults_within(&r.faults, &timing, self.bench.period_s(), path, c);
        let traj = Arc::new(traj);
        for rep in 0..reps {
            runs.push(RunSpec {
                index: 0,
                name: name.clone(),
                disturbance: r.disturbance.clone(),
                trajectory: traj.clone(),
                mode,
                force_setpoint: force,
                preload_s,
                settle_s,
                transient_s: self.def.transient_s,
                repetition: rep + 1,
                condition: 0,
                condition_sha256: String::new(),
                seed: self.seed,
                paper: r.paper,
                plant_overrides: plant.clone(),
                timing,
                faults: r.faults.clone(),
                injection: r.injection,
            });
        }
    }

    fn matrix(&self, m: &RawMatrix, path: &FieldPath, runs: &mut Vec<RunSpec>, c: &mut Checker) {
        let modes: Vec<Option<Mode>> = m
            .mode
            .iter()
            .enumerate()
            .map(|(i, s)| self.mode(s, path.key("mode").index(i), c))
            .collect();
        let base = self.plant(&m.plant, &path.key("plant"), c);
        let mut variations = vec![base.clone()];
        for (i, v) in m.plant_variations.iter().enumerate() {
            c.rule(path.key("plant_variations").index(i), v.values().any(|f| *f != 1.0), || {
                "the matrix's own plant again (no factor other than 1): it is always played; leave this variation out".to_string()
            });
            let mut p = base.clone();
            p.extend(self.plant(v, &path.key("plant_variations").index(i), c));
            variations.push(p);
        }
        let force = m.force_setpoint_n.unwrap_or(self.def.force);
        if m.force_setpoint_n.is_some() {
            let p = path.key("force_setpoint_n");
            validate_setpoint(&force, self.bench, self.limits, &p, c);
        }
        let named = m.force_setpoint_n.is_some();
        // the kind and the frequencies were checked before counting
        let kind = m.disturbance.as_str();
        let freqs: Vec<Option<(usize, f64)>> = if kind == "sine" {
            m.frequency_hz
                .iter()
                .copied()
                .enumerate()
                .map(Some)
                .collect()
        } else {
            vec![None]
        };
        // every cell is checked even after another error (one in [defaults] once hid them)
        for plant in &variations {
            for f in &freqs {
                for (ai, &a) in m.amplitude_mm.iter().enumerate() {
                    let dist = self.matrix_cell(m, a, f.map(|f| f.1));
                    let mut cell = Checker::default();
                    let traj = dist.validate(self.bench, self.limits, self.dir, &root(), &mut cell);
                    place_cell_errors(cell, path, f.map(|f| f.0), ai, c);
                    let Some(traj) = traj else {
                        continue;
                    };
                    self.check_transient(&traj, &dist.label(), c);
                    let traj = Arc::new(traj);
                    let cells = Cells {
                        force,
                        named,
                        frequency_hz: f.map(|f| f.1),
                    };
                    for mode in modes.iter().flatten() {
                        self.push_cell(runs, &dist, &traj, *mode, plant, cells);
                    }
                }
            }
        }
    }

    /// One cell of a matrix: a sine of `cycles` or `duration_s` (default 6 s) after its
    /// lead-in, or a step.
    fn matrix_cell(&self, m: &RawMatrix, a: f64, f: Option<f64>) -> Disturbance {
        match f {
            Some(f) => Disturbance::Sine {
                amplitude_mm: a,
                frequency_hz: f,
                cycles: m.cycles,
                duration_s: m.duration_s.or(m.cycles.is_none().then_some(6.0)),
                lead_in_s: m.lead_in_s,
                lead_out_s: m.lead_out_s,
            },
            None => Disturbance::Step {
                amplitude_mm: a,
                at_s: m.at_s.unwrap_or(0.5),
                hold_s: m.hold_s.unwrap_or(1.0),
            },
        }
    }

    fn push_cell(
        &self,
        runs: &mut Vec<RunSpec>,
        dist: &Disturbance,
        traj: &Arc<Trajectory>,
        mode: Mode,
        plant: &BTreeMap<String, f64>,
        cells: Cells,
    ) {
        let f = cells.frequency_hz;
        let paper = self
            .paper
            .iter()
            .find(|p| {
                p.disturbance == dist.kind()
                    && Some(p.amplitude_mm) == dist.amplitude_mm()
                    && p.frequency_hz == f
                    && p.mode == mode.name()
            })
            .map(|p| PaperRef {
                mean_pct: p.mean_pct,
                peak_pct: p.peak_pct,
            });
        let d = &self.def;
        let timing = timing(self.bench, traj, d.settle_s, d.preload_s, d.transient_s);
        let name = with_setpoint(named(&dist.label(), mode, plant), &cells.force, cells.named);
        for rep in 0..self.def.repetitions {
            runs.push(RunSpec {
                index: 0,
                name: name.clone(),
                disturbance: dist.clone(),
                trajectory: traj.clone(),
                mode,
                force_setpoint: cells.force,
                preload_s: self.def.preload_s,
                settle_s: self.def.settle_s,
                transient_s: self.def.transient_s,
                repetition: rep + 1,
                condition: 0,
                condition_sha256: String::new(),
                seed: self.seed,
                paper,
                plant_overrides: plant.clone(),
                timing,
                faults: Vec::new(),
                injection: None,
            });
        }
    }
}

/// A matrix cell's set-point, whether the matrix set it (then the cell's name carries it:
/// the same cell at two set-points is two runs), and its sine frequency.
#[derive(Clone, Copy)]
struct Cells {
    force: ForceSetpoint,
    named: bool,
    frequency_hz: Option<f64>,
}

/// A set-point in a run's name: `2000n`, or `sine-500n-100n-1hz` (offset, amplitude, rate).
fn setpoint_label(f: &ForceSetpoint) -> String {
    match *f {
        // −0 N is 0 N (the names must not tell them apart)
        ForceSetpoint::Constant(n) => format!("{}n", n + 0.0),
        ForceSetpoint::Sine {
            offset_n,
            amplitude_n,
            frequency_hz,
        } => format!("sine-{offset_n}n-{amplitude_n}n-{frequency_hz}hz"),
    }
}

/// A generated name with its set-point when it is not 0 N, or when the entry (a run, a
/// matrix) sets it itself: two set-points of one disturbance are two names.
fn with_setpoint(name: String, force: &ForceSetpoint, set_here: bool) -> String {
    if set_here || *force != ForceSetpoint::Constant(0.0) {
        sanitize_name(&format!("{name}-{}", setpoint_label(force)))
    } else {
        name
    }
}

/// A generated run name: the disturbance's label, the mode and the plant factors.
fn named(label: &str, mode: Mode, plant: &BTreeMap<String, f64>) -> String {
    let mut name = format!("{label}-{}", mode.name());
    // the whole key: `disturbance.cylinder.a_p_m2` and `model.a_p_m2` are different runs
    for (k, v) in plant {
        name.push_str(&format!("-{k}x{v}"));
    }
    sanitize_name(&name)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two set-points of one disturbance are two names wherever the set-point comes from: a
    /// run's own, the defaults' (when not 0 N), a matrix's.
    #[test]
    fn a_runs_name_says_its_set_point() {
        let text = r#"name = "n"
[defaults]
force_setpoint_n = 500.0
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }
mode = "none"
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }
mode = "none"
force_setpoint_n = 0.0
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }
mode = "none"
force_setpoint_n = { offset_n = 1000.0, amplitude_n = 200.0, frequency_hz = 1.0 }
"#;
        let cfg = BenchConfig::shipped();
        let plan = parse(text, Path::new("n.toml"), &cfg).unwrap();
        let names: Vec<&str> = plan.runs.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "step-1mm-none-500n",
                "step-1mm-none-0n",
                "step-1mm-none-sine-1000n-200n-1hz"
            ]
        );
        // at 0 N from the defaults the name is as it always was (Table 2's names)
        // (and the run that says 0 N itself is then the same run twice: refused)
        let plain = text.replace("force_setpoint_n = 500.0", "force_setpoint_n = 0.0");
        let err = parse(&plain, Path::new("n.toml"), &cfg)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("plays run 1 (step-1mm-none, from runs[#1]) again"),
            "{err}"
        );
        let first = &plain[..plain.find("[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }\nmode = \"none\"\nforce_setpoint_n = 0.0").unwrap()];
        let plan = parse(first, Path::new("n.toml"), &cfg).unwrap();
        assert_eq!(plan.runs[0].name, "step-1mm-none");
    }

    /// A dotted key is a nested table in TOML: the same factor as the quoted key, in a run,
    /// a matrix and its variations.
    #[test]
    fn dotted_and_quoted_plant_keys_are_the_same_factor() {
        let quoted = r#"name = "f"
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }
mode = "none"
plant = { "sensors.noise" = 2.0, "tested.valve.k_sv_m_per_v" = 0.8 }
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [1.0]
cycles = 1
mode = ["none"]
plant = { "fluid.beta_e_pa" = 0.6 }
plant_variations = [{ "coupling.k_n_m" = 2 }]
"#;
        let dotted = quoted
            .replace(r#""sensors.noise""#, "sensors.noise")
            .replace(
                r#""tested.valve.k_sv_m_per_v""#,
                "tested.valve.k_sv_m_per_v",
            )
            .replace(r#""fluid.beta_e_pa""#, "fluid.beta_e_pa")
            .replace(r#""coupling.k_n_m""#, "coupling.k_n_m");
        assert_ne!(quoted, dotted);
        let cfg = BenchConfig::shipped();
        let plant = |t: &str| -> Vec<BTreeMap<String, f64>> {
            parse(t, Path::new("f.toml"), &cfg)
                .unwrap()
                .runs
                .iter()
                .map(|r| r.plant_overrides.clone())
                .collect()
        };
        let (a, b) = (plant(quoted), plant(&dotted));
        assert_eq!(a, b);
        assert_eq!(a.len(), 3);
        assert_eq!(a[0]["tested.valve.k_sv_m_per_v"], 0.8);
        assert_eq!(a[2]["coupling.k_n_m"], 2.0);
        assert_eq!(a[2]["fluid.beta_e_pa"], 0.6);
    }

    #[test]
    fn names_are_safe_or_made_safe() {
        assert!(is_safe_name("paper-table2"));
        for bad in [
            "",
            "../../x",
            "a/b",
            ".hidden",
            "-x",
            "a b",
            &"x".repeat(101),
        ] {
            assert!(!is_safe_name(bad), "{bad:?}");
        }
        assert_eq!(sanitize_name("csv-my file/..x"), "csv-my_file_..x");
        assert!(is_safe_name(&sanitize_name("../..")));
    }

    #[test]
    fn huge_expansions_are_counted_before_anything_is_allocated() {
        let bench = BenchConfig::shipped();
        let text = "name = \"big\"\n[defaults]\nrepetitions = 4294967295\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.5, hold_s = 1.0 }\nmode = \"none\"\n";
        let e = parse(text, Path::new("big.toml"), &bench)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "big.toml:1:1: the profile expands to 4294967295 runs, more than caps.max_runs = 100000 of the bench"
        );
    }
}
