//! The screen's state: plain data, updated by `apply` from telemetry messages. The view is a
//! pure function of it (`view.rs`), so layouts are tested on ratatui's TestBackend.

use std::collections::VecDeque;

use crate::analysis::metrics::{RunMetrics, enhancement_pct};
use crate::campaign::telemetry::TuiMsg;
use crate::output::manifest::CampaignReason;
use crate::output::summary::SummaryEntry;
use crate::plan::profile::{PaperRef, RunPlan};
use crate::rt::control::Mode;
use crate::rt::cycle::Outcome;
use crate::rt::record::{CycleRecord, StatusSnapshot};
use crate::rt::trip::Cause;

/// One run of the queue.
#[derive(Debug, Clone)]
pub struct QueuedRun {
    /// The run's number in the campaign (from 1, as everywhere).
    pub index: usize,
    pub name: String,
    pub mode: Mode,
    pub condition: String,
    pub label: String,
    pub paper: Option<PaperRef>,
    pub outcome: Option<Outcome>,
    /// The run's metrics count (completed, never held, whole window).
    pub valid: bool,
    pub result: Option<(f64, f64)>,
    /// The enhancement (mean, peak %) a replayed campaign recorded: shown as it is, not
    /// computed again from the |e| values.
    pub recorded_pct: Option<(f64, f64)>,
    /// Its nominal bench time (no timeouts, no holds).
    pub planned_s: f64,
    /// Bench time it played once it ended (less than planned when skipped or ended early,
    /// 0 when left out): the ETA's pace counts only what was played.
    pub played_s: f64,
}

/// How far the campaign is: bench time done and planned, and the wall time still to go at
/// the pace so far (none before any bench time has passed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub bench_done_s: f64,
    pub bench_total_s: f64,
    pub eta_s: Option<f64>,
}

/// What the replay shows and where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayInfo {
    pub dir: String,
    pub speed: f64,
    pub paused: bool,
    /// The manifest's outcome and reason, in its words.
    pub outcome: String,
    pub reason_text: Option<String>,
    /// Runs whose log could not be played (missing, unreadable, damaged, no rows), said at
    /// the end instead of being skipped in silence.
    pub unplayable: Vec<(usize, String)>,
}

/// The run in progress.
#[derive(Debug, Clone)]
pub struct Current {
    pub index: usize,
    pub expected_s: f64,
    pub running: RunMetrics,
    pub last: Option<CycleRecord>,
}

/// A run the operator held ended at `timeouts.max_hold_s`; the campaign waits for their
/// word (Space: continue, n: skip the next run, q: quit).
#[derive(Debug, Clone, PartialEq)]
pub struct Waiting {
    pub held_index: usize,
    pub held_name: String,
    pub held_s: f64,
    pub next_index: usize,
    pub next_name: String,
}

/// How a campaign on the screen ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndState {
    Completed,
    EStopped,
    /// The operator quit (a safe stop of the live run, or before the next one).
    Quit,
    /// A trip, a fault, a signal or a failed write ended it.
    Aborted,
}

impl EndState {
    pub fn words(self) -> &'static str {
        match self {
            EndState::Completed => "campaign completed",
            EndState::EStopped => "campaign e-stopped",
            EndState::Quit => "campaign quit by the operator",
            EndState::Aborted => "campaign aborted",
        }
    }
}

/// Everything the screen shows.
#[derive(Debug, Clone)]
pub struct TuiState {
    pub profile: String,
    pub queue: Vec<QueuedRun>,
    pub modes: Vec<Mode>,
    pub conditions: Vec<(String, String)>,
    pub started: bool,
    pub current: Option<Current>,
    pub history: VecDeque<CycleRecord>,
    pub window_s: f64,
    pub status: Option<StatusSnapshot>,
    prev_status: Option<StatusSnapshot>,
    pub bus_fps: [f64; 2],
    /// Measured load per bus (%), from the worst-case bits the controller saw.
    pub bus_load_pct: [f64; 2],
    pub bitrate_bps: f64,
    pub done: Option<(bool, Option<CampaignReason>, String)>,
    pub estop: bool,
    pub confirm_quit: bool,
    pub show_help: bool,
    pub charts_on_small: bool,
    /// Wall seconds since the operator started the campaign (the shell sets it).
    pub wall_s: f64,
    /// The campaign's limit detectors (for the limits panel).
    pub limits: bench_config::Limits,
    /// Seconds the run in progress has been held (all its holds), from the loop's status.
    pub held_s: f64,
    /// `timeouts.max_hold_s`: where the operator's hold ends the run.
    pub max_hold_s: f64,
    /// The campaign waits for the operator after a held run.
    pub waiting: Option<Waiting>,
    /// A past campaign played back (`tui --replay`), not a bench.
    pub replay: Option<ReplayInfo>,
}

const HISTORY_MAX: usize = 4000;

