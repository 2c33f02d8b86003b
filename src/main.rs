//! hivc-bench: the HIL bench controller. `run` plays a profile, `check` validates one,
//! `busload` prints the CAN map's bus load.

use hivc_bench::*;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use sha2::{Digest, Sha256};

use config::BenchConfig;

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

/// What `run` and `tui` share.
#[derive(clap::Args)]
struct RunArgs {
    profile: PathBuf,
    #[arg(long, default_value = "bench-profiles/bench.toml")]
    bench: PathBuf,
    /// `sim`, or SocketCAN interfaces `IFACE[,IFACE2]`.
    #[arg(long)]
    bus: Option<String>,
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long)]
    seed: Option<u64>,
    /// Plant parameters of the in-process emulator.
    #[arg(long, default_value = "bench-profiles/plant.toml")]
    plant: PathBuf,
}

#[derive(Subcommand)]
enum Cmd {
    /// Play a profile on the bench (or the in-process emulator).
    Run {
        #[command(flatten)]
        common: RunArgs,
        #[arg(long, conflicts_with = "realtime")]
        lockstep: bool,
        #[arg(long)]
        realtime: bool,
        /// Print summary.json on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Play a profile with the operator's screen (same loop, logs and outputs as `run`).
    Tui {
        #[command(flatten)]
        common: RunArgs,
        /// Lock-step instead of wall-clock pacing (the screen then shows a fast replay).
        #[arg(long)]
        lockstep: bool,
    },
    /// Validate a profile and the bench configuration without moving anything.
    Check {
        profile: PathBuf,
        #[arg(long, default_value = "bench-profiles/bench.toml")]
        bench: PathBuf,
    },
    /// The real-time loop for N seconds on the in-process emulator: lateness and compute
    /// time; with --cyclictest, cyclictest's latency at the same priority beside it.
    Loopbench {
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long, default_value = "bench-profiles/bench.toml")]
        bench: PathBuf,
        #[arg(long)]
        cyclictest: bool,
        #[arg(long, default_value = "runs/loopbench")]
        out: PathBuf,
    },
    /// Bus load of the configured CAN map.
    Busload {
        #[arg(long, default_value = "bench-profiles/bench.toml")]
        bench: PathBuf,
    },
}

fn load_bench(path: &Path) -> Result<(BenchConfig, String), String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let cfg: BenchConfig = toml::from_str(&text).map_err(|e| {
        let (l, c) = profile::line_col(&text, e.span().map_or(0, |s| s.start));
        format!("{}:{l}:{c}: {}", path.display(), e.message().trim())
    })?;
    cfg.nodes
        .validate()
        .map_err(|e| format!("{}: [nodes]: {e}", path.display()))?;
    if !(cfg.loop_.rate_hz > 0.0 && cfg.loop_.rate_hz <= 10_000.0) {
        return Err(format!(
            "{}: [loop] rate_hz {} must be in (0, 10000]",
            path.display(),
            cfg.loop_.rate_hz
        ));
    }
    for name in cfg.limits.keys() {
        if !config::LIMIT_NAMES.contains(&name.as_str()) {
            return Err(format!(
                "{}: [limits]: unknown limit `{name}` (known: {})",
                path.display(),
                config::LIMIT_NAMES.join(", ")
            ));
        }
    }
    control::Controller::new(&cfg, control::Mode::Compound)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok((cfg, text))
}

/// Everything a run needs, validated before anything moves: bench config (with `--bus`),
/// the plan, the plant parameters and the hash of the three files.
fn prepare(
    profile: &Path,
    bench: &Path,
    bus: Option<String>,
    plant: &Path,
) -> Result<(BenchConfig, profile::RunPlan, vcan_sim::PlantParams, String), String> {
    let (mut cfg, bench_text) = load_bench(bench)?;
    if let Some(b) = bus {
        cfg.bus.interfaces = b.split(',').map(str::to_string).collect();
    }
    let plan = profile::load(profile, &cfg).map_err(|e| e.to_string())?;
    let plant_text = std::fs::read_to_string(plant)
        .map_err(|e| format!("{}: cannot read: {e}", plant.display()))?;
    let plant_params: vcan_sim::PlantParams = toml::from_str(&plant_text)
        .map_err(|e| format!("{}: {}", plant.display(), e.message().trim()))?;
    plant_params
        .validate()
        .map_err(|e| format!("{}: {e}", plant.display()))?;
    let profile_text = std::fs::read_to_string(profile).unwrap_or_default();
    let mut h = Sha256::new();
    h.update(bench_text.as_bytes());
    h.update(profile_text.as_bytes());
    h.update(plant_text.as_bytes());
    let hash: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    Ok((cfg, plan, plant_params, hash))
}

