//! hivc-bench: the HIL bench controller's command line. Exit codes: 0 completed, 1 aborted
//! (the reason is printed and in `manifest.json`), 2 bad input (nothing moved, no folder).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use bench_config::BenchConfig;
use clap::{Parser, Subcommand};
use hivc_bench::campaign::play::{self as campaign, Files, Options};
use hivc_bench::campaign::{safety, signals};
use hivc_bench::output::outdir::{self, OutDir, Reuse};
use hivc_bench::output::runlog::CsvOptions;
use hivc_bench::output::summary::SummaryEntry;
use hivc_bench::output::table;
use hivc_bench::output::terminal::{say, say_err};
use hivc_bench::plan::budget::{CSV_ROW_BYTES, human_bytes};
use hivc_bench::plan::profile;
use hivc_bench::rig::loopbench;
use hivc_bench::rig::margin::MarginError;
use hivc_bench::rt::control::{Controller, Mode};
use hivc_bench::rt::cycle::Flags;
use hivc_bench::tui;
use sha2::{Digest, Sha256};

#[derive(Parser)]
#[command(
    name = "hivc-bench",
    version,
    about = "HIL test-bench controller for servo-hydraulic actuators"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// The bench, the plant of the in-process emulator and the bus, for the commands that talk
/// to the bench outside a campaign (`margin`, `devices`).
#[derive(clap::Args, Clone)]
struct RigArgs {
    /// The bench configuration (default: bench-profiles/bench.toml if there, else the
    /// shipped one built in).
    #[arg(long)]
    bench: Option<PathBuf>,
    /// The plant of the in-process emulator (default: bench-profiles/plant.toml if there,
    /// else the shipped one).
    #[arg(long)]
    plant: Option<PathBuf>,
    /// `sim`, or SocketCAN interfaces `IFACE[,IFACE2]` (overrides [bus] interfaces).
    #[arg(long)]
    bus: Option<String>,
}

/// What `run`, `tui` and `check` share.
#[derive(clap::Args, Clone)]
struct RunArgs {
    profile: PathBuf,
    /// The bench configuration (default: bench.toml next to the profile, else the shipped
    /// one built in).
    #[arg(long)]
    bench: Option<PathBuf>,
    /// `sim`, or SocketCAN interfaces `IFACE[,IFACE2]` (overrides [bus] interfaces).
    #[arg(long)]
    bus: Option<String>,
    /// The output folder (default `runs/<profile>-<UTC time>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// When --out already holds a campaign, write into a new subfolder of it.
    #[arg(long)]
    new_subfolder: bool,
    #[arg(long)]
    seed: Option<u64>,
    /// Lock-step runs played at once on the in-process emulator (default: the number of
    /// cores; real-time campaigns and the TUI play one run at a time).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    jobs: Option<u32>,
    /// The CSV rows: `full`, `every:N` (every N-th cycle, the last one and every row with a
    /// limit outside its bound) or `none`; the summary's metrics are exact in every case.
    #[arg(long, default_value = "full")]
    csv: hivc_bench::output::runlog::CsvRows,
    /// Write the CSVs gzip-compressed (`.csv.gz`).
    #[arg(long)]
    gzip: bool,
    /// Run only shard I of N of the campaign (every N-th condition, with all its modes);
    /// `hivc-bench merge` joins the shards' folders.
    #[arg(long)]
    shard: Option<profile::Shard>,
    /// Plant parameters of the in-process emulator (default: plant.toml next to the
    /// profile, else the shipped one built in).
    #[arg(long)]
    plant: Option<PathBuf>,
    /// Lock-step (the default on the in-process emulator).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Wall-clock pacing (the default on SocketCAN).
    #[arg(long)]
    realtime: bool,
    /// A note for the manifest (what this campaign is for, the rig's state).
    #[arg(long, value_parser = parse_note)]
    note: Option<String>,
}

/// A note is one paragraph of printable text, at most 2000 characters.
fn parse_note(s: &str) -> Result<String, String> {
    if s.chars().count() > 2000 {
        return Err("at most 2000 characters".into());
    }
    if s.chars().any(|c| c.is_control() && c != '\n' && c != '\t') {
        return Err("no control characters".into());
    }
    Ok(s.to_string())
}