impl TuiState {
    /// A screen for `plan`, before the start.
    pub fn new(plan: &RunPlan, cfg: &bench_config::BenchConfig) -> Self {
        let bitrate_bps = cfg.bus().bitrate_bps;
        let mut modes = Vec::new();
        let mut conditions: Vec<(String, String)> = Vec::new();
        let queue = plan
            .runs
            .iter()
            .map(|r| {
                if !modes.contains(&r.mode) {
                    modes.push(r.mode);
                }
                let cond = r.condition.to_string();
                let label = r
                    .name
                    .trim_end_matches(&format!("-{}", r.mode.name()))
                    .to_string();
                let mut label = label.replace(&format!("-{}-", r.mode.name()), "-");
                // a repetition's row says which it is (they were identical rows)
                if r.repetition > 1 {
                    label += &format!(" rep {}", r.repetition);
                }
                if !conditions.iter().any(|c| c.0 == cond) {
                    conditions.push((cond.clone(), label.clone()));
                }
                QueuedRun {
                    index: r.index,
                    name: r.name.clone(),
                    mode: r.mode,
                    condition: cond,
                    label,
                    paper: r.paper,
                    outcome: None,
                    valid: false,
                    result: None,
                    recorded_pct: None,
                    planned_s: crate::campaign::progress::planned_s(r),
                    played_s: 0.0,
                }
            })
            .collect();
        Self {
            profile: plan.name.clone(),
            queue,
            modes,
            conditions,
            started: false,
            current: None,
            history: VecDeque::with_capacity(HISTORY_MAX),
            window_s: 4.0,
            status: None,
            prev_status: None,
            bus_fps: [0.0; 2],
            bus_load_pct: [0.0; 2],
            bitrate_bps,
            done: None,
            estop: false,
            confirm_quit: false,
            show_help: false,
            charts_on_small: false,
            wall_s: 0.0,
            limits: plan.limits,
            held_s: 0.0,
            max_hold_s: cfg.timeouts().max_hold_s,
            waiting: None,
            replay: None,
        }
    }

    /// Bench time done and planned, and the wall time still to go at the pace so far.
    pub fn progress(&self) -> Progress {
        let total: f64 = self.queue.iter().map(|q| q.planned_s).sum();
        let ended = self.queue.iter().filter(|q| q.outcome.is_some());
        let finished: f64 = ended.clone().map(|q| q.planned_s).sum();
        let played: f64 = ended.map(|q| q.played_s).sum();
        let live = self.live_s();
        let done = (finished + live).min(total);
        // the pace is bench time played per wall second: a skipped run's unplayed time is
        // off the total left, not counted as played
        let played = played + live;
        let eta_s = match &self.replay {
            // a replay plays bench time at its fixed speed (a skip jumps it, it is no pace)
            Some(r) if r.speed > 0.0 => Some((total - done).max(0.0) / r.speed),
            _ => (played > 0.0 && self.wall_s > 0.0)
                .then(|| (total - done).max(0.0) * self.wall_s / played),
        };
        Progress {
            bench_done_s: done,
            bench_total_s: total,
            eta_s,
        }
    }

    /// Folds one telemetry message in.
    pub fn apply(&mut self, msg: TuiMsg) {
        match msg {
            TuiMsg::RunStarted {
                index, expected_s, ..
            } => {
                self.current = Some(Current {
                    index,
                    expected_s,
                    running: RunMetrics::default(),
                    last: None,
                });
                self.history.clear();
                self.prev_status = None;
                self.held_s = 0.0;
                self.waiting = None;
            }
            TuiMsg::Sample { rec, running } => {
                if let Some(c) = &mut self.current {
                    c.running = running;
                    c.last = Some(rec);
                }
                if self.history.len() == HISTORY_MAX {
                    self.history.pop_front();
                }
                self.history.push_back(rec);
            }
            TuiMsg::Status(st) => {
                if let Some(p) = self.prev_status
                    && st.cycle > p.cycle
                {
                    let dt = (st.cycle - p.cycle) as f64 / st.rate_hz;
                    if st.holding && p.holding {
                        self.held_s += dt;
                    }
                    for b in 0..2 {
                        let n = st.bus[b].rx_frames + st.bus[b].tx_frames
                            - p.bus[b].rx_frames
                            - p.bus[b].tx_frames;
                        self.bus_fps[b] = n as f64 / dt;
                        self.bus_load_pct[b] =
                            (st.bus[b].bits - p.bus[b].bits) as f64 / dt / self.bitrate_bps * 100.0;
                    }
                }
                self.estop |= st.trip.is_some_and(|t| matches!(t.cause, Cause::Estop(_)));
                self.prev_status = Some(st);
                self.status = Some(st);
            }
            TuiMsg::RunFinished(e) => self.finish(&e),
            TuiMsg::WaitingAfterHold {
                held_index,
                held_name,
                held_s,
                next_index,
                next_name,
            } => {
                self.waiting = Some(Waiting {
                    held_index,
                    held_name,
                    held_s,
                    next_index,
                    next_name,
                });
            }
            TuiMsg::CampaignDone {
                completed,
                reason,
                out,
            } => {
                if let Some(CampaignReason::RunAborted { trip: Some(t), .. }) = &reason
                    && matches!(t.cause, Cause::Estop(_))
                {
                    self.estop = true;
                }
                self.done = Some((completed, reason, out));
                self.current = None;
                self.waiting = None;
            }
        }
    }

