//! A campaign: runs one after another, each on its own real-time thread with a recorder
//! thread beside it; then scoring, `summary.json` and `manifest.json` (atomic, after every
//! run). The first aborted run ends the campaign; a skipped one does not.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use bench_config::BenchConfig;

use crate::buses::open::make_transport;
use crate::campaign::recorder::Recorder;
use crate::campaign::telemetry::{self, Screen, TuiMsg};
use crate::output::manifest::{CampaignReason, CampaignState, Manifest, ManifestRun};
use crate::output::outdir::OutDir;
use crate::output::runlog::RecorderReport;
use crate::output::summary::{self, Finished, SummaryEntry};
use crate::plan::profile::{RunPlan, RunSpec};
use crate::rt::cycle::{self, Flags, Outcome, Panicked, RunContext, RunResult, Sinks};
use crate::rt::record::{CycleRecord, StatusSnapshot};
use crate::rt::thread::RtSetup;
use crate::rt::transport::Transport;

/// The files a campaign was made from (for the manifest).
#[derive(Debug, Clone, Default)]
pub struct Files {
    pub profile: PathBuf,
    pub bench: PathBuf,
    pub plant: PathBuf,
    /// The copies kept in the out folder.
    pub inputs: Vec<crate::output::manifest::InputCopy>,
    /// The operator's note.
    pub note: Option<String>,
    /// What the stability check refused that `--beyond-margin` let run.
    pub beyond_margin: Option<String>,
    /// A margin study's plant of its set, when the campaign plays one (`K × 2`): the plant
    /// file scaled by it.
    pub plant_variation: Option<String>,
}

/// How to run a campaign.
#[derive(Debug, Clone)]
pub struct Options {
    pub lockstep: bool,
    pub plant: vcan_sim::PlantParams,
    pub config_hash: String,
    pub files: Files,
    /// The operator's screen, if any.
    pub screen: Option<Screen>,
    /// The operator's and the signals' requests for the runs of this campaign.
    pub flags: Arc<Flags>,
    /// Lock-step runs played at once on the in-process emulator (1: one after the other).
    /// The CSVs are the same bit for bit, the summary and manifest in profile order.
    pub jobs: usize,
    /// What the CSVs hold and how they are written.
    pub csv: crate::output::runlog::CsvOptions,
    /// Write each run's frames in candump's log format beside its CSV (`run --candump`).
    pub candump: bool,
}

impl Options {
    /// A campaign's options with nothing chosen but the plant and the pacing: no screen, fresh flags, one job, full plain CSVs.
    pub fn new(plant: vcan_sim::PlantParams, lockstep: bool) -> Self {
        Self {
            lockstep,
            plant,
            config_hash: String::new(),
            files: Files::default(),
            screen: None,
            flags: Arc::default(),
            jobs: 1,
            csv: Default::default(),
            candump: false,
        }
    }
}

/// What the whole campaign produced.
#[derive(Debug, Clone)]
pub struct CampaignOutcome {
    pub entries: Vec<SummaryEntry>,
    pub reason: Option<CampaignReason>,
    /// The last manifest write that failed, if one did.
    pub manifest_error: Option<String>,
}

impl CampaignOutcome {
    pub fn completed(&self) -> bool {
        self.reason.is_none()
    }
}

/// Runs every run of `plan` into `out`. Fails only if the first manifest cannot be
/// written; everything later is recorded in the manifest.
pub fn run_campaign(
    plan: &RunPlan,
    cfg: &BenchConfig,
    opts: &Options,
    out: &mut OutDir,
    on_run: &mut dyn FnMut(usize, &SummaryEntry),
) -> std::io::Result<CampaignOutcome> {
    let mut c = Campaign {
        plan,
        cfg,
        opts,
        manifest: first_manifest(plan, cfg, opts),
        finished: Vec::new(),
        entries: Vec::new(),
        scorer: summary::Scorer::default(),
        books: Books::default(),
        manifest_error: None,
        warned: Vec::new(),
        waiting: None,
    };
    write_json(out, "manifest.json", &c.manifest)?;
    let parallel = opts.jobs > 1 && opts.lockstep && cfg.is_sim() && opts.screen.is_none();
    let reason = if parallel && plan.runs.len() > 1 {
        c.run_parallel(out, on_run)
    } else {
        plan.runs.iter().find_map(|spec| c.run(spec, out, on_run))
    };
    Ok(c.finish(reason, out))
}

