//! The command line's arguments (clap), and what they turn into: where the inputs come
//! from (`RunArgs::request`) and a campaign's options (`RunArgs::options`, the one builder
//! besides `Options::new`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use clap::{Parser, Subcommand};

use crate::campaign::play::{Files, Options};
use crate::output::manifest::InputCopy;
use crate::output::runlog::CsvOptions;
use crate::plan::inputs::{Prepared, Request, Source};
use crate::plan::profile;
use crate::rt::cycle::Flags;

/// hivc-bench's command line.
#[derive(Parser)]
#[command(
    name = "hivc-bench",
    version,
    about = "HIL test-bench controller for servo-hydraulic actuators"
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

/// The bench, the plant of the in-process emulator and the bus, for the commands that talk
/// to the bench outside a campaign (`margin`, `devices`).
#[derive(clap::Args, Clone)]
pub struct RigArgs {
    /// The bench configuration (default: bench-profiles/bench.toml if there, else the
    /// shipped one built in).
    #[arg(long)]
    pub bench: Option<PathBuf>,
    /// The plant of the in-process emulator (default: bench-profiles/plant.toml if there,
    /// else the shipped one).
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// `sim`, or SocketCAN interfaces `IFACE[,IFACE2]` (overrides [bus] interfaces).
    #[arg(long)]
    pub bus: Option<String>,
}

/// `tui`'s PROFILE when `--replay DIR` stands for it (clap's path values cannot be empty).
pub const NO_PROFILE: &str = "-";

/// What `run`, `tui` and `check` share.
#[derive(clap::Args, Clone)]
pub struct RunArgs {
    /// The profile (TOML): the runs, their disturbances, modes and timing
    /// (bench-profiles/paper-table2.toml is the paper's Table 2).
    pub profile: PathBuf,
    /// The bench configuration (default: bench.toml next to the profile, else the shipped
    /// one built in).
    #[arg(long)]
    pub bench: Option<PathBuf>,
    /// `sim`, or SocketCAN interfaces `IFACE[,IFACE2]` (overrides [bus] interfaces).
    #[arg(long)]
    pub bus: Option<String>,
    /// The output folder (default `runs/<profile>-<UTC time>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// When --out already holds a campaign, write into a new subfolder of it.
    #[arg(long)]
    pub new_subfolder: bool,
    /// The sensor-noise seed, in place of the profile's `seed` (a repetition r plays seed + r;
    /// the same seed gives bit-identical logs).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Lock-step runs played at once on the in-process emulator (default: the number of
    /// cores; real-time campaigns and the TUI play one run at a time).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub jobs: Option<u32>,
    /// The CSV rows: `full`, `every:N` (every N-th cycle, the last one and, up to 100 per run,
    /// each row where the limit outside its bound changes) or `none`; the summary's metrics
    /// are exact in every case.
    #[arg(long, default_value = "full")]
    pub csv: crate::output::runlog::CsvRows,
    /// Write the CSVs gzip-compressed (`.csv.gz`).
    #[arg(long)]
    pub gzip: bool,
    /// Also write every CAN frame of each run (sent and received, boot included) in
    /// candump's log format, `run-NNN-<name>.candump.log` beside its CSV (lock-step: bench
    /// time from 0; real time: the wall clock). `hivc-bench dbc` + cantools decode it.
    #[arg(long)]
    pub candump: bool,
    /// Run only shard I of N of the campaign (every N-th condition, with all its modes);
    /// `hivc-bench merge` joins the shards' folders.
    #[arg(long)]
    pub shard: Option<profile::Shard>,
    /// Plant parameters of the in-process emulator (default: plant.toml next to the
    /// profile, else the shipped one built in).
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// Lock-step (the default on the in-process emulator).
    #[arg(long, conflicts_with = "realtime")]
    pub lockstep: bool,
    /// Wall-clock pacing (the default on SocketCAN).
    #[arg(long)]
    pub realtime: bool,
    /// A note for the manifest (what this campaign is for, the rig's state).
    #[arg(long)]
    pub note: Option<String>,
    /// Play a bench whose Gcf2/Gcf3 bounds exceed what the force loop's stability margin
    /// allows over the plant set (`hivc-bench margin`), or whose loop cannot be shown
    /// stable: for stability studies only; said on stderr.
    #[arg(long)]
    pub beyond_margin: bool,
}

