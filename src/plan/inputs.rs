//! A campaign's inputs, found and read once: the profile, the bench and the plant (each a
//! file, or the shipped one built in), validated into types and hashed. What is validated is
//! what is hashed and kept in the campaign's `inputs/` folder: every file is read once.

use std::path::{Path, PathBuf};

use bench_config::BenchConfig;
use bench_config::located::{ConfigError, ConfigErrors};
use sha2::{Digest, Sha256};

use super::profile::{self, RunPlan, Shard};
use crate::rt::control::{ControlError, Controller, Mode};
use crate::rt::reference::Trajectory;

/// Inputs that cannot be used (nothing has moved).
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error(transparent)]
    Read(#[from] ConfigError),
    #[error(transparent)]
    Invalid(#[from] ConfigErrors),
    #[error("{}: {source}", bench.display())]
    Controller {
        bench: PathBuf,
        #[source]
        source: ControlError,
    },
    #[error(transparent)]
    EmptyShard(#[from] crate::plan::profile::EmptyShard),
    /// A run's plant factors make the configured plant one the emulator cannot integrate
    /// (e.g. stiffer than 1000 RK4 steps per period allow).
    #[error("{profile}: run {run}: its plant factors on {plant}: {errors}")]
    PlantFactors {
        profile: PathBuf,
        run: String,
        plant: String,
        errors: String,
    },
    /// The configured plant itself cannot play on this bench's limits (its supply at the
    /// supply limit).
    #[error("{plant}: {errors} (run {run} of {profile} plays it)")]
    PlantForLimits {
        profile: PathBuf,
        run: String,
        plant: String,
        errors: String,
    },
}

/// Where a configuration comes from: a file, or the shipped one built into the binary.
#[derive(Debug, Clone)]
pub enum Source {
    File(PathBuf),
    BuiltIn(&'static str, &'static str),
}

impl Source {
    /// The shipped files' names and texts.
    pub const BENCH: (&str, &str) = ("bench.toml", bench_config::DEFAULT_BENCH_TOML);
    pub const PLANT: (&str, &str) = ("plant.toml", vcan_sim::params::DEFAULT_PLANT_TOML);

    /// `explicit`, else the shipped file's name (`name`) in `dir` if it is there, else the
    /// shipped `text` built in.
    pub fn find(
        explicit: &Option<PathBuf>,
        dir: &Path,
        (name, text): (&'static str, &'static str),
    ) -> Source {
        match explicit {
            Some(p) => Source::File(p.clone()),
            None if dir.join(name).is_file() => Source::File(dir.join(name)),
            None => Source::BuiltIn(name, text),
        }
    }

    /// The rig commands' bench: `explicit`, else bench-profiles/bench.toml, else built in.
    pub fn rig_bench(explicit: &Option<PathBuf>) -> Source {
        Source::find(explicit, Path::new("bench-profiles"), Source::BENCH)
    }

    /// The rig commands' plant: `explicit`, else bench-profiles/plant.toml, else built in.
    pub fn rig_plant(explicit: &Option<PathBuf>) -> Source {
        Source::find(explicit, Path::new("bench-profiles"), Source::PLANT)
    }

    /// The text, and the name errors give it.
    pub fn text(&self) -> Result<(String, PathBuf), InputError> {
        match self {
            Source::File(p) => Ok((bench_config::located::read_text(p)?, p.clone())),
            Source::BuiltIn(_, text) => Ok((text.to_string(), self.path())),
        }
    }

    /// The file, or `(built-in NAME)` (for messages and the manifest).
    pub fn path(&self) -> PathBuf {
        match self {
            Source::File(p) => p.clone(),
            Source::BuiltIn(name, _) => PathBuf::from(format!("(built-in {name})")),
        }
    }

    /// The bench it holds, `bus` (`--bus`) put in place of its interfaces.
    pub fn bench(&self, bus: Option<&str>) -> Result<BenchConfig, InputError> {
        let (text, path) = self.text()?;
        parse_bench(&text, &path, bus)
    }

    /// The plant it holds, for a loop at `period_s`.
    pub fn plant(&self, period_s: f64) -> Result<vcan_sim::PlantParams, InputError> {
        let (text, path) = self.text()?;
        Ok(vcan_sim::PlantParams::parse(&text, &path, period_s)?)
    }
}

/// The bench from its text, `bus` put in place of its interfaces.
pub fn parse_bench(text: &str, path: &Path, bus: Option<&str>) -> Result<BenchConfig, InputError> {
    Ok(BenchConfig::parse_edited(text, path, |raw| {
        if let Some(b) = bus {
            raw.bus.interfaces = b.split(',').map(str::to_string).collect();
        }
    })?)
}

/// What a campaign is asked to play: the profile, where its bench and plant come from, and
/// the command line's choices.
#[derive(Debug, Clone)]
pub struct Request {
    pub profile: PathBuf,
    pub bench: Source,
    pub plant: Source,
    pub bus: Option<String>,
    pub shard: Option<Shard>,
    /// `--seed`: the seed of every run instead of the profile's (each repetition adds one).
    pub seed: Option<u64>,
    /// `--lockstep` / `--realtime` (none: lock-step on the emulator, real time on SocketCAN).
    pub lockstep: Option<bool>,
}

/// The texts of a campaign's inputs as read (each with the name it was read under).
#[derive(Debug, Clone)]
pub struct Texts {
    pub bench: (String, PathBuf),
    pub plant: (String, PathBuf),
    pub profile: String,
}

/// Everything validated before anything moves.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub cfg: BenchConfig,
    pub plan: RunPlan,
    pub plant: vcan_sim::PlantParams,
    /// SHA-256 of the bench, profile and plant texts.
    pub hash: String,
    pub lockstep: bool,
    pub texts: Texts,
}

/// How far above the supply limit a run's supply must sit, in σ of the pressure noise: at
/// the limit itself the noise trips it in the first cycles (p_s × 0.7 = 7.0 MPa did).
const SUPPLY_NOISE_SIGMAS: f64 = 6.0;

/// Every run's plant (the configured one times the run's factors) validated for the loop
/// period, as the plant file itself is: a factor must not make it one the emulator cannot
/// integrate (the step count depends on the mass, friction and coupling), nor put the supply
/// below the supply limit (the run could only stop the campaign at rest).
fn check_plant_factors(
    plan: &RunPlan,
    plant: &vcan_sim::PlantParams,
    plant_file: &Path,
    profile: &Path,
    period_s: f64,
) -> Result<(), InputError> {
    // the configured plant itself, where a run plays it as it is
    if let Some(spec) = plan
        .runs
        .iter()
        .find(|s| s.plant_factors().next().is_none())
        && let Some(errors) = unplayable(plan, plant)
    {
        return Err(InputError::PlantForLimits {
            profile: profile.into(),
            run: spec.name.clone(),
            plant: plant_file.display().to_string(),
            errors,
        });
    }
    for spec in plan
        .runs
        .iter()
        .filter(|s| s.plant_factors().next().is_some())
    {
        let mut scaled = *plant;
        let applied = spec
            .plant_factors()
            .try_for_each(|(k, f)| scaled.scale(k, f));
        let errors = match applied.map(|()| scaled) {
            Err(e) => e.to_string(),
            Ok(p) => match unplayable(plan, &p) {
                Some(e) => e,
                None => match p.validate_for_period(period_s) {
                    Ok(()) => continue,
                    Err(e) => e
                        .iter()
                        .map(|f| format!("{}: {}", f.path, f.message))
                        .collect::<Vec<_>>()
                        .join("; "),
                },
            },
        };
        return Err(InputError::PlantFactors {
            profile: profile.into(),
            run: spec.name.clone(),
            plant: plant_file.display().to_string(),
            errors,
        });
    }
    Ok(())
}

/// Why plant `p` cannot play a run on the campaign's limits, if it cannot: a supply within
/// the pressure noise of the supply limit trips it at rest. (A load cell noisier than the
/// oscillation limit allows is not refused: a detector test sets that limit below the noise
/// on purpose; such runs are flagged `oscillating`, docs/status.md.)
fn unplayable(plan: &RunPlan, p: &vcan_sim::PlantParams) -> Option<String> {
    let supply_min_pa = plan.limits.supply_pressure_min_pa.bound;
    let (p_s, sigma_p) = (p.fluid.p_s_pa, p.sensors.pressure_sigma_pa);
    (p_s - SUPPLY_NOISE_SIGMAS * sigma_p < supply_min_pa).then(|| {
        format!(
            "a supply of {p_s:.0} Pa, less than {SUPPLY_NOISE_SIGMAS} sigma of the pressure sensor's noise ({sigma_p:.0} Pa) above the supply limit supply_pressure_min_pa = {supply_min_pa:.0} Pa: its noise alone would trip that limit at rest"
        )
    })
}

/// The bench, plant and profile validated, every file's errors said at once: the plant and
/// the profile are checked against the bench, so a bench that is wrong leaves the plant
/// and the profile checked for their types only (their ranges depend on the bench).
fn validate_all(
    texts: &Texts,
    r: &Request,
) -> Result<(BenchConfig, vcan_sim::PlantParams, RunPlan), InputError> {
    let cfg = match parse_bench(&texts.bench.0, &texts.bench.1, r.bus.as_deref()) {
        Ok(cfg) => cfg,
        Err(InputError::Invalid(mut e)) => {
            // the plant's range check needs the bench's period: its types only
            let (plant_text, plant_path) = &texts.plant;
            let plant = bench_config::located::from_toml_lenient_with::<vcan_sim::PlantParams>(
                plant_path,
                plant_text,
                Some(vcan_sim::params::DEFAULT_PLANT_TOML),
            );
            e.0.extend(plant.errors);
            e.0.extend(profile::type_errors(&texts.profile, &r.profile));
            return Err(InputError::Invalid(e));
        }
        Err(other) => return Err(other),
    };
    let plant = vcan_sim::PlantParams::parse(&texts.plant.0, &texts.plant.1, cfg.period_s());
    let plan = profile::parse(&texts.profile, &r.profile, &cfg);
    match (plant, plan) {
        (Ok(plant), Ok(plan)) => Ok((cfg, plant, plan)),
        (plant, plan) => {
            let mut all = plant.err().map(|e| e.0).unwrap_or_default();
            all.extend(plan.err().map(|e| e.0).unwrap_or_default());
            Err(InputError::Invalid(ConfigErrors(all)))
        }
    }
}

/// Reads, validates and hashes a campaign's inputs; builds every mode's controller once.
pub fn prepare(r: &Request) -> Result<Prepared, InputError> {
    let texts = Texts {
        bench: r.bench.text()?,
        plant: r.plant.text()?,
        profile: bench_config::located::read_text(&r.profile)?,
    };
    let (cfg, plant, plan) = validate_all(&texts, r)?;
    let plan = match r.seed {
        Some(seed) => plan.with_seed(seed),
        None => plan,
    };
    let plan = match r.shard {
        Some(s) => plan.shard(s, &cfg)?,
        None => plan,
    };
    check_plant_factors(&plan, &plant, &texts.plant.1, &r.profile, cfg.period_s())?;
    let mut modes: Vec<Mode> = plan.runs.iter().map(|r| r.mode).collect();
    modes.dedup();
    for m in modes {
        Controller::new(&cfg.control(), m).map_err(|source| InputError::Controller {
            bench: r.bench.path(),
            source,
        })?;
    }
    let mut h = Sha256::new();
    h.update(&texts.bench.0);
    h.update(&texts.profile);
    h.update(&texts.plant.0);
    // a CSV trajectory is an input too: its values as validated, once per file (profiles
    // without one hash as before)
    let mut seen: Vec<&str> = Vec::new();
    for r in &plan.runs {
        if let (crate::plan::disturbance::Disturbance::Csv { file }, Trajectory::Table { t_s, x_m }) =
            (&r.disturbance, r.trajectory.as_ref())
            && !seen.contains(&file.as_str())
        {
            seen.push(file);
            h.update(file.as_bytes());
            for v in t_s.iter().chain(x_m) {
                h.update(v.to_bits().to_le_bytes());
            }
        }
    }
    let hash = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    let lockstep = r.lockstep.unwrap_or(cfg.is_sim());
    Ok(Prepared {
        cfg,
        plan,
        plant,
        hash,
        lockstep,
        texts,
    })
}
