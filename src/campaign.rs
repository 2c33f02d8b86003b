//! A campaign: runs one after another, each on its own real-time thread with a recorder
//! thread beside it, then the metrics, `summary.json`, `manifest.json` and the tables.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::config::BenchConfig;
use crate::control::Mode;
use crate::metrics::{self, RunMetrics};
use crate::profile::{RunPlan, RunSpec};
use crate::record::{CycleRecord, Phase, StatusSnapshot};
use crate::run::{self, RunContext, RunResult};
use crate::telemetry::{self, TuiMsg};
use crate::transport::{SimTransport, SocketTransport, Transport};

/// How to run a campaign.
#[derive(Debug, Clone)]
pub struct Options {
    pub out: PathBuf,
    pub lockstep: bool,
    pub seed: Option<u64>,
    pub plant: vcan_sim::PlantParams,
    pub config_hash: String,
    pub bench_file: PathBuf,
    /// The operator's screen, if any.
    pub tui: Option<std::sync::mpsc::SyncSender<crate::telemetry::TuiMsg>>,
    /// The operator's requests (the TUI's keys) for the runs of this campaign.
    pub requests: std::sync::Arc<run::Requests>,
}

/// One run's entry in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SummaryEntry {
    pub index: usize,
    pub name: String,
    pub disturbance: String,
    pub amplitude_mm: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub mode: Mode,
    pub plant_overrides: std::collections::BTreeMap<String, f64>,
    pub outcome: String,
    pub reason: Option<String>,
    pub mean_abs_error_n: f64,
    pub peak_abs_error_n: f64,
    pub mean_enhancement_pct: Option<f64>,
    pub peak_enhancement_pct: Option<f64>,
    pub paper_mean_pct: Option<f64>,
    pub paper_peak_pct: Option<f64>,
    pub csv: String,
    #[serde(rename = "loop")]
    pub loop_stats: LoopStats,
}

/// Loop statistics of one run.
#[derive(Debug, Clone, Serialize)]
pub struct LoopStats {
    pub cycles: u64,
    pub lateness_us: crate::stats::TimingSummary,
    pub compute_us: crate::stats::TimingSummary,
    pub overruns: u64,
    pub missing_frames: std::collections::BTreeMap<&'static str, u64>,
    pub late_frames: std::collections::BTreeMap<&'static str, u64>,
    pub rejected_frames: drivers::router::RejectCounters,
    pub bus: Vec<drivers::BusCounters>,
    pub cycles_detection_to_safe_command: Option<u64>,
    pub cycles_detection_to_nmt_stop: Option<u64>,
}

/// What the whole campaign produced.
pub struct Outcome {
    pub entries: Vec<SummaryEntry>,
    pub completed: bool,
    pub reason: Option<String>,
}

fn make_transport(
    cfg: &BenchConfig,
    spec: &RunSpec,
    opts: &Options,
    seed: u64,
) -> Result<Box<dyn Transport>, String> {
    if cfg.bus.is_sim() {
        let mut plant = opts.plant;
        for (k, f) in &spec.plant_overrides {
            plant.scale(k, *f)?;
        }
        let ecfg = vcan_sim::EmulatorConfig {
            nodes: cfg.nodes,
            bus_map: cfg.bus_map(),
            period_s: cfg.period_s(),
            heartbeat_period_s: 0.1,
            controller_heartbeat_timeout_s: cfg.timeouts.heartbeat_timeout_s,
            lockstep: true,
        };
        let faults = vcan_sim::faults::FaultSchedule {
            faults: spec.faults.clone(),
        };
        let emu = vcan_sim::Emulator::new(plant, ecfg, seed, faults);
        Ok(Box::new(SimTransport::new(
            emu,
            cfg.bus_count(),
            cfg.bus.fd,
        )))
    } else {
        let t = SocketTransport::open(
            &cfg.bus.interfaces,
            cfg.bus.fd,
            drivers::socketcan_bus::RxFilter::Masks(drivers::nodes::NodeIds::controller_rx_masks()),
        )
        .map_err(|e| format!("cannot open {}: {e}", cfg.bus.interfaces.join(",")))?;
        Ok(Box::new(t))
    }
}