/// `run` and `tui` alike: validate everything (exit 2 on bad input, an unwritable `--out`
/// included), install the signal handlers and the panic hook, build the campaign options.
fn start(
    a: RunArgs,
    lockstep: impl Fn(&BenchConfig) -> bool,
) -> Result<(BenchConfig, profile::RunPlan, campaign::Options), ExitCode> {
    let bad = |e: String| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    };
    let (cfg, plan, plant, config_hash) =
        prepare(&a.profile, &a.bench, a.bus, &a.plant).map_err(bad)?;
    let out = a.out.unwrap_or_else(|| default_out(&plan));
    campaign::check_out_dir(&out).map_err(bad)?;
    install_signal_handlers();
    safety::install_panic_hook(&cfg);
    let opts = campaign::Options {
        out,
        lockstep: lockstep(&cfg),
        seed: a.seed,
        plant,
        config_hash,
        bench_file: a.bench,
        tui: None,
        requests: Default::default(),
    };
    Ok((cfg, plan, opts))
}

fn default_out(plan: &profile::RunPlan) -> PathBuf {
    PathBuf::from(format!(
        "runs/{}-{}",
        plan.name,
        campaign::utc_now().replace(':', "")
    ))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Tui { common, lockstep } => {
            let (cfg, plan, opts) = match start(common, |_| lockstep) {
                Ok(x) => x,
                Err(code) => return code,
            };
            let out_dir = opts.out.clone();
            match tui::run_tui(plan, cfg, opts) {
                Ok(done) => {
                    println!("outputs: {}", out_dir.display());
                    match done {
                        Some(true) | None => ExitCode::SUCCESS,
                        Some(false) => ExitCode::from(1),
                    }
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Cmd::Check { profile, bench } => match load_bench(&bench)
            .and_then(|(cfg, _)| profile::load(&profile, &cfg).map_err(|e| e.to_string()))
        {
            Ok(plan) => {
                println!(
                    "{}: ok, {} runs ({})",
                    profile.display(),
                    plan.runs.len(),
                    plan.name
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Loopbench {
            seconds,
            bench,
            cyclictest,
            out,
        } => {
            match load_bench(&bench).and_then(|(cfg, _)| {
                loopbench::run(
                    &cfg,
                    seconds,
                    cyclictest,
                    &out,
                    vcan_sim::PlantParams::default(),
                )
            }) {
                Ok(r) => {
                    print!("{r}");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Cmd::Busload { bench } => match load_bench(&bench) {
            Ok((cfg, _)) => {
                print!("{}", table::busload_report(&cfg));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Run {
            common,
            lockstep,
            realtime,
            json,
        } => {
            let (cfg, plan, opts) =
                match start(common, |cfg| lockstep || (!realtime && cfg.bus.is_sim())) {
                    Ok(x) => x,
                    Err(code) => return code,
                };
            let out_dir = opts.out.clone();
            let total = plan.runs.len();
            // A progress bar on a terminal, one line per run otherwise (CI logs).
            let bar = (!json && std::io::stdout().is_terminal() && std::io::stderr().is_terminal())
                .then(|| {
                    let b = indicatif::ProgressBar::new(total as u64);
                    b.set_style(
                        indicatif::ProgressStyle::with_template(
                            "{bar:30} {pos}/{len} runs  {elapsed_precise}  {msg}",
                        )
                        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                    );
                    b
                });
            let mut progress = |i: usize, e: &campaign::SummaryEntry| {
                let line = format!(
                    "[{:>3}/{total}] {:<40} {:<10} mean |e| {:>8.1} N  peak {:>8.1} N",
                    i + 1,
                    e.name,
                    e.outcome,
                    e.mean_abs_error_n,
                    e.peak_abs_error_n
                );
                match &bar {
                    Some(b) => {
                        b.set_message(line);
                        b.inc(1);
                    }
                    None if !json => eprintln!("{line}"),
                    None => {}
                }
            };
            let result = campaign::run_campaign(&plan, &cfg, &opts, &mut progress);
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            match result {
                Ok(o) => {
                    if json {
                        println!(
                            "{}",
                            serde_json::to_string_pretty(
                                &serde_json::json!({ "profile": plan.name, "runs": o.entries })
                            )
                            .unwrap_or_default()
                        );
                    } else {
                        print!("{}", table::results_table(&o.entries));
                        print!("{}", table::variation_table(&o.entries));
                        println!("outputs: {}", out_dir.display());
                    }
                    if o.completed {
                        ExitCode::SUCCESS
                    } else {
                        eprintln!("aborted: {}", o.reason.unwrap_or_default());
                        ExitCode::from(1)
                    }
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
    }
}

extern "C" fn on_signal(_: libc::c_int) {
    run::STOP_REQUESTED.store(true, std::sync::atomic::Ordering::Relaxed);
}

fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}