/// What the operator's word after a held run means for the next run.
enum Waited {
    Go,
    Skip,
    Stop(CampaignReason),
}

/// What one run produced, or why it could not start.
type RunOutput = Result<(Finished, RtSetup, String), SetupError>;

/// A campaign in progress: what it has run and written.
struct Campaign<'a> {
    plan: &'a RunPlan,
    cfg: &'a BenchConfig,
    opts: &'a Options,
    manifest: Manifest,
    finished: Vec<Finished>,
    entries: Vec<SummaryEntry>,
    /// Scores each run as it finishes, in constant time.
    scorer: summary::Scorer,
    books: Books,
    manifest_error: Option<String>,
    warned: Vec<String>,
    /// A run the operator held past `timeouts.max_hold_s` has ended: the screen's campaign
    /// waits for the operator's word before the next run (its index, name, seconds held).
    waiting: Option<(usize, String, f64)>,
}

/// When summary.json, results.csv, frequency_response.csv and manifest.json were last rewritten and what
/// it cost. They are rewritten whole after a run only when at least `BOOKS_MIN_INTERVAL` and
/// ten times the last rewrite's cost have passed (and always at the end, on INT/TERM/HUP and
/// after an abort), so that bookkeeping stays under a tenth of a campaign however many runs
/// it has: rewriting them after every run made a campaign quadratic in its runs.
#[derive(Debug, Default)]
struct Books {
    last: Option<(Instant, Duration)>,
}

/// The least time between two rewrites of the campaign's files during a campaign.
const BOOKS_MIN_INTERVAL: Duration = Duration::from_secs(1);

impl Books {
    fn due(&self) -> bool {
        self.last
            .is_none_or(|(at, cost)| at.elapsed() >= BOOKS_MIN_INTERVAL.max(cost * 10))
    }
}