#[derive(Subcommand)]
enum Cmd {
    /// Play a profile on the bench (or the in-process emulator).
    Run {
        #[command(flatten)]
        common: RunArgs,
        /// Print summary.json on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Play a profile with the operator's screen (same loop, logs and outputs as `run`;
    /// real-time pacing unless --lockstep).
    Tui {
        #[command(flatten)]
        common: RunArgs,
    },
    /// Validate everything `run` would use, without moving anything: file:line:col errors,
    /// the planned bench time, cycles and CSV size against the free disk.
    Check {
        #[command(flatten)]
        common: RunArgs,
    },
    /// The real-time loop on the in-process emulator: lateness and compute time per trial;
    /// with --cyclictest, cyclictest at the same priority in alternating trials, and the
    /// median ratio of the p99 latenesses.
    Loopbench {
        /// Seconds per trial.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Trials (each: cyclictest, then the loop).
        #[arg(long, default_value_t = 5)]
        trials: usize,
        /// Default: bench-profiles/bench.toml if there, else the shipped one built in.
        #[arg(long)]
        bench: Option<PathBuf>,
        #[arg(long)]
        cyclictest: bool,
        #[arg(long, default_value = "runs/loopbench")]
        out: PathBuf,
    },
    /// The force loop's stability margin on this bench: a stepped-gain test (the PID times a
    /// rising factor, a 1 mm disturbance step each) for the gain margin, a loop-gain sweep
    /// (a sine injected into the valve command) for the gain and phase margin, and the Gcf3
    /// gain bound they allow.
    Margin {
        #[command(flatten)]
        rig: RigArgs,
        #[arg(long, default_value = "runs/margin")]
        out: PathBuf,
        /// The factor's increment.
        #[arg(long, default_value_t = 0.05)]
        step: f64,
        /// The largest factor tried.
        #[arg(long, default_value_t = 4.0)]
        max: f64,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Join the folders of a campaign's shards (`run --shard I/N`) into one campaign
    /// folder: CSVs, one summary and one manifest in profile order, the tables.
    Merge {
        /// The merged campaign's folder (new).
        #[arg(long)]
        out: PathBuf,
        /// The shards' folders, all N of them.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
    },
    /// Prints the configuration reference (every field of a profile, bench.toml and
    /// plant.toml: type, unit, default, range, meaning), made from the code; docs/reference.md
    /// is its output.
    Schema,
    /// Writes a campaign folder's report again from its files: report.md, a self-contained
    /// report.html and the figures in plots/ (SVG and PNG).
    Report {
        /// The campaign's folder (a `run` or `merge` out folder).
        dir: PathBuf,
    },
    /// Compares two campaign folders cell by cell (same condition and mode) into a new
    /// folder: compare.md, compare.html and a figure.
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// The comparison's folder (new or empty).
        #[arg(long)]
        out: PathBuf,
    },
    /// Every configured CANopen node over SDO: device type and profile, identity (vendor,
    /// product, revision, serial), name, heartbeat, TPDO1 mapping and NMT state.
    Devices {
        #[command(flatten)]
        rig: RigArgs,
        /// How long each SDO answer may take.
        #[arg(long, default_value_t = 100)]
        sdo_timeout_ms: u64,
    },
    /// Zeroes the load cell: boots the bench, averages the force at rest (valves disabled)
    /// and, with --write, keeps the offset in the bench file's [tare].
    Tare {
        #[command(flatten)]
        rig: RigArgs,
        /// Force samples to average (one per SYNC).
        #[arg(long, default_value_t = 1000)]
        samples: usize,
        /// The load cell's sign: -1 for a cell mounted the other way round.
        #[arg(long, allow_negative_numbers = true)]
        sign: Option<f64>,
        /// Write the offset (and sign) into the bench file.
        #[arg(long)]
        write: bool,
    },
    /// The CAN map (DBC) for the configured node IDs, for candump + cantools on a real bench.
    Dbc {
        /// Default: bench-profiles/bench.toml if there, else the shipped one built in.
        #[arg(long)]
        bench: Option<PathBuf>,
        /// Write it to this new file instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Bus load of the configured CAN map.
    Busload {
        /// Default: bench-profiles/bench.toml if there, else the shipped one built in.
        #[arg(long)]
        bench: Option<PathBuf>,
        #[arg(long)]
        bus: Option<String>,
    },
}

/// Why the command did not complete.
#[derive(Debug, thiserror::Error)]
enum Failure {
    /// Bad input: nothing moved.
    #[error("{0}")]
    Input(String),
    /// The campaign ran and was aborted.
    #[error("{0}")]
    Aborted(String),
}

impl Failure {
    fn code(&self) -> ExitCode {
        match self {
            Failure::Input(_) => ExitCode::from(2),
            Failure::Aborted(_) => ExitCode::from(1),
        }
    }
}

fn input<E: std::fmt::Display>(e: E) -> Failure {
    Failure::Input(e.to_string())
}

/// Everything validated before anything moves.
struct Prepared {
    cfg: BenchConfig,
    plan: profile::RunPlan,
    plant: vcan_sim::PlantParams,
    hash: String,
    lockstep: bool,
    texts: Texts,
}

/// The texts of a campaign's inputs as read (each with the name it was read under).
struct Texts {
    bench: (String, PathBuf),
    plant: (String, PathBuf),
    profile: String,
}

impl RunArgs {
    fn csv_options(&self) -> CsvOptions {
        CsvOptions {
            rows: self.csv,
            gzip: self.gzip,
        }
    }
}

/// One job per core.
fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Where a configuration comes from: a file, or the shipped one built into the binary.
#[derive(Debug, Clone)]
enum Source {
    File(PathBuf),
    BuiltIn(&'static str, &'static str),
}

impl Source {
    /// The shipped files' names and texts.
    const BENCH: (&str, &str) = ("bench.toml", bench_config::DEFAULT_BENCH_TOML);
    const PLANT: (&str, &str) = ("plant.toml", vcan_sim::params::DEFAULT_PLANT_TOML);

    /// `explicit`, else the shipped file's name (`name`) in `dir` if it is there, else the
    /// shipped `text` built in.
    fn find(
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

    /// The text, and the name errors give it.
    fn text(&self) -> Result<(String, PathBuf), Failure> {
        match self {
            Source::File(p) => bench_config::located::read_text(p)
                .map(|t| (t, p.clone()))
                .map_err(input),
            Source::BuiltIn(_, text) => Ok((text.to_string(), self.path())),
        }
    }

    /// The file, or `(built-in NAME)` (for messages and the manifest).
    fn path(&self) -> PathBuf {
        match self {
            Source::File(p) => p.clone(),
            Source::BuiltIn(name, _) => PathBuf::from(format!("(built-in {name})")),
        }
    }
}

/// The rig commands' bench: `--bench`, else bench-profiles/bench.toml, else built in.
fn rig_bench(explicit: &Option<PathBuf>) -> Source {
    Source::find(explicit, Path::new("bench-profiles"), Source::BENCH)
}

/// The rig commands' plant: `--plant`, else bench-profiles/plant.toml, else built in.
fn rig_plant(explicit: &Option<PathBuf>) -> Source {
    Source::find(explicit, Path::new("bench-profiles"), Source::PLANT)
}

fn load_plant(src: &Source, period_s: f64) -> Result<vcan_sim::PlantParams, Failure> {
    let (text, path) = src.text()?;
    parse_plant(&text, &path, period_s)
}

fn parse_plant(text: &str, path: &Path, period_s: f64) -> Result<vcan_sim::PlantParams, Failure> {
    vcan_sim::PlantParams::parse(text, path, period_s).map_err(input)
}

fn load_bench(src: &Source, bus: Option<&str>) -> Result<BenchConfig, Failure> {
    let (text, path) = src.text()?;
    parse_bench(&text, &path, bus)
}

/// The bench from its text, `--bus` put in place of its interfaces.
fn parse_bench(text: &str, path: &Path, bus: Option<&str>) -> Result<BenchConfig, Failure> {
    BenchConfig::parse_edited(text, path, |raw| {
        if let Some(b) = bus {
            raw.bus.interfaces = b.split(',').map(str::to_string).collect();
        }
    })
    .map_err(input)
}

impl RunArgs {
    fn profile_dir(&self) -> &Path {
        self.profile.parent().unwrap_or(Path::new("."))
    }

    /// `--bench`, else bench.toml next to the profile, else the shipped one.
    fn bench_source(&self) -> Source {
        Source::find(&self.bench, self.profile_dir(), Source::BENCH)
    }

    /// `--plant`, else plant.toml next to the profile, else the shipped one.
    fn plant_source(&self) -> Source {
        Source::find(&self.plant, self.profile_dir(), Source::PLANT)
    }
}

fn prepare(a: &RunArgs) -> Result<Prepared, Failure> {
    // each input is read once: what is validated is what is hashed and kept in `inputs/`
    let texts = Texts {
        bench: a.bench_source().text()?,
        plant: a.plant_source().text()?,
        profile: bench_config::located::read_text(&a.profile).map_err(input)?,
    };
    let cfg = parse_bench(&texts.bench.0, &texts.bench.1, a.bus.as_deref())?;
    let plant = parse_plant(&texts.plant.0, &texts.plant.1, cfg.period_s())?;
    let plan = profile::parse(&texts.profile, &a.profile, &cfg).map_err(input)?;
    let plan = match a.shard {
        Some(s) => plan.shard(s, &cfg),
        None => plan,
    };
    let mut modes: Vec<Mode> = plan.runs.iter().map(|r| r.mode).collect();
    modes.dedup();
    for m in modes {
        Controller::new(&cfg.control(), m)
            .map_err(|e| Failure::Input(format!("{}: {e}", a.bench_source().path().display())))?;
    }
    let mut h = Sha256::new();
    h.update(&texts.bench.0);
    h.update(&texts.profile);
    h.update(&texts.plant.0);
    let hash = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    let lockstep = a.lockstep || (!a.realtime && cfg.is_sim());
    Ok(Prepared {
        cfg,
        plan,
        plant,
        hash,
        lockstep,
        texts,
    })
}

/// Every configured node answers and is the device its EDS describes (unless the bench
/// turns the check off): a wrong or missing device is bad input, before any folder exists.
fn verify_devices(cfg: &BenchConfig, plant: vcan_sim::PlantParams) -> Result<(), Failure> {
    if !cfg.devices().check_identity {
        return Ok(());
    }
    let mut buses = hivc_bench::buses::open::open_buses(cfg, plant).map_err(input)?;
    hivc_bench::buses::devices::verify(cfg, buses.as_mut()).map_err(input)
}

/// A bus that cannot be opened is bad input, found before any folder exists.
fn preflight_bus(cfg: &BenchConfig) -> Result<(), Failure> {
    if cfg.is_sim() {
        return Ok(());
    }
    for iface in &cfg.bus().interfaces {
        drivers::socketcan_bus::SocketCanBus::open(
            iface,
            cfg.bus().fd,
            &drivers::socketcan_bus::RxFilter::Ids(vec![]),
        )
        .map_err(|e| Failure::Input(format!("cannot open CAN interface `{iface}`: {e}")))?;
    }
    Ok(())
}

fn out_path(a: &RunArgs, plan: &profile::RunPlan) -> PathBuf {
    a.out.clone().unwrap_or_else(|| {
        let shard = plan.shard.map_or(String::new(), |s| {
            format!("-shard-{}-of-{}", s.index, s.count)
        });
        let base = format!(
            "runs/{}-{}{shard}",
            plan.name,
            hivc_bench::output::stamp::utc_now().replace(':', "")
        );
        (1..)
            .map(|n| {
                if n == 1 {
                    PathBuf::from(&base)
                } else {
                    PathBuf::from(format!("{base}-{n}"))
                }
            })
            .find(|p| !p.exists())
            .unwrap_or_else(|| PathBuf::from(base))
    })
}

/// The campaign's CSVs must fit the free disk (with a quarter to spare).
fn check_disk(
    out: &Path,
    plan: &profile::RunPlan,
    csv: CsvOptions,
) -> Result<Option<u64>, Failure> {
    let free = outdir::free_bytes(out);
    let need = csv
        .planned_bytes(plan.budget.cycles.saturating_mul(CSV_ROW_BYTES))
        .saturating_mul(5)
        / 4;
    if let Some(f) = free
        && need > f
    {
        return Err(Failure::Input(format!(
            "the campaign's CSVs need about {}, but {} has only {} free",
            human_bytes(need),
            out.display(),
            human_bytes(f)
        )));
    }
    Ok(free)
}

fn check(a: &RunArgs) -> Result<(), Failure> {
    let p = prepare(a)?;
    // the devices are not asked (nothing moves, no bus traffic), but their EDS files must read
    for d in drivers::nodes::Device::ALL {
        hivc_bench::buses::devices::description(&p.cfg, d).map_err(input)?;
    }
    for w in p.cfg.warnings() {
        say_err(&format!("warning: {w}"));
    }
    let out = out_path(a, &p.plan);
    if std::fs::symlink_metadata(out.join("manifest.json")).is_ok() && !a.new_subfolder {
        return Err(Failure::Input(
            outdir::OutError::HoldsCampaign {
                state: outdir::describe_manifest(&out.join("manifest.json")),
                path: out,
            }
            .to_string(),
        ));
    }
    let free = check_disk(&out, &p.plan, a.csv_options())?;
    let csv = a.csv_options();
    let written = if csv == CsvOptions::default() {
        String::new()
    } else {
        let b = csv.planned_bytes(p.plan.budget.csv_bytes);
        format!(
            " (written with --csv {}{}: at most {})",
            csv.rows,
            if csv.gzip { " --gzip" } else { "" },
            human_bytes(b)
        )
    };
    say(&format!(
        "{}: ok ({}, {}): {}{written}; {} free for {}\n",
        a.profile.display(),
        p.plan.name,
        if p.lockstep { "lock-step" } else { "real time" },
        p.plan.budget.describe(p.cfg.loop_().rate_hz),
        free.map_or("unknown".into(), human_bytes),
        out.display(),
    ));
    Ok(())
}

/// `run` and `tui` alike: everything validated, the bus opened once, the folder created and
/// locked, the signal handlers and the panic hook installed.
fn start(a: &RunArgs) -> Result<(Prepared, OutDir, Options), Failure> {
    let p = prepare(a)?;
    for w in p.cfg.warnings() {
        say_err(&format!("warning: {w}"));
    }
    preflight_bus(&p.cfg)?;
    verify_devices(&p.cfg, p.plant)?;
    let out = out_path(a, &p.plan);
    let reuse = if a.new_subfolder {
        Reuse::NewSubfolder
    } else {
        Reuse::Refuse
    };
    let dir = OutDir::open(&out, reuse).map_err(input)?;
    if let Err(e) = check_disk(dir.path(), &p.plan, a.csv_options()) {
        dir.abandon();
        return Err(e);
    }
    let inputs = match keep_inputs(a, &p, dir.path()) {
        Ok(i) => i,
        Err(e) => {
            if !matches!(&e, Failure::Input(m) if m.contains("already exists")) {
                let _ = std::fs::remove_dir_all(dir.path().join("inputs"));
            }
            dir.abandon();
            return Err(e);
        }
    };
    let flags = Arc::new(Flags::default());
    signals::install(&flags.signal)
        .map_err(|e| Failure::Input(format!("cannot install signal handlers: {e}")))?;
    safety::install_panic_hook(&p.cfg);
    let opts = Options {
        lockstep: p.lockstep,
        seed: a.seed,
        plant: p.plant,
        config_hash: p.hash.clone(),
        files: Files {
            profile: a.profile.clone(),
            bench: a.bench_source().path(),
            plant: a.plant_source().path(),
            inputs,
            note: a.note.clone(),
        },
        screen: None,
        flags,
        jobs: a.jobs.map_or_else(default_jobs, |j| j as usize),
        csv: a.csv_options(),
    };
    Ok((p, dir, opts))
}

/// Copies the profile, bench, plant and every CSV trajectory into `inputs/` of the out
/// folder, so that a campaign can be read (and run again) without the files it came from.
fn keep_inputs(
    a: &RunArgs,
    p: &Prepared,
    out: &Path,
) -> Result<Vec<hivc_bench::output::manifest::InputCopy>, Failure> {
    let plan = &p.plan;
    use hivc_bench::output::manifest::InputCopy;
    let dir = out.join("inputs");
    if std::fs::symlink_metadata(&dir).is_ok() {
        return Err(Failure::Input(format!(
            "{} already exists (a campaign that never started, or files of yours): move it away or choose another --out",
            dir.display()
        )));
    }
    std::fs::create_dir_all(dir.join("trajectories"))
        .map_err(|e| Failure::Input(format!("cannot create {}: {e}", dir.display())))?;
    let t = &p.texts;
    let mut files: Vec<(&'static str, PathBuf, Vec<u8>, PathBuf)> = vec![
        (
            "profile",
            a.profile.clone(),
            t.profile.clone().into_bytes(),
            PathBuf::from("inputs/profile.toml"),
        ),
        (
            "bench",
            t.bench.1.clone(),
            t.bench.0.clone().into_bytes(),
            "inputs/bench.toml".into(),
        ),
        (
            "plant",
            t.plant.1.clone(),
            t.plant.0.clone().into_bytes(),
            "inputs/plant.toml".into(),
        ),
    ];
    let mut seen = std::collections::BTreeSet::new();
    for r in &plan.runs {
        if let hivc_bench::plan::disturbance::Disturbance::Csv { file } = &r.disturbance {
            let src = hivc_bench::plan::disturbance::resolve(a.profile_dir(), file);
            if seen.insert(src.clone()) {
                let bytes = std::fs::read(&src).unwrap_or_default();
                let copy = PathBuf::from(format!(
                    "inputs/trajectories/{}-{}",
                    seen.len(),
                    src.file_name()
                        .map_or("x.csv".into(), |n| n.to_string_lossy())
                ));
                files.push(("trajectory", src, bytes, copy));
            }
        }
    }
    let mut kept = Vec::new();
    for (role, source, bytes, copy) in files {
        let mut f = outdir::create_new(&out.join(&copy)).map_err(|e| {
            Failure::Input(format!("cannot write {}: {e}", out.join(&copy).display()))
        })?;
        std::io::Write::write_all(&mut f, &bytes).map_err(|e| {
            Failure::Input(format!("cannot write {}: {e}", out.join(&copy).display()))
        })?;
        let sha256 = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        kept.push(InputCopy {
            role,
            source,
            copy,
            sha256,
        });
    }
    Ok(kept)
}

fn run(a: &RunArgs, json: bool) -> Result<(), Failure> {
    let (p, mut dir, opts) = start(a)?;
    let total = p.plan.runs.len();
    let mut clock = hivc_bench::campaign::progress::CampaignClock::new(&p.plan);
    let started = std::time::Instant::now();
    let bar =
        (!json && std::io::stdout().is_terminal() && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} runs  {prefix}\n{msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b.set_prefix(clock.describe(0.0));
            b.enable_steady_tick(std::time::Duration::from_millis(500));
            b
        });
    let mut progress = |i: usize, e: &SummaryEntry| {
        let line = progress_line(i, total, e);
        if let Some(k) = p.plan.runs.iter().position(|r| r.index == e.index) {
            clock.finished(k);
        }
        let when = clock.describe(started.elapsed().as_secs_f64());
        match &bar {
            Some(b) => {
                b.set_message(line);
                b.set_prefix(when);
                b.inc(1);
            }
            None if !json => say_err(&format!("{line}  | {when}")),
            None => {}
        }
    };
    let o =
        campaign::run_campaign(&p.plan, &p.cfg, &opts, &mut dir, &mut progress).map_err(|e| {
            Failure::Aborted(format!(
                "cannot write the manifest in {}: {e}",
                dir.path().display()
            ))
        })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    report_after(dir.path());
    if json {
        let text = serde_json::to_string_pretty(
            &serde_json::json!({ "profile": p.plan.name, "runs": o.entries }),
        )
        .unwrap_or_default();
        say(&(text + "\n"));
    } else {
        let rows = table::rows(&o.entries);
        say(&table::results_table(&rows));
        say(&table::variation_table(&rows));
        say(&format!("outputs: {}\n", dir.path().display()));
    }
    if let Some(e) = &o.manifest_error {
        say_err(&format!("error: the manifest could not be written: {e}"));
    }
    match &o.reason {
        None => Ok(()),
        Some(r) => Err(Failure::Aborted(format!("aborted: {r}"))),
    }
}

fn devices(rig: &RigArgs, timeout_ms: u64) -> Result<(), Failure> {
    let (bench, plant, bus) = (
        rig_bench(&rig.bench),
        rig_plant(&rig.plant),
        rig.bus.as_deref(),
    );
    if !(1..=60_000).contains(&timeout_ms) {
        return Err(Failure::Input(format!(
            "--sdo-timeout-ms {timeout_ms}: need 1 to 60000"
        )));
    }
    let cfg = load_bench(&bench, bus)?;
    let plant = load_plant(&plant, cfg.period_s())?;
    if !cfg.is_sim() {
        for info in hivc_bench::buses::open::check_interfaces(&cfg).map_err(input)? {
            say(&format!("{info}\n"));
        }
    }
    let mut buses = hivc_bench::buses::open::open_buses(&cfg, plant).map_err(input)?;
    let reports = hivc_bench::buses::devices::scan(&cfg, buses.as_mut(), timeout_ms);
    say(&hivc_bench::buses::devices::describe(&reports));
    let missing = reports.iter().filter(|r| r.device_type.is_err()).count();
    if missing > 0 {
        return Err(Failure::Aborted(format!(
            "{missing} of {} configured nodes did not answer",
            reports.len()
        )));
    }
    Ok(())
}

/// `tare`: the zero error at rest; written into the bench file only with `write`.
fn tare(rig: &RigArgs, samples: usize, sign: Option<f64>, write: bool) -> Result<(), Failure> {
    use hivc_bench::rig::tare;
    if !(10..=1_000_000).contains(&samples) {
        return Err(Failure::Input(format!(
            "--samples {samples}: need 10 to 1000000"
        )));
    }
    if sign.is_some_and(|s| s != 1.0 && s != -1.0) {
        return Err(Failure::Input("--sign: 1 or -1".into()));
    }
    let bench = rig_bench(&rig.bench);
    let cfg = load_bench(&bench, rig.bus.as_deref())?;
    let plant = load_plant(&rig_plant(&rig.plant), cfg.period_s())?;
    let mut buses = hivc_bench::buses::open::open_buses(&cfg, plant).map_err(input)?;
    let t = tare::measure(&cfg, buses.as_mut(), samples)
        .map_err(|e| Failure::Aborted(e.to_string()))?;
    let sign = sign.unwrap_or(cfg.tare().force_sign);
    say(&format!(
        "load cell at rest: {:.2} N mean, {:.2} N standard deviation over {} samples (configured offset {:.2} N, sign {})\n",
        t.mean_n,
        t.std_n,
        t.samples,
        cfg.tare().force_offset_n,
        cfg.tare().force_sign
    ));
    if write {
        let Source::File(file) = &bench else {
            return Err(Failure::Input(
                "--write: the bench is the built-in one; give the file to write with --bench"
                    .into(),
            ));
        };
        tare::write(file, t.mean_n, sign).map_err(|e| Failure::Aborted(e.to_string()))?;
        say(&format!(
            "written to {}: [tare] force_offset_n = {:.2}, force_sign = {sign}\n",
            file.display(),
            t.mean_n
        ));
    } else {
        say(&format!(
            "not written (use --write); the bench file would get:\n[tare]\nforce_offset_n = {:.2}\nforce_sign = {sign}\n",
            t.mean_n
        ));
    }
    Ok(())
}

/// The CAN map for the configured node IDs, on stdout or into a new file.
fn dbc(bench: &Source, out: Option<&Path>) -> Result<(), Failure> {
    let cfg = load_bench(bench, None)?;
    let text = drivers::nodes::dbc_with_layouts(&cfg.nodes(), &cfg.tpdo_layouts());
    match out {
        None => {
            say(&text);
            Ok(())
        }
        Some(p) => outdir::create_new(p)
            .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()))
            .map_err(|e| Failure::Input(format!("cannot write {}: {e}", p.display()))),
    }
}

