//! Scoring: a run's metrics count only when the run is valid (completed, never held, its
//! whole evaluation window recorded), and a ratio only against a valid `none` run of the
//! same condition. Everything else carries `valid: false`, its reason and no ratio.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::analysis::metrics::enhancement_pct;
use crate::output::runlog::RecorderReport;
use crate::plan::profile::RunSpec;
use crate::rt::control::Mode;
use crate::rt::cycle::{Outcome, RunResult};
use crate::rt::stats::TimingSummary;

/// A finished run with everything measured about it.
#[derive(Debug, Clone)]
pub struct Finished {
    pub spec: RunSpec,
    pub result: RunResult,
    pub report: RecorderReport,
    /// The run's CSV in the folder (none with `--csv none`).
    pub csv: Option<String>,
}

/// Why a run's metrics do not count.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Invalid {
    Aborted,
    Skipped,
    Panicked,
    WriterFailed {
        error: String,
    },
    /// Held (by a limit or the operator) for this many cycles.
    Held {
        cycles: u64,
    },
    /// Held by the operator until `timeouts.max_hold_s`: the run was ended there.
    HeldByOperator {
        held_s: f64,
    },
    /// The recorder saw fewer window cycles than a whole run has.
    WindowIncomplete {
        recorded: u64,
        expected: u64,
    },
    /// The force loop limit-cycled in the window (`analysis::oscillation`).
    Oscillating {
        rms_n: f64,
        floor_n: f64,
        corner_hz: f64,
        from_s: f64,
    },
    /// The `oscillation_rms_n` limit tripped during the run (it may have rung before the
    /// window, or stopped ringing in it): indicated, so the run went on, but not scored.
    OscillationLimit {
        rms_n: f64,
        at_s: f64,
    },
}

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Invalid::Aborted => write!(f, "aborted"),
            Invalid::Skipped => write!(f, "skipped"),
            Invalid::Panicked => write!(f, "the loop panicked"),
            Invalid::WriterFailed { error } => write!(f, "the log writer failed: {error}"),
            Invalid::Held { cycles } => write!(f, "held for {cycles} cycles"),
            Invalid::HeldByOperator { held_s } => write!(
                f,
                "held {held_s:.1} s by the operator (timeouts.max_hold_s): ended there"
            ),
            Invalid::WindowIncomplete { recorded, expected } => {
                write!(
                    f,
                    "window incomplete: {recorded} of {expected} cycles recorded"
                )
            }
            Invalid::Oscillating {
                rms_n,
                floor_n,
                corner_hz,
                from_s,
            } => write!(
                f,
                "oscillating: the force error above {corner_hz:.0} Hz reached {rms_n:.1} N rms from {from_s:.2} s into the window ({floor_n:.1} N at rest)"
            ),
            Invalid::OscillationLimit { rms_n, at_s } => write!(
                f,
                "oscillating: the oscillation_rms_n limit tripped {at_s:.3} s into the run ({rms_n:.1} N rms)"
            ),
        }
    }
}

/// The `none` run a ratio is computed against.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Baseline {
    /// This is a `none` run itself.
    Itself,
    Used {
        index: usize,
    },
    /// No `none` run of this condition (yet).
    Missing,
    /// The `none` run of this condition is not valid.
    Invalid {
        index: usize,
    },
}

/// Loop statistics of one run.
#[derive(Debug, Clone, Serialize)]
pub struct LoopStats {
    pub cycles: u64,
    pub lateness_us: TimingSummary,
    pub compute_us: TimingSummary,
    pub overruns: u64,
    pub missed_periods: u64,
    pub missing_frames: BTreeMap<&'static str, u64>,
    pub late_frames: BTreeMap<&'static str, u64>,
    pub rejected_frames: drivers::router::RejectCounters,
    pub send_errors: [u64; 2],
    pub bus: Vec<drivers::BusCounters>,
    pub cycles_detection_to_safe_command: Option<u64>,
    pub cycles_detection_to_nmt_stop: Option<u64>,
}