impl Campaign<'_> {
    /// A signal that arrived between runs stops the campaign before `spec`.
    fn stopped_before(&self, spec: &RunSpec) -> Option<CampaignReason> {
        let signal = self.opts.flags.signal()?;
        Some(CampaignReason::StoppedBetweenRuns {
            next_index: spec.index,
            next_name: spec.name.clone(),
            by: crate::rt::trip::Requester::Signal { signal },
        })
    }

    /// One run, scored and written; the reason to stop the campaign, if there is one.
    fn run(
        &mut self,
        spec: &RunSpec,
        out: &mut OutDir,
        on_run: &mut dyn FnMut(usize, &SummaryEntry),
    ) -> Option<CampaignReason> {
        if let Some(r) = self.stopped_before(spec) {
            return Some(r);
        }
        match self.wait_after_hold(spec) {
            Waited::Go => {}
            Waited::Skip => return self.skip_unstarted(spec, out, on_run),
            Waited::Stop(reason) => return Some(reason),
        }
        let (opts, cfg) = (self.opts, self.cfg);
        let expected_s = crate::campaign::progress::planned_s(spec);
        let started = TuiMsg::RunStarted {
            index: spec.index,
            expected_s,
        };
        telemetry::lifecycle(&opts.screen, started);
        let output = run_one(self.plan, cfg, opts, out.path(), spec);
        self.record(spec, output, out, on_run)
    }

    /// After a run the operator held past `timeouts.max_hold_s`: waits for their word on
    /// the screen (a stop, e-stop or signal meanwhile ends the campaign before `spec`).
    fn wait_after_hold(&mut self, spec: &RunSpec) -> Waited {
        let Some((index, name, held_s)) = self.waiting.clone() else {
            return Waited::Go;
        };
        let flags = &self.opts.flags;
        if self.opts.screen.is_none() {
            // nobody to ask (no screen holds a run; kept for completeness)
            self.waiting = None;
            return Waited::Go;
        }
        let msg = TuiMsg::WaitingAfterHold {
            held_index: index,
            held_name: name,
            held_s,
            next_index: spec.index,
            next_name: spec.name.clone(),
        };
        telemetry::lifecycle(&self.opts.screen, msg);
        let by_operator = |next: &RunSpec| CampaignReason::StoppedBetweenRuns {
            next_index: next.index,
            next_name: next.name.clone(),
            by: crate::rt::trip::Requester::Operator,
        };
        loop {
            if let Some(r) = self.stopped_before(spec) {
                return Waited::Stop(r);
            }
            if flags.stop.load(Ordering::Relaxed) || flags.estop.load(Ordering::Relaxed) {
                return Waited::Stop(by_operator(spec));
            }
            match crate::rt::cycle::AfterHold::take(flags) {
                Some(crate::rt::cycle::AfterHold::Continue) => {
                    self.waiting = None;
                    // an `n` pressed while the screen still showed the question is not
                    // taken for the next run
                    flags.skip.store(false, Ordering::Relaxed);
                    return Waited::Go;
                }
                Some(crate::rt::cycle::AfterHold::SkipNext) => return Waited::Skip,
                Some(crate::rt::cycle::AfterHold::Quit) => return Waited::Stop(by_operator(spec)),
                None => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }

    /// `spec` left out by the operator after a held run: recorded as skipped, never started.
    fn skip_unstarted(
        &mut self,
        spec: &RunSpec,
        out: &mut OutDir,
        on_run: &mut dyn FnMut(usize, &SummaryEntry),
    ) -> Option<CampaignReason> {
        let mut result = crate::rt::cycle::RunResult::nothing();
        result.outcome = Outcome::Skipped;
        result.ending.trip = Some(crate::rt::trip::Trip::new(
            crate::rt::trip::Cause::Skipped,
            bench_config::Action::Stop,
            0,
        ));
        let f = Finished {
            spec: spec.clone(),
            result,
            report: Default::default(),
            csv: None,
        };
        let waiting = self.waiting.take();
        let reason = self.record(
            spec,
            Ok((f, RtSetup::default(), String::new())),
            out,
            on_run,
        );
        // still waiting: the operator is asked again before the run after it
        self.waiting = waiting;
        reason
    }

    /// Lock-step runs on `opts.jobs` workers; each result is recorded in profile order as
    /// soon as every earlier one is, exactly as `run` would. After a run that stops the
    /// campaign no new run starts, and the later runs that were already under way are
    /// left out of the campaign (their CSVs removed), as if they had never started.
    fn run_parallel(
        &mut self,
        out: &mut OutDir,
        on_run: &mut dyn FnMut(usize, &SummaryEntry),
    ) -> Option<CampaignReason> {
        let runs = &self.plan.runs;
        let (plan, cfg, opts) = (self.plan, self.cfg, self.opts);
        let next = std::sync::atomic::AtomicUsize::new(0);
        let halt = AtomicBool::new(false);
        let dir = out.path().to_path_buf();
        let (tx, rx) = std::sync::mpsc::channel::<(usize, Option<RunOutput>)>();
        std::thread::scope(|scope| {
            for _ in 0..opts.jobs.min(runs.len()) {
                let (tx, next, halt, dir) = (tx.clone(), &next, &halt, &dir);
                scope.spawn(move || {
                    loop {
                        let i = next.fetch_add(1, Ordering::SeqCst);
                        let Some(spec) = runs.get(i) else { break };
                        // a stop asked before the run begins: it never starts
                        let output = (!halt.load(Ordering::SeqCst)
                            && opts.flags.signal().is_none())
                        .then(|| run_one(plan, cfg, opts, dir, spec));
                        if tx.send((i, output)).is_err() {
                            break;
                        }
                    }
                });
            }
            drop(tx);
            self.record_in_order(&rx, &halt, out, on_run)
        })
    }

    /// Takes the workers' results and records them in profile order.
    fn record_in_order(
        &mut self,
        rx: &std::sync::mpsc::Receiver<(usize, Option<RunOutput>)>,
        halt: &AtomicBool,
        out: &mut OutDir,
        on_run: &mut dyn FnMut(usize, &SummaryEntry),
    ) -> Option<CampaignReason> {
        let runs = &self.plan.runs;
        let mut pending: std::collections::BTreeMap<usize, Option<RunOutput>> = Default::default();
        let mut reason = None;
        let mut done = 0;
        for (i, output) in rx.iter() {
            pending.insert(i, output);
            while let Some(output) = pending.remove(&done) {
                let spec = &runs[done];
                done += 1;
                match (&reason, output) {
                    (None, Some(output)) => reason = self.record(spec, output, out, on_run),
                    (None, None) => reason = self.stopped_before(spec),
                    (Some(_), output) => discard(out.path(), output),
                }
                if reason.is_some() {
                    halt.store(true, Ordering::SeqCst);
                }
            }
        }
        for (_, output) in pending {
            discard(out.path(), output);
        }
        reason
    }

    /// Scores and writes a run's output; the reason to stop the campaign, if there is one.
    fn record(
        &mut self,
        spec: &RunSpec,
        output: RunOutput,
        out: &mut OutDir,
        on_run: &mut dyn FnMut(usize, &SummaryEntry),
    ) -> Option<CampaignReason> {
        let opts = self.opts;
        let (f, setup, bus) = match output {
            Ok(x) => x,
            Err(error) => {
                return Some(CampaignReason::Setup {
                    index: spec.index,
                    name: spec.name.clone(),
                    error: error.to_string(),
                });
            }
        };
        opts.flags.skip.store(false, Ordering::Relaxed);
        opts.flags.hold.store(false, Ordering::Relaxed);
        self.warn_once(&setup.warnings);
        let run_reason = end_reason(&f);
        let entry = self.scorer.add(&f);
        // held by the operator to the limit: the screen's campaign waits (the seconds as the
        // summary says them)
        if let Some(summary::Invalid::HeldByOperator { held_s }) = entry.invalid {
            self.waiting = Some((spec.index, spec.name.clone(), held_s));
        }
        self.manifest
            .runs
            .push(manifest_run(&f, &entry, &setup, bus));
        on_run(spec.index, &entry);
        telemetry::lifecycle(&opts.screen, TuiMsg::RunFinished(Box::new(entry.clone())));
        self.finished.push(f);
        self.entries.push(entry);
        if self.books.due()
            && let Some(reason) = self.write_books(out)
        {
            return run_reason.or(Some(reason));
        }
        run_reason
    }

    /// Scores the whole campaign again (a run whose `none` run came later gets its baseline)
    /// and rewrites summary.json, results.csv, frequency_response.csv and manifest.json; the
    /// reason to stop
    /// if the summary could not be written.
    fn write_books(&mut self, out: &mut OutDir) -> Option<CampaignReason> {
        let start = Instant::now();
        let reason = self.write_summary(out);
        if let Err(e) = write_json(out, "manifest.json", &self.manifest) {
            self.manifest_error = Some(e.to_string());
        }
        self.books.last = Some((Instant::now(), start.elapsed()));
        reason
    }

    fn write_summary(&mut self, out: &mut OutDir) -> Option<CampaignReason> {
        self.entries = summary::score(&self.finished);
        let summary = serde_json::json!({ "profile": self.plan.name, "runs": self.entries });
        if let Err(e) = write_json(out, "summary.json", &summary) {
            return Some(CampaignReason::SummaryFailed {
                error: e.to_string(),
            });
        }
        let runs = summary["runs"].as_array().map_or(&[][..], Vec::as_slice);
        let results = crate::output::results::results_csv(runs)
            .map_err(std::io::Error::other)
            .and_then(|bytes| out.write_atomic("results.csv", &bytes));
        if let Err(e) = results {
            return Some(CampaignReason::SummaryFailed {
                error: format!("results.csv: {e}"),
            });
        }
        let rows: Vec<summary::ResponseRow> = self.entries.iter().map(Into::into).collect();
        if rows.iter().any(summary::ResponseRow::has_response) {
            let csv = summary::frequency_response_csv(&rows);
            if let Err(e) = out.write_atomic("frequency_response.csv", csv.as_bytes()) {
                return Some(CampaignReason::SummaryFailed {
                    error: format!("frequency_response.csv: {e}"),
                });
            }
        }
        None
    }

    fn warn_once(&mut self, warnings: &[String]) {
        for w in warnings {
            if !self.warned.contains(w) {
                crate::output::terminal::say_err(&format!("warning: {w}"));
                self.warned.push(w.clone());
            }
        }
    }

    /// The final summary and manifest (the ballast given back first, so that they fit on a
    /// full disk).
    fn finish(mut self, mut reason: Option<CampaignReason>, out: &mut OutDir) -> CampaignOutcome {
        out.release_ballast();
        if let Some(failed) = self.write_summary(out) {
            reason = reason.or(Some(failed));
        }
        self.manifest.end(reason.clone());
        if let Err(e) = write_json(out, "manifest.json", &self.manifest) {
            self.manifest_error = Some(e.to_string());
        }
        let done = TuiMsg::CampaignDone {
            completed: reason.is_none(),
            reason: reason.clone(),
            out: out.path().display().to_string(),
        };
        telemetry::lifecycle(&self.opts.screen, done);
        CampaignOutcome {
            entries: self.entries,
            reason,
            manifest_error: self.manifest_error,
        }
    }
}

/// Why the campaign must stop after this run (a skipped run does not stop it).
fn end_reason(f: &Finished) -> Option<CampaignReason> {
    let (index, name) = (f.spec.index, f.spec.name.clone());
    if let Some(p) = &f.result.panicked {
        return Some(CampaignReason::LoopPanicked {
            index,
            name,
            message: p.message.clone(),
        });
    }
    if let Some(error) = &f.report.error {
        return Some(CampaignReason::WriterFailed {
            index,
            name,
            error: error.clone(),
        });
    }
    (f.result.outcome == Outcome::Aborted).then(|| CampaignReason::RunAborted {
        index,
        name,
        trip: f.result.ending.trip,
        injected: f
            .result
            .ending
            .trip
            .and_then(|t| summary::injected_note(&t, &f.spec.faults)),
    })
}

fn first_manifest(plan: &RunPlan, cfg: &BenchConfig, opts: &Options) -> Manifest {
    Manifest {
        schema: 2,
        outcome: CampaignState::Running,
        reason: None,
        reason_text: None,
        pid: std::process::id(),
        host: crate::output::stamp::hostname(),
        profile: plan.name.clone(),
        profile_file: opts.files.profile.clone(),
        description: plan.description.clone(),
        bench_file: opts.files.bench.clone(),
        plant_file: opts.files.plant.clone(),
        config_sha256: opts.config_hash.clone(),
        version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("HIVC_GIT_COMMIT"),
        kernel: bench_config::fsio::read_text(
            std::path::Path::new("/proc/sys/kernel/osrelease"),
            bench_config::fsio::Kind::System,
        )
        .map(|s| s.trim().to_string())
        .unwrap_or_default(),
        cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        note: opts.files.note.clone(),
        beyond_margin: opts.files.beyond_margin.clone(),
        plant_variation: opts.files.plant_variation.clone(),
        inputs: opts.files.inputs.clone(),
        bus: if cfg.is_sim() {
            "sim".into()
        } else {
            cfg.bus().interfaces.join(",")
        },
        clock: if opts.lockstep {
            "lockstep"
        } else {
            "realtime"
        },
        jobs: opts.jobs,
        csv: opts.csv,
        shard: plan.shard,
        seed: plan.seed,
        start_utc: crate::output::stamp::utc_now(),
        end_utc: None,
        budget: plan.budget,
        limits: plan.limits,
        bench: cfg.raw().clone(),
        plant: opts.plant,
        tare: *cfg.tare(),
        pdo: cfg.raw().pdo.clone(),
        runs: Vec::new(),
    }
}

fn manifest_run(f: &Finished, e: &SummaryEntry, setup: &RtSetup, bus: String) -> ManifestRun {
    let (s, r) = (&f.spec, &f.result);
    ManifestRun {
        index: s.index,
        name: s.name.clone(),
        csv: f.csv.clone(),
        mode: s.mode,
        condition: s.condition,
        seed: s.played_seed(),
        disturbance: s.disturbance.clone(),
        plant_overrides: s.plant_overrides.clone(),
        faults: s.faults.clone(),
        outcome: r.outcome,
        valid: e.valid,
        invalid: e.invalid.clone(),
        reason: e.reason.clone(),
        trip: r.ending.trip,
        escalation: r.ending.escalation,
        holds: r.ending.holds,
        indications: r.indications.clone(),
        panicked: r.panicked.clone(),
        bus,
        rt: setup.clone(),
        candump: f.report.candump.clone(),
    }
}

fn write_json<T: serde::Serialize>(out: &mut OutDir, name: &str, v: &T) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(v).map_err(std::io::Error::other)? + "\n";
    out.write_atomic(name, text.as_bytes())
}