/// The CSV header, in `CycleRecord` field order.
const CSV_HEADER: &[&str] = &[
    "cycle",
    "time_s",
    "phase",
    "window",
    "force_ref_n",
    "force_n",
    "force_error_n",
    "x_d_ref_m",
    "x_d_m",
    "x_t_m",
    "p_a_t_pa",
    "p_b_t_pa",
    "p_a_d_pa",
    "p_b_d_pa",
    "p_s_pa",
    "u_t_v",
    "u_d_v",
    "u_pid_v",
    "u_cf1_v",
    "u_cf2_v",
    "u_ff_v",
    "kp_gain",
    "k_adapt_pa",
    "lateness_us",
    "limit_tripped",
    "missing_frames",
];

/// Runs every run of `plan`; stops the campaign at the first aborted run.
pub fn run_campaign(
    plan: &RunPlan,
    cfg: &BenchConfig,
    opts: &Options,
    on_run: &mut dyn FnMut(usize, &SummaryEntry),
) -> Result<Outcome, String> {
    fs::create_dir_all(&opts.out)
        .map_err(|e| format!("cannot create --out {}: {e}", opts.out.display()))?;
    probe_writable(&opts.out)?;
    let started = utc_now();
    // Space for the manifest is taken before the first run, so that a disk that fills up
    // during the campaign still gets the manifest with the reason.
    let manifest_path = opts.out.join("manifest.json");
    reserve(&manifest_path, MANIFEST_RESERVE)?;
    let mut results: Vec<(RunSpec, RunResult, RunMetrics, String)> = Vec::new();
    let mut manifest_runs = Vec::new();
    let mut entries = Vec::new();
    let mut campaign_reason = None;
    let mut warned: Vec<String> = Vec::new();
    for spec in &plan.runs {
        let seed = opts
            .seed
            .unwrap_or(spec.seed)
            .wrapping_add(spec.repetition as u64);
        let mut tr = make_transport(cfg, spec, opts, seed)?;
        let csv_name = format!("run-{:03}-{}.csv", spec.index, spec.name);
        let csv_path = opts.out.join(&csv_name);
        let (mut prod, cons) = rtrb::RingBuffer::<CycleRecord>::new(1 << 16);
        let (mut status_prod, status_cons) = rtrb::RingBuffer::<StatusSnapshot>::new(256);
        let with_status = opts.tui.is_some();
        let expected_s = crate::reference::Trajectory::new(&spec.disturbance)
            .map_or(0.0, |t| t.duration_s())
            + spec.settle_s
            + spec.preload_s
            + cfg.sequence.ramp_s
            + cfg.sequence.taper_s;
        telemetry::send(
            &opts.tui,
            TuiMsg::RunStarted {
                index: spec.index,
                expected_s,
            },
        );
        let writer_failed = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let writer = spawn_recorder(
            csv_path.clone(),
            cons,
            status_cons,
            opts.tui.clone(),
            writer_failed.clone(),
        )?;
        let requests = opts.requests.clone();
        let ctx_cfg = cfg.clone();
        let ctx_spec = spec.clone();
        let limits = plan.limits.clone();
        let lockstep = opts.lockstep;
        let rt_cfg = cfg.loop_.clone();
        let map = cfg.bus_map();
        let handle = std::thread::Builder::new()
            .name("hivc-rt".into())
            .spawn(move || {
                let setup = if lockstep {
                    crate::rt::RtSetup::default()
                } else {
                    crate::rt::setup(rt_cfg.priority, rt_cfg.cpu, rt_cfg.mlock)
                };
                let ctx = RunContext {
                    cfg: &ctx_cfg,
                    spec: &ctx_spec,
                    limits: &limits,
                    lockstep,
                    map,
                    requests: &requests,
                    writer_failed: &writer_failed,
                };
                let r = run::run(
                    &ctx,
                    tr.as_mut(),
                    &mut prod,
                    with_status.then_some(&mut status_prod),
                );
                (r, setup, tr.describe())
            })
            .map_err(|e| format!("cannot start the loop thread: {e}"))?;
        let joined = handle.join();
        let (metrics, writer_error) = match writer.join() {
            Ok(Ok(m)) => (m, None),
            Ok(Err(e)) => (
                RunMetrics::default(),
                Some(format!("the log writer failed: {e}")),
            ),
            Err(_) => (
                RunMetrics::default(),
                Some("the log writer panicked".to_string()),
            ),
        };
        let (res, setup, bus_desc) = match joined {
            Ok(x) => x,
            Err(_) => {
                campaign_reason = Some(format!(
                    "run {} ({}): the loop thread panicked; the panic hook commanded the valves safe; log kept up to the panic",
                    spec.index, spec.name
                ));
                break;
            }
        };
        opts.requests
            .skip
            .store(false, std::sync::atomic::Ordering::Relaxed);
        let mut res = res;
        if let Some(e) = &writer_error {
            res.completed = false;
            res.skipped = false;
            res.reason = Some(e.clone());
        }
        for w in &setup.warnings {
            // warn once per campaign, not once per run
            if !warned.contains(w) {
                eprintln!("warning: {w}");
                warned.push(w.clone());
            }
        }
        manifest_runs.push(serde_json::json!({
            "index": spec.index, "name": spec.name, "csv": csv_name, "mode": spec.mode, "seed": seed,
            "disturbance": spec.disturbance, "plant_overrides": spec.plant_overrides, "faults": spec.faults,
            "outcome": outcome_name(&res), "reason": res.reason,
            "trip": res.trip, "indications": res.indications, "bus": bus_desc, "rt": setup,
        }));
        let completed = res.completed || res.skipped;
        let reason = res.reason.clone();
        results.push((spec.clone(), res, metrics, csv_name));
        entries = summarize(&results);
        on_run(spec.index, entries.last().expect("entry"));
        telemetry::send(
            &opts.tui,
            TuiMsg::RunFinished(Box::new(entries.last().expect("entry").clone())),
        );
        let summary = write_json(
            &opts.out.join("summary.json"),
            &serde_json::json!({ "profile": plan.name, "runs": entries }),
        );
        if !completed {
            campaign_reason = Some(format!(
                "run {} ({}): {}",
                spec.index,
                spec.name,
                reason.unwrap_or_default()
            ));
        }
        if let Err(e) = summary {
            let first = campaign_reason
                .take()
                .map(|r| format!("{r}; "))
                .unwrap_or_default();
            campaign_reason = Some(format!("{first}cannot write the summary: {e}"));
        }
        if campaign_reason.is_some() {
            break;
        }
    }
    let completed = campaign_reason.is_none();
    let manifest = serde_json::json!({
        "profile": plan.name, "profile_file": plan.file, "description": plan.description,
        "bench_file": opts.bench_file, "config_sha256": opts.config_hash,
        "version": env!("CARGO_PKG_VERSION"), "bus": if cfg.bus.is_sim() { "sim".to_string() } else { cfg.bus.interfaces.join(",") },
        "clock": if opts.lockstep { "lockstep" } else { "realtime" }, "seed": opts.seed.unwrap_or(plan.seed),
        "start_utc": started, "end_utc": utc_now(),
        "outcome": if completed { "completed" } else { "aborted" }, "reason": campaign_reason,
        "limits": plan.limits, "plant": opts.plant, "runs": manifest_runs,
    });
    write_reserved(&manifest_path, &manifest)?;
    telemetry::send(
        &opts.tui,
        TuiMsg::CampaignDone {
            completed,
            reason: campaign_reason.clone(),
            out: opts.out.display().to_string(),
        },
    );
    Ok(Outcome {
        entries,
        completed,
        reason: campaign_reason,
    })
}