/// One run's entry in `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct SummaryEntry {
    pub index: usize,
    pub name: String,
    pub disturbance: String,
    /// The disturbance's label (`chirp-1mm-0.5-3hz`): runs with the same one are compared.
    #[serde(default)]
    pub disturbance_label: String,
    /// SHA-256 of everything that defines the run's condition (the disturbance with all its
    /// fields, the trajectory as played, set-point, settle times, faults, plant factors,
    /// repetition): `compare` pairs two campaigns' runs by it, not by the label.
    pub condition_sha256: String,
    pub amplitude_mm: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub mode: Mode,
    pub repetition: u32,
    pub plant_overrides: BTreeMap<String, f64>,
    /// The force set-point the run held (N, or a sine about an offset).
    pub force_setpoint_n: crate::rt::reference::ForceSetpoint,
    pub outcome: Outcome,
    pub valid: bool,
    pub invalid: Option<Invalid>,
    /// Why the ratios are absent, in the tables' words (empty when they are there).
    pub validity_text: String,
    /// The trip that ended the run, in words.
    pub reason: Option<String>,
    #[serde(serialize_with = "tidy_opt")]
    pub mean_abs_error_n: Option<f64>,
    #[serde(serialize_with = "tidy_opt")]
    pub peak_abs_error_n: Option<f64>,
    /// Peak-to-peak of the smoothed force error over the window's last 100 cycles (a
    /// limit cycle shows here; `metrics::TAIL_CYCLES`).
    #[serde(serialize_with = "tidy_opt")]
    pub tail_pp_n: Option<f64>,
    /// A sine run's dynamic compliance Z_sf at its frequency (lock-in over the window);
    /// none for an invalid run.
    pub compliance: Option<crate::analysis::metrics::Compliance>,
    /// A chirp's or multisine's Z_sf (H1 and coherence per frequency); none for an invalid run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub response: Option<crate::analysis::response::Broadband>,
    /// The evaluation window, in seconds into the disturbance: `[start, end)` (a sine: its
    /// full-amplitude periods after lead-in and transient; a chirp: after its lead-in; a
    /// step: from the step; a ramp or CSV table: all of it).
    #[serde(serialize_with = "tidy_pair")]
    pub window_s: [f64; 2],
    pub window_samples: u64,
    pub baseline: Baseline,
    #[serde(serialize_with = "tidy_opt")]
    pub mean_enhancement_pct: Option<f64>,
    #[serde(serialize_with = "tidy_opt")]
    pub peak_enhancement_pct: Option<f64>,
    pub paper_mean_pct: Option<f64>,
    pub paper_peak_pct: Option<f64>,
    /// The run's CSV in the folder (none with `--csv none`).
    pub csv: Option<String>,
    /// The rows written to it (header not counted): a report tells a log cut at a line
    /// boundary from a whole one by it.
    pub csv_rows: Option<u64>,
    #[serde(rename = "loop")]
    pub loop_stats: LoopStats,
}

/// Why `f`'s metrics do not count, if they do not.
pub fn invalid(f: &Finished) -> Option<Invalid> {
    let r = &f.result;
    if r.panicked.is_some() {
        return Some(Invalid::Panicked);
    }
    if let Some(e) = &f.report.error {
        return Some(Invalid::WriterFailed { error: e.clone() });
    }
    match r.outcome {
        Outcome::Aborted => return Some(Invalid::Aborted),
        Outcome::Skipped => return Some(Invalid::Skipped),
        Outcome::Held => {
            return Some(Invalid::HeldByOperator {
                held_s: r.ending.holds.cycles as f64 * f.spec.timing.ts,
            });
        }
        Outcome::Completed => {}
    }
    if r.ending.holds.cycles > 0 {
        return Some(Invalid::Held {
            cycles: r.ending.holds.cycles,
        });
    }
    let (recorded, expected) = (f.report.metrics.samples, r.window_cycles_expected);
    if recorded != expected || expected == 0 {
        return Some(Invalid::WindowIncomplete { recorded, expected });
    }
    if let Some(o) = f.report.metrics.oscillation {
        return Some(Invalid::Oscillating {
            rms_n: o.rms_n,
            floor_n: o.floor_n,
            corner_hz: o.corner_hz,
            from_s: o.from_s,
        });
    }
    let ringing = bench_config::LimitId::OscillationRmsN;
    r.indications
        .iter()
        .find(|t| t.cause == crate::rt::trip::Cause::Limit { detector: ringing })
        .map(|t| Invalid::OscillationLimit {
            rms_n: t.value,
            at_s: t.cycle as f64 * f.spec.timing.ts,
        })
}