fn merge(out: &Path, dirs: &[PathBuf]) -> Result<(), Failure> {
    let runs = hivc_bench::output::merge::merge(dirs, out).map_err(input)?;
    let rows: Vec<table::Row> = runs
        .into_iter()
        .filter_map(|r| serde_json::from_value(r).ok())
        .collect();
    say(&table::results_table(&rows));
    say(&table::variation_table(&rows));
    say(&format!(
        "merged {} shards into {}\n",
        dirs.len(),
        out.display()
    ));
    report_after(out);
    Ok(())
}

/// The configuration reference on stdout.
fn schema() -> Result<(), Failure> {
    say(&hivc_bench::plan::reference::reference());
    Ok(())
}

/// `report DIR` (again from the folder's files) or `compare A B --out DIR`.
fn report(dir: &Path, compare: Option<(&Path, &Path)>) -> Result<(), Failure> {
    use hivc_bench::report;
    let w = match compare {
        None => report::make::write(dir),
        Some((a, b)) => report::compare::write(a, b, dir),
    }
    .map_err(input)?;
    say(&format!(
        "{} and {}\n",
        w.markdown.display(),
        w.html.display()
    ));
    Ok(())
}

/// The report of a campaign that has ended; a report that cannot be made is a warning (the
/// campaign's own files are complete without it, and `report DIR` can try again).
fn report_after(dir: &Path) {
    if let Err(e) = hivc_bench::report::make::write(dir) {
        say_err(&format!(
            "warning: no report: {e} (try again with `hivc-bench report {}`)",
            dir.display()
        ));
    }
}