fn outcome_name(r: &RunResult) -> &'static str {
    if r.completed {
        "completed"
    } else if r.skipped {
        "skipped"
    } else {
        "aborted"
    }
}

fn summarize(results: &[(RunSpec, RunResult, RunMetrics, String)]) -> Vec<SummaryEntry> {
    results
        .iter()
        .map(|(spec, res, m, csv)| {
            let baseline = results.iter().find(|(s, r, _, _)| {
                s.mode == Mode::None && r.completed && s.condition_key() == spec.condition_key()
            });
            let (mean_pct, peak_pct) = match baseline {
                Some((_, _, b, _)) if spec.mode != Mode::None => (
                    Some(metrics::enhancement_pct(
                        b.mean_abs_error_n,
                        m.mean_abs_error_n,
                    )),
                    Some(metrics::enhancement_pct(
                        b.peak_abs_error_n,
                        m.peak_abs_error_n,
                    )),
                ),
                _ => (None, None),
            };
            let names = drivers::nodes::Device::ALL;
            SummaryEntry {
                index: spec.index,
                name: spec.name.clone(),
                disturbance: spec.disturbance.kind().to_string(),
                amplitude_mm: spec.disturbance.amplitude_mm(),
                frequency_hz: match spec.disturbance {
                    crate::reference::Disturbance::Sine { frequency_hz, .. } => Some(frequency_hz),
                    _ => None,
                },
                mode: spec.mode,
                plant_overrides: spec.plant_overrides.clone(),
                outcome: outcome_name(res).into(),
                reason: res.reason.clone(),
                mean_abs_error_n: m.mean_abs_error_n,
                peak_abs_error_n: m.peak_abs_error_n,
                mean_enhancement_pct: mean_pct,
                peak_enhancement_pct: peak_pct,
                paper_mean_pct: spec.paper.and_then(|p| p.mean_pct),
                paper_peak_pct: spec.paper.and_then(|p| p.peak_pct),
                csv: csv.clone(),
                loop_stats: LoopStats {
                    cycles: res.cycles,
                    lateness_us: res.lateness,
                    compute_us: res.compute,
                    overruns: res.overruns,
                    missing_frames: names
                        .iter()
                        .zip(res.missing_frames)
                        .map(|(d, n)| (d.name(), n))
                        .collect(),
                    late_frames: names
                        .iter()
                        .zip(res.late_frames)
                        .map(|(d, n)| (d.name(), n))
                        .collect(),
                    rejected_frames: res.rejected,
                    bus: res.bus.clone(),
                    cycles_detection_to_safe_command: res.cycles_detection_to_safe_command,
                    cycles_detection_to_nmt_stop: res.cycles_detection_to_nmt_stop,
                },
            }
        })
        .collect()
}