    /// Bench time the running run has played (none once it ended).
    fn live_s(&self) -> f64 {
        self.current
            .as_ref()
            .map_or(0.0, |c| match self.queued(c.index) {
                Some(q) if q.outcome.is_none() => c.last.map_or(0.0, |r| r.time_s).min(q.planned_s),
                _ => 0.0,
            })
    }

    fn finish(&mut self, e: &SummaryEntry) {
        let result = e.mean_abs_error_n.zip(e.peak_abs_error_n);
        self.finish_run(e.index, e.outcome, e.valid, result);
    }

    /// Run `index` ended with `outcome`; a valid run's (mean, peak |e|) scores it.
    pub fn finish_run(
        &mut self,
        index: usize,
        outcome: Outcome,
        valid: bool,
        result: Option<(f64, f64)>,
    ) {
        let played_s = match &self.current {
            Some(c) if c.index == index => c.last.map_or(0.0, |r| r.time_s),
            _ => 0.0,
        };
        if let Some(q) = self.queue.iter_mut().find(|q| q.index == index) {
            q.played_s = played_s.min(q.planned_s);
            q.outcome = Some(outcome);
            q.valid = valid;
            if valid {
                q.result = result;
            }
        }
    }

    /// The queued run numbered `index` (from 1).
    pub fn queued(&self, index: usize) -> Option<&QueuedRun> {
        self.queue.iter().find(|q| q.index == index)
    }

    /// A replayed run's recorded enhancement (summary.json's, none when it has none).
    pub fn record_pct(&mut self, index: usize, pct: Option<(f64, f64)>) {
        if let Some(q) = self.queue.iter_mut().find(|q| q.index == index) {
            q.recorded_pct = pct;
        }
    }

    /// The enhancement (mean, peak %) of a finished run against its condition's `none` run
    /// (a replay's: as recorded).
    pub fn ratio(&self, condition: &str, mode: Mode) -> Option<(f64, f64)> {
        if self.replay.is_some() {
            return self
                .queue
                .iter()
                .find(|q| q.condition == condition && q.mode == mode)
                .and_then(|q| q.recorded_pct);
        }
        let (m, p) = self.result(condition, mode)?;
        let (bm, bp) = self.result(condition, Mode::None)?;
        Some((enhancement_pct(bm, m)?, enhancement_pct(bp, p)?))
    }

    fn result(&self, condition: &str, mode: Mode) -> Option<(f64, f64)> {
        self.queue
            .iter()
            .find(|q| q.condition == condition && q.mode == mode)
            .and_then(|q| q.result)
    }

    /// The paper's values for a cell.
    pub fn paper(&self, condition: &str, mode: Mode) -> Option<PaperRef> {
        self.queue
            .iter()
            .find(|q| q.condition == condition && q.mode == mode)
            .and_then(|q| q.paper)
    }

    /// The running ratio of the run in progress against its `none` run, if that is done.
    pub fn running_ratio(&self) -> Option<(f64, f64)> {
        let c = self.current.as_ref()?;
        let q = self.queued(c.index)?;
        let (bm, bp) = self.result(&q.condition, Mode::None)?;
        if q.mode == Mode::None || c.running.samples == 0 {
            return None;
        }
        Some((
            enhancement_pct(bm, c.running.mean_abs_error_n)?,
            enhancement_pct(bp, c.running.peak_abs_error_n)?,
        ))
    }

    /// How the campaign ended, once it has.
    pub fn end_state(&self) -> Option<EndState> {
        use crate::rt::trip::Requester;
        let (completed, reason, _) = self.done.as_ref()?;
        if *completed {
            return Some(EndState::Completed);
        }
        if self.estop {
            return Some(EndState::EStopped);
        }
        let by_operator = match reason {
            Some(CampaignReason::RunAborted { trip: Some(t), .. }) => {
                matches!(t.cause, Cause::StopRequested(Requester::Operator))
            }
            Some(CampaignReason::StoppedBetweenRuns { by, .. }) => *by == Requester::Operator,
            _ => false,
        };
        Some(if by_operator {
            EndState::Quit
        } else {
            EndState::Aborted
        })
    }

    /// Whether a run is live (the loop is moving the bench).
    pub fn live(&self) -> bool {
        self.started && self.done.is_none()
    }
}