fn margin(rig: &RigArgs, out: &Path, (step, max): (f64, f64), json: bool) -> Result<(), Failure> {
    let (bench_src, plant_src, bus) = (
        rig_bench(&rig.bench),
        rig_plant(&rig.plant),
        rig.bus.as_deref(),
    );
    if !(step.is_finite() && step >= 0.01 && max.is_finite() && (1.0..=20.0).contains(&max)) {
        return Err(Failure::Input(format!(
            "--step {step} and --max {max}: need a step of at least 0.01 and a max in 1..20"
        )));
    }
    let cfg = load_bench(&bench_src, bus)?;
    preflight_bus(&cfg)?;
    let (text, bench_path) = bench_src.text()?;
    let bench = bench_path.as_path();
    let plant_params = load_plant(&plant_src, cfg.period_s())?;
    let flags = Arc::new(Flags::default());
    signals::install(&flags.signal)
        .map_err(|e| Failure::Input(format!("cannot install signal handlers: {e}")))?;
    safety::install_panic_hook(&cfg);
    let opts = Options {
        lockstep: cfg.is_sim(),
        seed: None,
        plant: plant_params,
        config_hash: String::new(),
        files: Files {
            profile: out.join("margin.toml"),
            bench: bench.to_path_buf(),
            plant: plant_src.path(),
            ..Default::default()
        },
        screen: None,
        flags,
        jobs: 1,
        csv: Default::default(),
    };
    let rig = hivc_bench::rig::margin::Rig {
        bench_path: bench,
        bench_text: &text,
        bus,
        opts: &opts,
        out,
    };
    let m = hivc_bench::rig::margin::run(&rig, (step, max)).map_err(|e| match e {
        MarginError::Config(_) | MarginError::Out(_) => Failure::Input(e.to_string()),
        _ => Failure::Aborted(e.to_string()),
    })?;
    if json {
        say(&(serde_json::to_string_pretty(&m).unwrap_or_default() + "\n"));
    } else {
        say(&hivc_bench::rig::margin::describe(&m));
    }
    Ok(())
}