/// Scores every finished run: one pass for the baselines, one for the entries (the whole
/// campaign is scored in time linear in its runs).
pub fn score(runs: &[Finished]) -> Vec<SummaryEntry> {
    let mut scorer = Scorer::default();
    let validity: Vec<Option<Invalid>> = runs.iter().map(invalid).collect();
    for (f, inv) in runs.iter().zip(&validity) {
        scorer.note_baseline(f, inv);
    }
    runs.iter()
        .zip(validity)
        .map(|(f, inv)| scorer.entry_for(f, inv))
        .collect()
}

/// The first `none` run of a condition: what the condition's other runs are scored against.
#[derive(Debug, Clone)]
struct BaselineRun {
    index: usize,
    valid: bool,
    mean_abs_error_n: f64,
    peak_abs_error_n: f64,
}

/// Scores runs one by one as they finish (each in constant time): a run whose `none` run
/// comes later has its baseline `Missing` until `score` is run over the whole campaign.
#[derive(Debug, Default)]
pub struct Scorer {
    /// The condition number (given once at expansion, from the whole condition key) to its
    /// first `none` run.
    baselines: std::collections::HashMap<usize, BaselineRun>,
}

impl Scorer {
    /// Scores `f`, the newest finished run.
    pub fn add(&mut self, f: &Finished) -> SummaryEntry {
        let inv = invalid(f);
        self.note_baseline(f, &inv);
        self.entry_for(f, inv)
    }

    fn note_baseline(&mut self, f: &Finished, inv: &Option<Invalid>) {
        if f.spec.mode == Mode::None {
            let m = f.report.metrics;
            self.baselines
                .entry(f.spec.condition)
                .or_insert(BaselineRun {
                    index: f.spec.index,
                    valid: inv.is_none(),
                    mean_abs_error_n: m.mean_abs_error_n,
                    peak_abs_error_n: m.peak_abs_error_n,
                });
        }
    }

    fn entry_for(&self, f: &Finished, inv: Option<Invalid>) -> SummaryEntry {
        let baseline = if f.spec.mode == Mode::None {
            Baseline::Itself
        } else {
            match self.baselines.get(&f.spec.condition) {
                Some(b) if b.valid => Baseline::Used { index: b.index },
                Some(b) => Baseline::Invalid { index: b.index },
                None => Baseline::Missing,
            }
        };
        let ratios = match (&inv, &baseline) {
            (None, Baseline::Used { .. }) => {
                let b = &self.baselines[&f.spec.condition];
                let m = f.report.metrics;
                (
                    enhancement_pct(b.mean_abs_error_n, m.mean_abs_error_n),
                    enhancement_pct(b.peak_abs_error_n, m.peak_abs_error_n),
                )
            }
            _ => (None, None),
        };
        entry(f, inv, baseline, ratios)
    }
}