/// What is wrong with a note: it is one paragraph of printable text, at most 2000
/// characters. Checked here, not by clap, whose error would print the note back with the
/// terminal escapes it holds.
pub fn note_error(note: Option<&str>) -> Option<String> {
    let s = note?;
    if s.chars().count() > 2000 {
        return Some(format!(
            "--note: at most 2000 characters, got {}",
            s.chars().count()
        ));
    }
    let (at, c) = s
        .chars()
        .enumerate()
        .find(|(_, c)| crate::output::terminal::hides_text(*c) && *c != '\n' && *c != '\t')?;
    Some(format!(
        "--note: no control or bidi characters (U+{:04X} at character {})",
        c as u32,
        at + 1
    ))
}

#[derive(Subcommand)]
pub enum Cmd {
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
    #[command(
        mut_arg("lockstep", |a| a.help("A fast replay in lock-step (the screen's default is real-time pacing)")),
        mut_arg("realtime", |a| a.help("Real-time pacing (the screen's default)")),
        mut_arg("jobs", |a| a.hide(true)),
        mut_arg("profile", |a| a.required(false).default_value(NO_PROFILE).hide_default_value(true))
    )]
    Tui {
        #[command(flatten)]
        common: RunArgs,
        /// Look at a past campaign on the screen instead: its folder (its logs played back,
        /// its results as recorded; nothing moves, nothing is written). No PROFILE then.
        #[arg(long, value_name = "DIR")]
        replay: Option<PathBuf>,
        /// The replay's pace in bench seconds per wall second.
        #[arg(long, default_value_t = 20.0, requires = "replay")]
        speed: f64,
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
        /// Also run cyclictest (rt-tests) at the loop's priority, alternating with the loop,
        /// and report the ratio of the p99 latenesses.
        #[arg(long)]
        cyclictest: bool,
        /// The folder of the trials' campaigns.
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
        /// The output folder, one subfolder per trial (default `runs/margin-<UTC time>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// When --out already holds a margin study, write into a new subfolder of it.
        #[arg(long)]
        new_subfolder: bool,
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
    /// Lists the campaign folders in a folder (default runs/), oldest first: when, profile,
    /// runs, valid runs, outcome and note.
    Ls {
        /// The folder that holds campaign folders (default: runs).
        dir: Option<PathBuf>,
    },
    /// A past campaign at a glance: outcome, inputs and their digest, the results table,
    /// where its report is.
    Show {
        /// The campaign's folder.
        dir: PathBuf,
    },
    /// Compares two campaign folders cell by cell (same condition and mode) into a new
    /// folder: compare.md, compare.html and a figure.
    Compare {
        /// The first campaign folder (the reference).
        a: PathBuf,
        /// The second campaign folder (compared with the first).
        b: PathBuf,
        /// The comparison's folder (new or empty).
        #[arg(long)]
        out: PathBuf,
    },
    /// Feeds a run's recorded CAN log (`run --candump`) back to the controller cycle by cycle
    /// (the recorded SYNCs set the cycles; open loop) and compares the commands it computes
    /// with the recorded ones: replay.json, replay.csv (per cycle) and a figure in a new
    /// folder. The run's profile, bench and plant are the campaign folder's copies.
    Replay(ReplayArgs),
    /// Fits the plant's parameters (valve flow gains, knees and bandwidths, β, leakage,
    /// friction, the coupling's stiffness, the load cell's offset) to recorded campaigns by
    /// simulating the emulator's plant on the recorded valve commands, segment by segment;
    /// writes a plant.toml that `run --plant` takes, with each parameter's 95 % interval (or
    /// "not identifiable") and the fit on held-out runs in a report beside it.
    Identify(IdentifyArgs),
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
        /// Replace --out if it exists (atomically: temp file + rename).
        #[arg(long)]
        replace: bool,
    },
    /// Bus load of the configured CAN map.
    Busload {
        /// Default: bench-profiles/bench.toml if there, else the shipped one built in.
        #[arg(long)]
        bench: Option<PathBuf>,
        /// SocketCAN interfaces `IFACE[,IFACE2]` to count the map on (overrides [bus]
        /// interfaces).
        #[arg(long)]
        bus: Option<String>,
    },
    /// Reads or writes one object of one device over SDO (the boot's client, timeouts and
    /// texts): `sdo read valve_t 0x1018 1`, `sdo write force 0x1017 0 100`.
    Sdo {
        #[command(subcommand)]
        op: SdoOp,
    },
    /// Sends an NMT command to one node or to every node, then says the heartbeats and
    /// boot-ups seen within a second.
    Nmt {
        /// start, stop, preop, reset or reset-comm.
        command: NmtWord,
        /// A configured device's name, a node number (1..=127) or `all` (the default).
        node: Option<String>,
        #[command(flatten)]
        rig: RigArgs,
    },
    /// A shell's completion script on stdout: `hivc-bench completions bash >
    /// /etc/bash_completion.d/hivc-bench` (or ~/.local/share/bash-completion/completions/).
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
    /// The manual pages (roff): hivc-bench.1 on stdout, or with --out every page
    /// (hivc-bench.1 and hivc-bench-<command>.1) into a folder: `man -l hivc-bench.1`.
    Man {
        /// A folder for the pages (made if absent; pages there are replaced).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// An EDS or DCF file's object dictionary as read (CiA 306): index, sub-index, name,
    /// object type, data type, access, PDO-mappable, default and (DCF) value.
    Eds {
        /// The EDS or DCF file.
        file: PathBuf,
        /// The node ID that $NODEID stands for (default: the DCF's [DeviceComissioning]
        /// NodeID).
        #[arg(long, value_parser = clap::value_parser!(u8).range(1..=127))]
        node: Option<u8>,
        /// Print JSON (one entry per object and variable) instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// The NMT commands, as typed.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum NmtWord {
    Start,
    Stop,
    Preop,
    Reset,
    ResetComm,
}

/// `sdo`'s two operations.
#[derive(Subcommand)]
pub enum SdoOp {
    /// Reads INDEX:SUB of NODE and prints it (named and typed from the device's EDS).
    Read {
        /// A configured device's name (`valve_t`, `force`, …) or a node number (1..=127).
        node: String,
        /// The object's index (0x1018 or 4120).
        index: String,
        /// The sub-index (0 for a plain variable).
        sub: String,
        #[command(flatten)]
        rig: RigArgs,
        /// How long each SDO answer may take (default: the device's `[devices]` timeout, else
        /// 100 ms).
        #[arg(long)]
        sdo_timeout_ms: Option<u64>,
    },
    /// Writes VALUE to INDEX:SUB of NODE (typed from the device's EDS, or --type).
    Write {
        /// A configured device's name (`valve_t`, `force`, …) or a node number (1..=127).
        node: String,
        /// The object's index (0x1017 or 4119).
        index: String,
        /// The sub-index (0 for a plain variable).
        sub: String,
        /// The value, as an EDS writes one (decimal, 0x hex, text for a string, hex digits
        /// for an octet string).
        #[arg(allow_negative_numbers = true)]
        value: String,
        /// The value's type when the EDS does not have the object: u8 … u64, i8 … i64, f32,
        /// f64, bool, str, hex or a CiA 301 name.
        #[arg(long = "type")]
        type_name: Option<String>,
        #[command(flatten)]
        rig: RigArgs,
        /// How long each SDO answer may take (default: the device's `[devices]` timeout, else
        /// 100 ms).
        #[arg(long)]
        sdo_timeout_ms: Option<u64>,
    },
}

impl RunArgs {
    pub fn csv_options(&self) -> CsvOptions {
        CsvOptions {
            rows: self.csv,
            gzip: self.gzip,
        }
    }

    fn profile_dir(&self) -> &Path {
        self.profile.parent().unwrap_or(Path::new("."))
    }

    /// `--bench`, else bench.toml next to the profile, else the shipped one.
    pub fn bench_source(&self) -> Source {
        Source::find(&self.bench, self.profile_dir(), Source::BENCH)
    }

    /// `--plant`, else plant.toml next to the profile, else the shipped one.
    pub fn plant_source(&self) -> Source {
        Source::find(&self.plant, self.profile_dir(), Source::PLANT)
    }

    /// What the campaign is asked to play.
    pub fn request(&self) -> Request {
        Request {
            profile: self.profile.clone(),
            bench: self.bench_source(),
            plant: self.plant_source(),
            bus: self.bus.clone(),
            shard: self.shard,
            seed: self.seed,
            lockstep: match (self.lockstep, self.realtime) {
                (true, _) => Some(true),
                (_, true) => Some(false),
                _ => None,
            },
        }
    }

    /// The campaign's options: the prepared inputs, the copies kept and the armed flags.
    pub fn options(&self, p: &Prepared, inputs: Vec<InputCopy>, flags: Arc<Flags>) -> Options {
        Options {
            config_hash: p.hash.clone(),
            files: Files {
                profile: self.profile.clone(),
                bench: self.bench_source().path(),
                plant: self.plant_source().path(),
                inputs,
                note: self.note.clone(),
                beyond_margin: None,
                plant_variation: None,
            },
            flags,
            jobs: self.jobs.map_or_else(default_jobs, |j| j as usize),
            csv: self.csv_options(),
            candump: self.candump,
            ..Options::new(p.plant, p.lockstep)
        }
    }
}

/// One job per core.
fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `replay`'s arguments.
#[derive(clap::Args, Clone)]
pub struct ReplayArgs {
    /// The CAN log (candump's log format).
    pub log: PathBuf,
    /// The campaign folder the log was recorded in (default: the log's folder).
    #[arg(long)]
    pub campaign: Option<PathBuf>,
    /// The run's index in the campaign (default: the run whose CAN log it is).
    #[arg(long)]
    pub run: Option<usize>,
    /// A bench file in place of the campaign's (another controller: gains, bounds).
    #[arg(long)]
    pub bench: Option<PathBuf>,
    /// A mode in place of the run's (none, gcf1, ..., compound).
    #[arg(long)]
    pub mode: Option<String>,
    /// The interfaces the log was recorded on, `IFACE[,IFACE2]`, as `run --bus` was given
    /// (default: the bench file's; `sim0`, `sim1` in process).
    #[arg(long)]
    pub bus: Option<String>,
    /// The replay's folder (new or empty).
    #[arg(long)]
    pub out: PathBuf,
    /// Exit 1 unless every frame the controller sends is the recorded bytes.
    #[arg(long)]
    pub identical: bool,
}

/// `identify DIR... --out plant.toml`
#[derive(Debug, clap::Args)]
pub struct IdentifyArgs {
    /// Campaign folders recorded on the rig (their run logs, manifests and input copies).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// The plant file to write (new; its report goes to a folder beside it, `<stem>-identify`).
    #[arg(long)]
    pub out: PathBuf,
    /// The plant to start from and to keep for what the data cannot determine (default: the
    /// shipped bench-profiles/plant.toml; never the campaign's own copy).
    #[arg(long)]
    pub prior: Option<PathBuf>,
    /// Hold every N-th run out of the fit and validate on it (N of at least 2: 1 is taken as
    /// 2; with fewer runs than N the last one is held out; 0: none held out).
    #[arg(long, default_value_t = 4)]
    pub hold_out: usize,
    /// Length of a shooting segment, s: each starts from the recorded state.
    #[arg(long, default_value_t = 0.2)]
    pub segment_s: f64,
    /// Threads for the simulations (default: the machine's cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Most segments the fit simulates (evenly spread over the runs; 0: all). Every segment
    /// is still used to measure the fit.
    #[arg(long, default_value_t = 60)]
    pub max_segments: usize,
    /// Parameters kept at the prior's value, not fitted (`NAME[,NAME...]`, as the report
    /// names them): what you measured another way.
    #[arg(long, value_delimiter = ',')]
    pub fix: Vec<String>,
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Every option and argument of every command says what it is in `--help`.
    #[test]
    fn every_argument_has_help_text() {
        let mut missing = Vec::new();
        for cmd in super::Cli::command().get_subcommands() {
            for arg in cmd.get_arguments() {
                let id = arg.get_id().as_str();
                if id != "help" && id != "version" && arg.get_help().is_none() {
                    missing.push(format!("{} {id}", cmd.get_name()));
                }
            }
        }
        assert!(missing.is_empty(), "no help text: {missing:?}");
    }
}
