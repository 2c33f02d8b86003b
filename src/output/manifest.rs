//! `manifest.json`: what a campaign ran and how it ended, as typed data. Written atomically
//! at the start (`running`, with pid and host), after a run at most every second (and ten
//! times the last rewrite's cost), and at the end and on signals.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use bench_config::Limits;
use bench_config::faults::Fault;
use serde::Serialize;

use crate::output::summary::Invalid;
use crate::plan::budget::Budget;
use crate::plan::disturbance::Disturbance;
use crate::rt::control::Mode;
use crate::rt::cycle::{Outcome, Panicked};
use crate::rt::sequencer::HoldLog;
use crate::rt::thread::RtSetup;
use crate::rt::trip::{Requester, Trip};

/// Where the campaign is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CampaignState {
    Running,
    Completed,
    Aborted,
}

/// Why a campaign ended early.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum CampaignReason {
    /// A run was stopped by a trip (a fault, a limit, a request).
    RunAborted {
        index: usize,
        name: String,
        trip: Option<Trip>,
        /// The run injected this failure on purpose (the profile's `faults`): said instead
        /// of the trip's remedy.
        #[serde(skip_serializing_if = "Option::is_none")]
        injected: Option<String>,
    },
    /// The loop thread panicked; the valves were commanded safe.
    LoopPanicked {
        index: usize,
        name: String,
        message: String,
    },
    /// A run's log could not be written.
    WriterFailed {
        index: usize,
        name: String,
        error: String,
    },
    /// The bus could not be opened or a thread could not be started.
    Setup {
        index: usize,
        name: String,
        error: String,
    },
    /// `summary.json` could not be written.
    SummaryFailed { error: String },
    /// A stop was asked for between two runs: the next one did not start.
    StoppedBetweenRuns {
        next_index: usize,
        next_name: String,
        by: Requester,
    },
}

impl fmt::Display for CampaignReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CampaignReason::RunAborted {
                index,
                name,
                trip,
                injected,
            } => match (trip, injected) {
                (Some(t), Some(why)) => {
                    write!(f, "run {index} ({name}): {}", t.text_with(Some(why)))
                }
                (Some(t), None) => write!(f, "run {index} ({name}): {t}"),
                (None, _) => write!(f, "run {index} ({name}): aborted"),
            },
            CampaignReason::LoopPanicked {
                index,
                name,
                message,
            } => write!(
                f,
                "run {index} ({name}): the loop thread panicked ({message}); the valves were commanded safe; log kept up to the panic"
            ),
            CampaignReason::WriterFailed { index, name, error } => {
                write!(f, "run {index} ({name}): the log writer failed: {error}")
            }
            CampaignReason::Setup { index, name, error } => {
                write!(f, "run {index} ({name}): {error}")
            }
            CampaignReason::SummaryFailed { error } => {
                write!(f, "cannot write the summary: {error}")
            }
            CampaignReason::StoppedBetweenRuns {
                next_index,
                next_name,
                by,
            } => write!(
                f,
                "stop requested by {by} before run {next_index} ({next_name}) started"
            ),
        }
    }
}

/// One run in the manifest.
#[derive(Debug, Clone, Serialize)]
pub struct ManifestRun {
    pub index: usize,
    pub name: String,
    /// The run's CSV in the folder (none with `--csv none`).
    pub csv: Option<String>,
    pub mode: Mode,
    /// The run's condition (its `none` run and every mode of it share it).
    pub condition: usize,
    /// The emulator's noise seed as played (the campaign's seed plus the repetition).
    pub seed: u64,
    pub disturbance: Disturbance,
    pub plant_overrides: BTreeMap<String, f64>,
    pub faults: Vec<Fault>,
    pub outcome: Outcome,
    pub valid: bool,
    pub invalid: Option<Invalid>,
    pub reason: Option<String>,
    pub trip: Option<Trip>,
    pub escalation: Option<Trip>,
    pub holds: HoldLog,
    pub indications: Vec<Trip>,
    pub panicked: Option<Panicked>,
    pub bus: String,
    pub rt: RtSetup,
    /// The run's CAN log (`run --candump`): its file, frames and any loss.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub candump: Option<crate::output::runlog::CandumpLog>,
}

/// One input file kept with the campaign.
#[derive(Debug, Clone, Serialize)]
pub struct InputCopy {
    /// `profile`, `bench`, `plant` or `trajectory`.
    pub role: &'static str,
    /// Where it was read from (or `(built-in …)`).
    pub source: PathBuf,
    /// Its copy, relative to the out folder.
    pub copy: PathBuf,
    pub sha256: String,
}

/// The whole manifest.
#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    pub schema: u32,
    pub outcome: CampaignState,
    pub reason: Option<CampaignReason>,
    pub reason_text: Option<String>,
    pub pid: u32,
    pub host: String,
    pub profile: String,
    pub profile_file: PathBuf,
    pub description: String,
    pub bench_file: PathBuf,
    pub plant_file: PathBuf,
    pub config_sha256: String,
    pub version: &'static str,
    /// The git commit the binary was built from (`-dirty`: with uncommitted changes).
    pub git_commit: &'static str,
    /// The kernel release and the CPUs of the host.
    pub kernel: String,
    pub cpus: usize,
    /// The operator's note (`--note`).
    pub note: Option<String>,
    /// The stability check's refusal that `run --beyond-margin` let run (the bench's Gcf2 /
    /// Gcf3 bounds or a run's plant beyond what `margin` allows), absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub beyond_margin: Option<String>,
    /// A margin study's run on a plant of its set (`K × 2`): `plant_file` scaled by it, as
    /// `plant` holds it (absent in a campaign).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_variation: Option<String>,
    /// The input files as copied into `inputs/` of the out folder, with their digests.
    pub inputs: Vec<InputCopy>,
    pub bus: String,
    pub clock: &'static str,
    /// Lock-step runs played at once, and what the CSVs hold.
    pub jobs: usize,
    pub csv: crate::output::runlog::CsvOptions,
    /// The part of a campaign split with `--shard` this folder holds (`merge` joins them).
    pub shard: Option<crate::plan::profile::ShardPart>,
    pub seed: u64,
    pub start_utc: String,
    pub end_utc: Option<String>,
    pub budget: Budget,
    pub limits: Limits,
    /// The effective bench configuration: gains, timeouts, limits as written, devices.
    pub bench: bench_config::RawBench,
    pub plant: vcan_sim::PlantParams,
    /// The load cell's zero and sign in use (`hivc-bench tare`).
    pub tare: bench_config::TareConfig,
    /// The TPDO mappings written into the devices at boot.
    pub pdo: bench_config::PdoConfig,
    pub runs: Vec<ManifestRun>,
}

impl Manifest {
    /// The campaign has ended (completed when there is no reason).
    pub fn end(&mut self, reason: Option<CampaignReason>) {
        self.outcome = if reason.is_none() {
            CampaignState::Completed
        } else {
            CampaignState::Aborted
        };
        self.reason_text = reason.as_ref().map(|r| r.to_string());
        self.reason = reason;
        self.end_utc = Some(crate::output::stamp::utc_now());
    }
}
