//! `hivc-bench tui --replay DIR`: a past campaign on the operator's screen. The folder's own
//! copies of its inputs give the queue; each run's log is played back as the loop fed the
//! screen (every `SAMPLE_EVERY`-th record) at `speed` × bench time; every result is the one
//! recorded in summary.json, never recomputed. Nothing moves and nothing is written.

use std::path::{Path, PathBuf};

use serde_json::Value;

use super::state::{ReplayInfo, TuiState};
use crate::analysis::metrics::RunMetrics;
use crate::campaign::telemetry::{SAMPLE_EVERY, TuiMsg};
use crate::rt::cycle::Outcome;
use crate::rt::record::{CycleRecord, Phase};

/// One recorded run: what summary.json says of it.
#[derive(Debug, Clone)]
struct Recorded {
    index: usize,
    outcome: Outcome,
    valid: bool,
    mean_abs_error_n: Option<f64>,
    peak_abs_error_n: Option<f64>,
    /// The recorded enhancement (mean, peak %).
    pct: Option<(f64, f64)>,
    csv: Option<String>,
}

/// The playback: the runs in order, the one playing and its records.
#[derive(Debug)]
pub struct Replay {
    dir: PathBuf,
    runs: Vec<Recorded>,
    /// The run playing (its place in `runs`); `runs.len()` when every run was shown.
    at: usize,
    records: Vec<CycleRecord>,
    next: usize,
    bench_s: f64,
    running: RunMetrics,
    window_sum: f64,
    completed: bool,
}

/// Why a folder cannot be replayed.
fn bad(dir: &Path, what: &str) -> String {
    format!("{}: cannot replay: {what}", dir.display())
}