fn entry(
    f: &Finished,
    invalid: Option<Invalid>,
    baseline: Baseline,
    (mean_pct, peak_pct): (Option<f64>, Option<f64>),
) -> SummaryEntry {
    let (spec, res, m) = (&f.spec, &f.result, f.report.metrics);
    let names = drivers::nodes::Device::ALL;
    let measured = m.samples > 0;
    let valid = invalid.is_none();
    let mut e = SummaryEntry {
        index: spec.index,
        name: spec.name.clone(),
        disturbance: spec.disturbance.kind().to_string(),
        disturbance_label: spec.disturbance.label(),
        condition_sha256: spec.condition_sha256.clone(),
        amplitude_mm: spec.disturbance.amplitude_mm(),
        frequency_hz: spec.disturbance.frequency_hz(),
        mode: spec.mode,
        repetition: spec.repetition,
        plant_overrides: spec.plant_overrides.clone(),
        force_setpoint_n: spec.force_setpoint,
        outcome: res.outcome,
        valid: invalid.is_none(),
        invalid,
        validity_text: String::new(),
        reason: res.ending.trip.map(|t| reason_text(&t, &f.spec.faults)),
        mean_abs_error_n: measured.then_some(m.mean_abs_error_n),
        peak_abs_error_n: measured.then_some(m.peak_abs_error_n),
        tail_pp_n: measured.then_some(m.tail_pp_n),
        compliance: m.compliance.filter(|_| valid),
        response: f.report.broadband.clone().filter(|_| valid),
        window_s: {
            let (a, b) = crate::rt::sequencer::window_s(&spec.trajectory, spec.transient_s);
            [a, b]
        },
        window_samples: m.samples,
        baseline,
        mean_enhancement_pct: mean_pct,
        peak_enhancement_pct: peak_pct,
        paper_mean_pct: spec.paper.and_then(|p| p.mean_pct),
        paper_peak_pct: spec.paper.and_then(|p| p.peak_pct),
        csv: f.csv.clone(),
        csv_rows: f.csv.as_ref().map(|_| f.report.rows),
        loop_stats: LoopStats {
            cycles: res.cycles,
            lateness_us: res.lateness,
            compute_us: res.compute,
            overruns: res.overruns,
            missed_periods: res.missed_periods,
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
            send_errors: res.send_errors,
            bus: res.bus.clone(),
            cycles_detection_to_safe_command: res.cycles_detection_to_safe_command,
            cycles_detection_to_nmt_stop: res.cycles_detection_to_nmt_stop,
        },
    };
    e.validity_text = validity(&e);
    e
}

/// What `frequency_response.csv` needs of a summary entry (also read back from a
/// summary.json, for `merge`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct ResponseRow {
    pub mode: String,
    #[serde(default)]
    pub disturbance_label: String,
    pub amplitude_mm: Option<f64>,
    pub frequency_hz: Option<f64>,
    pub valid: bool,
    #[serde(default)]
    pub plant_overrides: BTreeMap<String, f64>,
    pub compliance: Option<crate::analysis::metrics::Compliance>,
    #[serde(default)]
    pub response: Option<crate::analysis::response::Broadband>,
}

impl From<&SummaryEntry> for ResponseRow {
    fn from(e: &SummaryEntry) -> Self {
        Self {
            mode: e.mode.name().to_string(),
            disturbance_label: e.disturbance_label.clone(),
            amplitude_mm: e.amplitude_mm,
            frequency_hz: e.frequency_hz,
            valid: e.valid,
            plant_overrides: e.plant_overrides.clone(),
            compliance: e.compliance,
            response: e.response.clone(),
        }
    }
}

impl ResponseRow {
    /// Whether the row has any estimate for the CSV.
    pub fn has_response(&self) -> bool {
        self.valid && (self.compliance.is_some() || self.response.is_some())
    }

    /// The row's estimates as CSV points: the lock-in's one, or the H1's per frequency.
    fn points(&self) -> Vec<CsvPoint> {
        let mut v = Vec::new();
        if let Some(c) = self.compliance {
            v.push(CsvPoint {
                method: crate::analysis::response::Method::SteppedSine,
                frequency_hz: c.frequency_hz,
                magnitude_n_per_mm: c.magnitude_n_per_mm,
                phase_deg: c.phase_deg,
                harmonic_fraction: Some(c.harmonic_fraction),
                coherence: None,
                model: c.model,
            });
        }
        if let Some(b) = &self.response {
            v.extend(b.points.iter().map(|p| CsvPoint {
                method: b.method,
                frequency_hz: p.frequency_hz,
                magnitude_n_per_mm: p.magnitude_n_per_mm,
                phase_deg: p.phase_deg,
                harmonic_fraction: None,
                coherence: p.coherence,
                model: p.model,
            }));
        }
        v
    }