/// The recorder: drains the ring into the CSV (flushed at the end, and on every abort) and
/// accumulates the window metrics. It runs at normal priority.
fn spawn_recorder(
    path: PathBuf,
    mut cons: rtrb::Consumer<CycleRecord>,
    mut status: rtrb::Consumer<StatusSnapshot>,
    tui: Option<std::sync::mpsc::SyncSender<TuiMsg>>,
    writer_failed: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> Result<std::thread::JoinHandle<Result<RunMetrics, String>>, String> {
    let file =
        fs::File::create(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    std::thread::Builder::new()
        .name("hivc-recorder".into())
        .spawn(move || {
            let fail = |e: String| {
                writer_failed.store(true, std::sync::atomic::Ordering::Relaxed);
                e
            };
            let mut w = csv::WriterBuilder::new()
                .has_headers(false)
                .from_writer(std::io::BufWriter::with_capacity(1 << 20, file));
            w.write_record(CSV_HEADER)
                .map_err(|e| fail(e.to_string()))?;
            let mut acc = metrics::Accumulator::default();
            let forward = |r: &CycleRecord,
                           acc: &metrics::Accumulator,
                           status: &mut rtrb::Consumer<StatusSnapshot>| {
                if tui.is_some() {
                    while let Ok(st) = status.pop() {
                        telemetry::send(&tui, TuiMsg::Status(st));
                    }
                    if r.cycle.is_multiple_of(telemetry::SAMPLE_EVERY) || r.phase == Phase::Done {
                        telemetry::send(
                            &tui,
                            TuiMsg::Sample {
                                rec: *r,
                                running: acc.finish(),
                            },
                        );
                    }
                }
            };
            loop {
                match cons.pop() {
                    Ok(r) => {
                        acc.add(&r);
                        w.serialize(r)
                            .map_err(|e| fail(format!("{}: {e}", path.display())))?;
                        forward(&r, &acc, &mut status);
                        if r.phase == Phase::Done {
                            break;
                        }
                    }
                    Err(_) if cons.is_abandoned() => {
                        // the loop ended without a Done record (panic): keep what is left
                        while let Ok(r) = cons.pop() {
                            acc.add(&r);
                            w.serialize(r).map_err(|e| fail(e.to_string()))?;
                        }
                        break;
                    }
                    Err(_) => std::thread::sleep(std::time::Duration::from_micros(200)),
                }
            }
            w.flush()
                .map_err(|e| fail(format!("{}: {e}", path.display())))?;
            w.into_inner()
                .map_err(|e| fail(e.to_string()))?
                .get_ref()
                .sync_all()
                .map_err(|e| fail(e.to_string()))?;
            Ok(acc.finish())
        })
        .map_err(|e| format!("cannot start the recorder: {e}"))
}

/// Creates `--out` and proves it writable (1 MiB probe): read-only or full disks are found
/// before anything moves.
pub fn check_out_dir(dir: &Path) -> Result<(), String> {
    fs::create_dir_all(dir).map_err(|e| format!("cannot create --out {}: {e}", dir.display()))?;
    probe_writable(dir)
}

/// Fails early when `--out` cannot be written (read-only, full disk).
fn probe_writable(dir: &Path) -> Result<(), String> {
    let probe = dir.join(".write-probe");
    let r = fs::File::create(&probe)
        .and_then(|mut f| f.write_all(&[0u8; 1 << 20]).and_then(|_| f.sync_all()));
    let _ = fs::remove_file(&probe);
    r.map_err(|e| {
        format!(
            "--out {} is not writable (or the disk is full): {e}",
            dir.display()
        )
    })
}

/// Bytes set aside for `manifest.json`.
const MANIFEST_RESERVE: usize = 1 << 20;

/// Fills `path` with `bytes` of JSON whitespace after a placeholder object.
fn reserve(path: &Path, bytes: usize) -> Result<(), String> {
    let mut text = b"{\"outcome\": \"running\"}\n".to_vec();
    text.resize(bytes, b' ');
    fs::write(path, &text)
        .and_then(|_| fs::File::open(path)?.sync_all())
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Writes `v` over the reserved file in place (no new space needed), padding the rest with
/// whitespace; JSON readers ignore trailing whitespace.
fn write_reserved(path: &Path, v: &serde_json::Value) -> Result<(), String> {
    use std::io::{Seek, SeekFrom};
    let text = serde_json::to_string_pretty(v).map_err(|e| e.to_string())? + "\n";
    let len = fs::metadata(path).map(|m| m.len() as usize).unwrap_or(0);
    if text.len() > len {
        return write_json(path, v);
    }
    let mut f = fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut buf = text.into_bytes();
    buf.resize(len, b' ');
    f.seek(SeekFrom::Start(0))
        .and_then(|_| f.write_all(&buf))
        .and_then(|_| f.sync_all())
        .map_err(|e| format!("{}: {e}", path.display()))
}

fn write_json(path: &Path, v: &serde_json::Value) -> Result<(), String> {
    let text = serde_json::to_string_pretty(v).map_err(|e| e.to_string())?;
    let tmp = path.with_extension("json.tmp");
    fs::write(&tmp, text + "\n")
        .and_then(|_| fs::rename(&tmp, path))
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// UTC now as `YYYY-MM-DDTHH:MM:SSZ` (civil-from-days, no time-zone database needed).
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}