fn progress_line(i: usize, total: usize, e: &SummaryEntry) -> String {
    let f = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.1}"));
    format!(
        "[{:>3}/{total}] {:<40} {:<10} mean |e| {:>8} N  peak {:>8} N{}",
        i + 1,
        e.name,
        format!("{:?}", e.outcome).to_lowercase(),
        f(e.mean_abs_error_n),
        f(e.peak_abs_error_n),
        e.invalid
            .as_ref()
            .map(|i| format!("  INVALID: {i}"))
            .unwrap_or_default()
    )
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Check { common } => check(&common),
        Cmd::Run { common, json } => run(&common, json),
        Cmd::Tui { mut common } => {
            // the screen paces in real time unless asked for a fast replay
            common.realtime = !common.lockstep;
            start(&common).and_then(|(p, dir, opts)| {
                tui::app::run_tui(p.plan, p.cfg, opts, dir)
                    .map_err(Failure::Aborted)
                    .and_then(|o| match o {
                        Some(false) => Err(Failure::Aborted("aborted (see manifest.json)".into())),
                        _ => Ok(()),
                    })
            })
        }
        Cmd::Loopbench {
            seconds,
            trials,
            bench,
            cyclictest,
            out,
        } => load_bench(&rig_bench(&bench), None).and_then(|cfg| {
            loopbench::run(
                &cfg,
                seconds,
                trials,
                cyclictest,
                &out,
                vcan_sim::PlantParams::default(),
            )
            .map(|r| {
                say(&r);
            })
            .map_err(|e| Failure::Aborted(e.to_string()))
        }),
        Cmd::Margin {
            rig,
            out,
            step,
            max,
            json,
        } => margin(&rig, &out, (step, max), json),
        Cmd::Merge { out, dirs } => merge(&out, &dirs),
        Cmd::Schema => schema(),
        Cmd::Report { dir } => report(&dir, None),
        Cmd::Compare { a, b, out } => report(&out, Some((&a, &b))),
        Cmd::Dbc { bench, out } => dbc(&rig_bench(&bench), out.as_deref()),
        Cmd::Tare {
            rig,
            samples,
            sign,
            write,
        } => tare(&rig, samples, sign, write),
        Cmd::Devices {
            rig,
            sdo_timeout_ms,
        } => devices(&rig, sdo_timeout_ms),
        Cmd::Busload { bench, bus } => load_bench(&rig_bench(&bench), bus.as_deref()).map(|cfg| {
            for w in cfg.warnings() {
                say_err(&format!("warning: {w}"));
            }
            say(&table::busload_report(&cfg));
        }),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            for line in e.to_string().lines() {
                say_err(&if line.starts_with("aborted") {
                    line.to_string()
                } else {
                    format!("error: {line}")
                });
            }
            e.code()
        }
    }
}