    /// The same excitation: stepped sines of one amplitude and frequency, or broadband runs
    /// of one disturbance, on the same plant.
    fn same_excitation(&self, o: &ResponseRow) -> bool {
        let sine = |r: &ResponseRow| r.compliance.is_some();
        let key = |r: &ResponseRow| {
            if sine(r) {
                (
                    r.amplitude_mm.map(f64::to_bits),
                    r.frequency_hz.map(f64::to_bits),
                    String::new(),
                )
            } else {
                (None, None, r.disturbance_label.clone())
            }
        };
        sine(self) == sine(o) && key(self) == key(o) && self.plant_overrides == o.plant_overrides
    }
}

/// One frequency of one run in `frequency_response.csv`.
struct CsvPoint {
    method: crate::analysis::response::Method,
    frequency_hz: f64,
    magnitude_n_per_mm: f64,
    phase_deg: f64,
    harmonic_fraction: Option<f64>,
    coherence: Option<f64>,
    model: Option<crate::analysis::response::ModelPoint>,
}

/// The columns of `frequency_response.csv`.
pub const FREQUENCY_RESPONSE_HEADER: &str = "mode,method,amplitude_mm,frequency_hz,z_n_per_mm,z_db_n_per_mm,phase_deg,harmonic_fraction,coherence,enhancement_pct,model_z_n_per_mm,model_phase_deg,model_natural_n_per_mm,model_closed_loop_n_per_mm";

/// `frequency_response.csv`: a row per frequency of every valid run with an estimate (a
/// sine's lock-in, a chirp's or multisine's H1 with its coherence), the enhancement of |Z|
/// against the `none` run of the same excitation at the same frequency, and the linearised
/// model beside it (pure).
pub fn frequency_response_csv(entries: &[ResponseRow]) -> String {
    let mut out = format!("{FREQUENCY_RESPONSE_HEADER}\n");
    let rows = entries.iter().filter(|e| e.has_response());
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| tidy(x).to_string());
    // sorted by mode, method, amplitude and frequency (a stepped sine's runs are one curve)
    type Key<'a> = (&'a str, &'a str, Option<f64>, f64);
    let mut lines: Vec<(Key, String)> = Vec::new();
    for e in rows {
        let none = entries
            .iter()
            .find(|b| b.mode == "none" && b.valid && b.same_excitation(e));
        let baseline = none.map(|b| b.points()).unwrap_or_default();
        for p in e.points() {
            let enh = baseline
                .iter()
                .find(|b| {
                    b.frequency_hz.to_bits() == p.frequency_hz.to_bits() && b.method == p.method
                })
                .map(|b| 100.0 * (1.0 - p.magnitude_n_per_mm / b.magnitude_n_per_mm))
                .filter(|v| v.is_finite() && e.mode != "none");
            let m = p.model;
            let key = (
                e.mode.as_str(),
                p.method.name(),
                e.amplitude_mm,
                p.frequency_hz,
            );
            let line = format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                e.mode,
                p.method.name(),
                e.amplitude_mm.map_or(String::new(), |a| a.to_string()),
                tidy(p.frequency_hz),
                tidy(p.magnitude_n_per_mm),
                tidy(20.0 * p.magnitude_n_per_mm.log10()),
                tidy(p.phase_deg),
                opt(p.harmonic_fraction),
                opt(p.coherence),
                opt(enh),
                opt(m.map(|m| m.magnitude_n_per_mm)),
                opt(m.map(|m| m.phase_deg)),
                opt(m.map(|m| m.natural_n_per_mm)),
                opt(m.map(|m| m.closed_loop_n_per_mm)),
            );
            lines.push((key, line));
        }
    }
    lines.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
    for (_, l) in lines {
        out += &l;
    }
    out
}

/// A computed value in ten significant digits: the arithmetic's last-bit noise
/// (`7.6299999999999955`) goes, every digit a measurement can carry stays (`7.63`).
pub fn tidy(x: f64) -> f64 {
    if !x.is_finite() || x == 0.0 {
        return x;
    }
    format!("{x:.9e}").parse().unwrap_or(x)
}