/// The linearised bench beside a run's frequency response (its plant with the run's factors,
/// its compensators' constants and mode).
fn attach_model(cfg: &BenchConfig, opts: &Options, spec: &RunSpec, report: &mut RecorderReport) {
    if let Ok(plant) = crate::buses::open::run_plant(opts.plant, spec) {
        let zero_load = spec.force_setpoint == crate::rt::reference::ForceSetpoint::Constant(0.0);
        crate::analysis::model::attach(
            &plant,
            cfg,
            &spec.model_constants(cfg.plant_constants()),
            spec.mode,
            zero_load,
            report.metrics.compliance.as_mut(),
            report.broadband.as_mut(),
        );
    }
}

/// A run that cannot start.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error(transparent)]
    Buses(#[from] crate::buses::open::OpenError),
    #[error("boot-up: {0}")]
    Boot(#[from] crate::buses::boot::BootError),
    #[error("cannot create {}: {source}", path.display())]
    Csv {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot start the {what} thread: {source}")]
    Thread {
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
}

/// A run past the campaign's end (started in parallel before a stop): its CSV goes.
fn discard(dir: &std::path::Path, output: Option<RunOutput>) {
    if let Some(Ok((f, _, _))) = output {
        let logs = f.csv.iter().chain(f.report.candump.iter().map(|c| &c.file));
        for name in logs {
            let _ = std::fs::remove_file(dir.join(name));
        }
    }
}

/// One run: transport, recorder and loop threads; the finished run, the real-time set-up
/// and the bus description. Its CSV is created new in `dir`.
fn run_one(
    plan: &RunPlan,
    cfg: &BenchConfig,
    opts: &Options,
    dir: &std::path::Path,
    spec: &RunSpec,
) -> RunOutput {
    let tr = make_transport(cfg, spec, opts.plant, spec.played_seed())?;
    let (mut tr, candump) = tap(cfg, opts, dir, spec, tr)?;
    let quiet = opts.screen.is_some();
    let mut progress = |line: &str| {
        if !quiet {
            eprintln!("boot: {line}");
        }
    };
    let stop = || opts.flags.signal();
    let booted = crate::buses::boot::boot(cfg, tr.as_mut(), &mut progress, &stop)?;
    let (csv, recorder, records, status, failed) = spawn_recorder(cfg, opts, dir, spec)?;
    let with_status = opts.screen.is_some().then_some(status);
    let rt = spawn_loop(
        plan,
        cfg,
        opts,
        spec,
        &booted,
        tr,
        records,
        with_status,
        failed,
    )?;
    let (result, setup, bus) = rt.join().unwrap_or_else(|p| {
        let message = p
            .downcast_ref::<String>()
            .cloned()
            .unwrap_or_else(|| "the loop thread died".into());
        (failed_result(message), RtSetup::default(), String::new())
    });
    let mut report = recorder.join().unwrap_or_else(|_| RecorderReport {
        error: Some("the log writer panicked".into()),
        ..Default::default()
    });
    report.candump = candump.map(|(name, h)| {
        h.join()
            .unwrap_or_else(|_| crate::output::runlog::CandumpLog {
                file: name,
                error: Some("the CAN log writer panicked".into()),
                ..Default::default()
            })
    });
    attach_model(cfg, opts, spec, &mut report);
    Ok((
        Finished {
            spec: spec.clone(),
            result,
            report,
            csv,
        },
        setup,
        bus,
    ))
}

/// A run's recorder thread (CSV, metrics, telemetry) with the rings and the failure flag the
/// loop fills; its CSV's name.
#[allow(clippy::type_complexity)]
fn spawn_recorder(
    cfg: &BenchConfig,
    opts: &Options,
    dir: &std::path::Path,
    spec: &RunSpec,
) -> Result<
    (
        Option<String>,
        std::thread::JoinHandle<RecorderReport>,
        rtrb::Producer<CycleRecord>,
        rtrb::Producer<StatusSnapshot>,
        Arc<AtomicBool>,
    ),
    SetupError,
> {
    let (csv, sink) = csv_sink(opts, dir, spec)?;
    let (records, records_rx) = rtrb::RingBuffer::<CycleRecord>::new(1 << 16);
    let (status, status_rx) = rtrb::RingBuffer::<StatusSnapshot>::new(256);
    let failed = Arc::new(AtomicBool::new(false));
    let recorder = Recorder {
        sink,
        csv: opts.csv,
        path: dir.join(csv.as_deref().unwrap_or("(no CSV)")),
        records: records_rx,
        status: status_rx,
        screen: opts.screen.clone(),
        failed: failed.clone(),
        written: 0,
        excitation: crate::analysis::metrics::Excitation::of(
            &spec.trajectory,
            spec.timing.window_cycles(),
            cfg.loop_().rate_hz,
        ),
        oscillation: crate::analysis::oscillation::highest_hz(&spec.trajectory)
            .and_then(|f| crate::analysis::oscillation::Detector::new(f, cfg.loop_().rate_hz)),
        watch: crate::rt::oscillation::highest_hz(&spec.trajectory)
            .and_then(|f| crate::rt::oscillation::corner_hz(f, cfg.loop_().rate_hz))
            .map(|c| crate::rt::oscillation::OscillationWatch::new(c, cfg.loop_().rate_hz)),
    }
    .spawn()
    .map_err(|source| SetupError::Thread {
        what: "recorder",
        source,
    })?;
    Ok((csv, recorder, records, status, failed))
}

type CandumpThread = (
    String,
    std::thread::JoinHandle<crate::output::runlog::CandumpLog>,
);

/// With `--candump`: the transport with a tap on it and the writer of the run's CAN log
/// (`<csv stem>.candump.log`, created new); without, the transport as it is.
fn tap(
    cfg: &BenchConfig,
    opts: &Options,
    dir: &std::path::Path,
    spec: &RunSpec,
    tr: Box<dyn Transport>,
) -> Result<(Box<dyn Transport>, Option<CandumpThread>), SetupError> {
    if !opts.candump {
        return Ok((tr, None));
    }
    use crate::buses::tap::{Tap, TapClock, TappedFrame};
    let name = crate::output::runlog::candump_name(spec);
    let path = dir.join(&name);
    let file = crate::output::outdir::create_new(&path).map_err(|source| SetupError::Csv {
        path: path.clone(),
        source,
    })?;
    let (tx, rx) = rtrb::RingBuffer::<TappedFrame>::new(1 << 16);
    let clock = if opts.lockstep {
        TapClock::BenchTime {
            period_ns: (cfg.period_s() * 1e9).round() as u64,
        }
    } else {
        TapClock::Wall
    };
    let tap = Tap::new(tr, tx, clock);
    let ifaces = crate::buses::open::log_interfaces(cfg);
    let h = crate::campaign::candump::spawn(rx, file, name.clone(), ifaces, tap.dropped.clone())
        .map_err(|source| SetupError::Thread {
            what: "CAN log writer",
            source,
        })?;
    Ok((Box::new(tap), Some((name, h))))
}

/// A run's CSV name and its new file (none with `--csv none`).
fn csv_sink(
    opts: &Options,
    dir: &std::path::Path,
    spec: &RunSpec,
) -> Result<(Option<String>, Option<crate::campaign::recorder::Sink>), SetupError> {
    let csv = opts.csv.file_name(&crate::output::runlog::stem(spec));
    let sink = match &csv {
        Some(name) => {
            let file = crate::output::outdir::create_new(&dir.join(name)).map_err(|source| {
                SetupError::Csv {
                    path: dir.join(name),
                    source,
                }
            })?;
            Some(crate::campaign::recorder::Sink::new(file, opts.csv.gzip))
        }
        None => None,
    };
    Ok((csv, sink))
}

type LoopThread = std::thread::JoinHandle<(RunResult, RtSetup, String)>;

/// The loop thread of one run: real-time set-up (unless lock-step), then the cycle.
#[allow(clippy::too_many_arguments)]
fn spawn_loop(
    plan: &RunPlan,
    cfg: &BenchConfig,
    opts: &Options,
    spec: &RunSpec,
    booted: &crate::buses::boot::BootReport,
    mut tr: Box<dyn Transport>,
    mut records: rtrb::Producer<CycleRecord>,
    mut status: Option<rtrb::Producer<StatusSnapshot>>,
    writer_failed: Arc<AtomicBool>,
) -> Result<LoopThread, SetupError> {
    let lockstep = opts.lockstep;
    let mut loop_spec = crate::plan::spec::loop_spec(cfg, spec, &plan.limits, lockstep);
    // the valves' own scaling, as they reported it at boot
    loop_spec.io.spool = booted.spool;
    let (lp, flags) = (cfg.loop_().clone(), opts.flags.clone());
    std::thread::Builder::new()
        .name("hivc-rt".into())
        .spawn(move || {
            let setup = if lockstep {
                RtSetup::default()
            } else {
                crate::rt::thread::setup(lp.priority, lp.cpu, lp.mlock)
            };
            let ctx = RunContext {
                spec: &loop_spec,
                flags: &flags,
                writer_failed: &writer_failed,
                panicked: &crate::campaign::safety::PANICKED,
            };
            let sinks = Sinks {
                records: &mut records,
                status: status.as_mut(),
            };
            let r = cycle::run(&ctx, tr.as_mut(), sinks);
            (r, setup, tr.describe())
        })
        .map_err(|source| SetupError::Thread {
            what: "loop",
            source,
        })
}

/// The result of a loop thread that died outside its own panic handling.
fn failed_result(message: String) -> RunResult {
    let mut r = empty_result();
    r.panicked = Some(Panicked {
        message,
        cycle: 0,
        valves_after: None,
    });
    r
}

/// A run that did nothing (aborted, zero cycles).
fn empty_result() -> RunResult {
    RunResult::nothing()
}