fn read_json(dir: &Path, name: &str) -> Result<Value, String> {
    let text = bench_config::fsio::read_text(&dir.join(name), bench_config::fsio::Kind::Summary)
        .map_err(|e| bad(dir, &e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| bad(dir, &format!("{name}: {e}")))
}

fn outcome_of(v: &Value) -> Outcome {
    serde_json::from_value(v.clone()).unwrap_or(Outcome::Aborted)
}

/// The campaign of `dir`: its plan and bench from the folder's copies of its inputs, the
/// screen's state with the replay's words, and the playback.
pub fn open(
    dir: &Path,
    speed: f64,
) -> Result<
    (
        crate::plan::profile::RunPlan,
        bench_config::BenchConfig,
        Replay,
        ReplayInfo,
    ),
    String,
> {
    let manifest = read_json(dir, "manifest.json")?;
    let summary = read_json(dir, "summary.json")?;
    let copy = |role: &str| -> Result<PathBuf, String> {
        crate::output::inputs::kept_copy(&manifest, dir, role)
            .ok_or_else(|| bad(dir, &format!("the manifest names no copy of its {role}")))
    };
    let request = crate::plan::inputs::Request {
        profile: copy("profile")?,
        bench: crate::plan::inputs::Source::File(copy("bench")?),
        plant: crate::plan::inputs::Source::File(copy("plant")?),
        bus: Some("sim".into()),
        shard: None,
        seed: manifest["seed"].as_u64(),
        lockstep: Some(true),
    };
    let p = crate::plan::inputs::prepare(&request).map_err(|e| bad(dir, &e.to_string()))?;
    let runs = summary["runs"]
        .as_array()
        .ok_or_else(|| bad(dir, "summary.json has no runs"))?
        .iter()
        .filter_map(|r| {
            Some(Recorded {
                index: r["index"].as_u64()? as usize,
                outcome: outcome_of(&r["outcome"]),
                valid: r["valid"] == true,
                mean_abs_error_n: r["mean_abs_error_n"].as_f64(),
                peak_abs_error_n: r["peak_abs_error_n"].as_f64(),
                pct: r["mean_enhancement_pct"]
                    .as_f64()
                    .zip(r["peak_enhancement_pct"].as_f64()),
                csv: r["csv"].as_str().map(str::to_string),
            })
        })
        .collect();
    let info = ReplayInfo {
        dir: dir.display().to_string(),
        speed,
        paused: false,
        outcome: manifest["outcome"].as_str().unwrap_or("?").to_string(),
        reason_text: manifest["reason_text"].as_str().map(str::to_string),
        unplayable: Vec::new(),
    };
    let replay = Replay {
        dir: dir.to_path_buf(),
        runs,
        at: 0,
        records: Vec::new(),
        next: 0,
        bench_s: 0.0,
        running: RunMetrics::default(),
        window_sum: 0.0,
        completed: manifest["outcome"] == "completed",
    };
    Ok((p.plan, p.cfg, replay, info))
}

impl Replay {
    /// Plays `dt_s` more bench seconds into `s` (the shell multiplies wall time by the speed).
    pub fn advance(&mut self, dt_s: f64, s: &mut TuiState) {
        if self.at > self.runs.len() {
            return;
        }
        if !s.started {
            s.started = true;
            self.start(s);
        }
        self.bench_s += dt_s;
        while self.at < self.runs.len() {
            while let Some(r) = self.records.get(self.next).copied() {
                if r.time_s > self.bench_s {
                    return;
                }
                self.next += 1;
                self.sample(r, s);
            }
            self.finish(s);
            self.at += 1;
            self.start(s);
        }
        if self.at == self.runs.len() {
            self.at += 1;
            s.apply(TuiMsg::CampaignDone {
                completed: self.completed,
                reason: None,
                out: self.dir.display().to_string(),
            });
        }
    }

    /// Skips the rest of the run playing (`n`).
    pub fn skip(&mut self, s: &mut TuiState) {
        if let Some(last) = self.records.last() {
            self.bench_s = last.time_s;
        }
        self.advance(0.0, s);
    }

    fn start(&mut self, s: &mut TuiState) {
        let Some(run) = self.runs.get(self.at) else {
            return;
        };
        let read = run.csv.as_deref().map(|c| records(&self.dir, c));
        let (records, unplayable) = match read {
            None => (Vec::new(), None),
            Some(Ok(r)) if r.is_empty() => (r, Some("its log has no rows".to_string())),
            Some(Ok(r)) => (r, None),
            Some(Err(e)) => (Vec::new(), Some(e)),
        };
        self.records = records;
        if let (Some(why), Some(info)) = (unplayable, s.replay.as_mut()) {
            info.unplayable.push((run.index, why));
        }
        self.next = 0;
        self.bench_s = 0.0;
        self.running = RunMetrics::default();
        self.window_sum = 0.0;
        let expected_s = s.queued(run.index).map_or(0.0, |q| q.planned_s);
        s.apply(TuiMsg::RunStarted {
            index: run.index,
            expected_s,
        });
    }

    fn sample(&mut self, rec: CycleRecord, s: &mut TuiState) {
        if rec.window {
            let e = rec.force_error_n.abs();
            self.window_sum += e;
            self.running.samples += 1;
            self.running.mean_abs_error_n = self.window_sum / self.running.samples as f64;
            self.running.peak_abs_error_n = self.running.peak_abs_error_n.max(e);
        }
        s.apply(TuiMsg::Sample {
            rec,
            running: self.running,
        });
    }

    fn finish(&self, s: &mut TuiState) {
        if let Some(r) = self.runs.get(self.at) {
            s.finish_run(
                r.index,
                r.outcome,
                r.valid,
                r.mean_abs_error_n.zip(r.peak_abs_error_n),
            );
            s.record_pct(r.index, r.pct);
        }
    }
}

/// A run log's records as the screen got them (every `SAMPLE_EVERY`-th); a value that does
/// not read is 0, a row of another width is left out.
fn records(dir: &Path, name: &str) -> Result<Vec<CycleRecord>, String> {
    use std::io::{BufRead, Read};
    if !crate::output::outdir::stays_inside(name) {
        return Err(format!("{name}: not a log of the folder"));
    }
    use bench_config::fsio::Kind;
    let file = bench_config::fsio::open_inside(&dir.join(name), Kind::RunLog)
        .map_err(|e| e.to_string())?;
    // streamed line by line, the decompressed text capped as the file is (a gzip stream can
    // hold far more than its size): only every SAMPLE_EVERY-th row is kept
    let stream: Box<dyn std::io::Read> = if name.ends_with(".gz") {
        Box::new(flate2::read::MultiGzDecoder::new(file).take(Kind::RunLog.cap_bytes()))
    } else {
        Box::new(file)
    };
    // a log cut by a kill or a full disk plays up to its cut
    let mut lines = std::io::BufReader::new(stream)
        .split(b'\n')
        .map_while(Result::ok)
        .map(|l| {
            String::from_utf8_lossy(&l)
                .trim_end_matches('\r')
                .to_string()
        });
    let header_line = lines.next().unwrap_or_default();
    let header: Vec<&str> = header_line.split(',').collect();
    Ok(lines
        .step_by(SAMPLE_EVERY as usize)
        .filter_map(|l| record(&header, &l))
        .collect())
}

/// One CSV row as a record.
fn record(header: &[&str], line: &str) -> Option<CycleRecord> {
    let fields: Vec<&str> = line.split(',').collect();
    if fields.len() != header.len() {
        return None;
    }
    let mut r = CycleRecord::filled(0.0);
    for (name, v) in header.iter().zip(fields) {
        let x = v.parse::<f64>().unwrap_or(0.0);
        match *name {
            "cycle" => r.cycle = v.parse().unwrap_or(0),
            "time_s" => r.time_s = x,
            "phase" => r.phase = serde_json::from_value(Value::from(v)).unwrap_or(Phase::Done),
            "window" => r.window = v == "true",
            "limit_tripped" => r.limit_tripped = serde_json::from_value(Value::from(v)).ok(),
            _ => set_number(&mut r, name, x),
        }
    }
    Some(r)
}

/// The numeric column `name` of a record.
fn set_number(r: &mut CycleRecord, name: &str, x: f64) {
    let field = match name {
        "force_ref_n" => &mut r.force_ref_n,
        "force_n" => &mut r.force_n,
        "force_error_n" => &mut r.force_error_n,
        "x_d_ref_m" => &mut r.x_d_ref_m,
        "x_d_m" => &mut r.x_d_m,
        "x_t_m" => &mut r.x_t_m,
        "p_a_t_pa" => &mut r.p_a_t_pa,
        "p_b_t_pa" => &mut r.p_b_t_pa,
        "p_a_d_pa" => &mut r.p_a_d_pa,
        "p_b_d_pa" => &mut r.p_b_d_pa,
        "p_s_pa" => &mut r.p_s_pa,
        "u_t_v" => &mut r.u_t_v,
        "u_d_v" => &mut r.u_d_v,
        "u_pid_v" => &mut r.u_pid_v,
        "u_cf1_v" => &mut r.u_cf1_v,
        "u_cf2_v" => &mut r.u_cf2_v,
        "u_ff_v" => &mut r.u_ff_v,
        "kp_gain" => &mut r.kp_gain,
        "k_adapt_pa" => &mut r.k_adapt_pa,
        "lateness_us" => &mut r.lateness_us,
        "missing_frames" => {
            r.missing_frames = x as u32;
            return;
        }
        "missed_periods" => {
            r.missed_periods = x as u32;
            return;
        }
        _ => return,
    };
    *field = x;
}