fn tidy_opt<S: serde::Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(x) => s.serialize_some(&tidy(*x)),
        None => s.serialize_none(),
    }
}

fn tidy_pair<S: serde::Serializer>(v: &[f64; 2], s: S) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&[tidy(v[0]), tidy(v[1])], s)
}

/// A trip in words. A device's or bus's failure in a run that injects faults is said to be
/// the injection (the profile asked for it), not sent to check the wiring.
pub fn reason_text(t: &crate::rt::trip::Trip, faults: &[bench_config::faults::Fault]) -> String {
    match injected_note(t, faults) {
        Some(note) => t.text_with(Some(&note)),
        None => t.to_string(),
    }
}

/// "injected by the profile (faults[#1] dropout of force at 1.5 s), as asked" for a device's
/// or bus's failure in a run that injects faults; none otherwise.
pub fn injected_note(
    t: &crate::rt::trip::Trip,
    faults: &[bench_config::faults::Fault],
) -> Option<String> {
    if faults.is_empty() || !t.is_device_failure() {
        return None;
    }
    let injected: Vec<String> = faults
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let on = x
                .device
                .map_or(String::new(), |d| format!(" of {}", d.name()));
            format!("faults[#{}] {}{on} at {} s", i + 1, x.kind.name(), x.at_s)
        })
        .collect();
    Some(format!(
        "injected by the profile ({}), as asked",
        injected.join(", ")
    ))
}

/// What the table shows for a run whose ratios are absent (empty when they are there).
pub fn validity(e: &SummaryEntry) -> String {
    match (&e.invalid, e.baseline) {
        (Some(i), _) => format!("INVALID: {i}"),
        (None, Baseline::Missing) => "no none run of the same condition (disturbance, trajectory, set-point, preload, settle, faults, injection, plant variation, repetition) to compare".into(),
        (None, Baseline::Invalid { index }) => format!("none run {index} is invalid"),
        _ => String::new(),
    }
}

/// Runs made up for scoring tests and the bookkeeping benchmark (not a campaign's).
#[doc(hidden)]
pub mod fixtures {
    use super::*;
    use crate::analysis::metrics::RunMetrics;
    use std::sync::Arc;

    /// A finished 1 mm step run of condition 0 with mean error `mean`.
    pub fn finished(
        index: usize,
        mode: Mode,
        outcome: Outcome,
        mean: f64,
        samples: u64,
    ) -> Finished {
        let disturbance = crate::plan::disturbance::Disturbance::Step {
            amplitude_mm: 1.0,
            at_s: 0.5,
            hold_s: 1.0,
        };
        let trajectory = crate::rt::reference::Trajectory::Step {
            a_m: 1e-3,
            at_s: 0.5,
            duration_s: 1.5,
        };
        let bench = bench_config::BenchConfig::shipped();
        let spec = RunSpec {
            index,
            name: format!("r{index}"),
            disturbance,
            timing: crate::plan::profile::timing(&bench, &trajectory, 0.5, 0.0, 1.0),
            trajectory: Arc::new(trajectory),
            mode,
            force_setpoint: crate::rt::reference::ForceSetpoint::Constant(0.0),
            preload_s: 0.0,
            settle_s: 0.5,
            transient_s: 1.0,
            repetition: 0,
            condition: 0,
            condition_sha256: String::new(),
            seed: 1,
            paper: None,
            plant_overrides: Default::default(),
            faults: vec![],
            injection: None,
        };
        let mut result = RunResult::nothing();
        result.outcome = outcome;
        result.window_cycles_expected = 1000;
        let report = RecorderReport {
            metrics: RunMetrics {
                mean_abs_error_n: mean,
                peak_abs_error_n: 2.0 * mean,
                samples,
                tail_pp_n: 0.0,
                // every run measured something: only valid ones may show it
                compliance: Some(crate::analysis::metrics::Compliance {
                    frequency_hz: 1.0,
                    magnitude_n_per_mm: mean,
                    phase_deg: 90.0,
                    harmonic_fraction: 1.0,
                    model: None,
                }),
                oscillation: None,
                oscillation_rms_n: None,
            },
            broadband: Some(crate::analysis::response::Broadband {
                method: crate::analysis::response::Method::Chirp,
                segments: 8,
                points: vec![],
            }),
            rows: 2000,
            error: None,
            candump: None,
        };
        Finished {
            spec,
            result,
            report,
            csv: None,
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn computed_values_are_written_without_last_bit_noise() {
        assert_eq!(super::tidy(7.6299999999999955), 7.63);
        assert_eq!(super::tidy(5.209999999999999), 5.21);
        assert_eq!(super::tidy(1.5070000000000001), 1.507);
        assert_eq!(super::tidy(99.57248745289593), 99.57248745);
        assert_eq!(super::tidy(-0.47000000000000003), -0.47);
        assert!(super::tidy(f64::NAN).is_nan());
        assert_eq!(super::tidy(0.0), 0.0);
        assert_eq!(
            serde_json::to_string(&super::tidy(1e-7 + 2e-7)).unwrap(),
            "3e-7"
        );
    }

    use super::*;

    fn finished(index: usize, mode: Mode, outcome: Outcome, mean: f64, samples: u64) -> Finished {
        fixtures::finished(index, mode, outcome, mean, samples)
    }

    #[test]
    fn only_valid_runs_against_a_valid_baseline_get_a_ratio() {
        let runs = vec![
            finished(0, Mode::None, Outcome::Completed, 100.0, 1000),
            finished(1, Mode::Gcf1, Outcome::Completed, 40.0, 1000),
            finished(2, Mode::Compound, Outcome::Aborted, 0.0, 0),
            finished(3, Mode::Gcf2Gcf3, Outcome::Skipped, 10.0, 300),
            finished(4, Mode::CrossFf, Outcome::Completed, 10.0, 999),
        ];
        let e = score(&runs);
        assert_eq!(e[0].baseline, Baseline::Itself);
        assert_eq!((e[1].valid, e[1].mean_enhancement_pct), (true, Some(60.0)));
        assert_eq!(e[1].baseline, Baseline::Used { index: 0 });
        assert_eq!(e[2].invalid, Some(Invalid::Aborted));
        assert_eq!(
            e[2].mean_abs_error_n, None,
            "no window sample, no metric (not 0.0 N)"
        );
        assert_eq!(e[3].invalid, Some(Invalid::Skipped));
        assert_eq!(
            e[4].invalid,
            Some(Invalid::WindowIncomplete {
                recorded: 999,
                expected: 1000
            })
        );
        for x in &e[2..5] {
            assert!(x.mean_enhancement_pct.is_none() && x.peak_enhancement_pct.is_none());
            assert!(x.compliance.is_none() && x.response.is_none(), "{x:?}");
        }
        assert!(e[0].compliance.is_some() && e[1].response.is_some());
    }

    #[test]
    fn a_held_or_written_off_baseline_scores_nobody() {
        let mut base = finished(0, Mode::None, Outcome::Completed, 100.0, 1000);
        base.result.ending.holds.cycles = 250;
        let runs = vec![
            base,
            finished(1, Mode::Gcf1, Outcome::Completed, 40.0, 1000),
        ];
        let e = score(&runs);
        assert_eq!(e[0].invalid, Some(Invalid::Held { cycles: 250 }));
        assert_eq!(e[1].baseline, Baseline::Invalid { index: 0 });
        assert!(e[1].valid && e[1].mean_enhancement_pct.is_none());
        let mut w = finished(0, Mode::None, Outcome::Completed, 0.0, 1000);
        w.report.error = Some("disk full".into());
        assert_eq!(
            score(&[w])[0].invalid,
            Some(Invalid::WriterFailed {
                error: "disk full".into()
            })
        );
        let alone = [finished(0, Mode::Gcf1, Outcome::Completed, 40.0, 1000)];
        assert_eq!(score(&alone)[0].baseline, Baseline::Missing);
    }
}
