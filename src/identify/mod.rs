//! `identify`: the plant's parameters fitted to recorded runs, so that the emulator becomes
//! the user's rig (its twin). Output error by multiple shooting (`shoot`): the emulator's own
//! equations simulated on the recorded valve commands from the recorded state, segment by
//! segment, their sensors against the recording's; Levenberg-Marquardt (`fit`) over the
//! log factors of the parameters the data can determine (`catalogue`). A parameter whose
//! 95 % interval is too wide is reported as not identifiable and keeps the prior's value;
//! the fit is then repeated without it. Pure: recordings and a prior in, a plant and its
//! report out; the files are the shell's (`cli::identify`).
//!
//! May use: report.

pub mod catalogue;
pub mod fit;
pub mod plot;
pub mod record;
pub mod shoot;

use thiserror::Error;
use vcan_sim::PlantParams;

use catalogue::{CANDIDATES, Form, OFFSET_SCALE_N, log_factor_slope, plant_at, value};
use fit::{Data, deviations};
use record::{CHANNELS, Recording};
use shoot::{Segment, Shooting, predict, segments};

/// A factor known within this (95 %, either way) is `identified`.
pub const IDENTIFIED_FACTOR: f64 = 1.10;
/// Within this it is `weak`: a number with its wide interval; beyond, not identifiable.
pub const WEAK_FACTOR: f64 = 1.5;
/// The same for the force offset, N.
pub const IDENTIFIED_OFFSET_N: f64 = 2.0;
pub const WEAK_OFFSET_N: f64 = 10.0;

/// Rounds of fitting: each drops what the last could not determine.
const MAX_ROUNDS: usize = 4;

/// Why there is no identification.
#[derive(Debug, Error, PartialEq)]
pub enum IdentifyError {
    #[error(
        "no segment of {rows} rows fits in the recordings' usable stretches (valves active, readings fresh): record longer runs or give a shorter --segment-s"
    )]
    NoData { rows: usize },
    #[error(
        "the optimiser did not converge ({termination}, {evaluations} evaluations, cost {cost_start:.4e} → {cost:.4e}): nothing is written"
    )]
    NotConverged {
        termination: String,
        evaluations: usize,
        cost_start: f64,
        cost: f64,
    },
    #[error("the prior plant is not valid with the identified values")]
    InvalidPlant,
}

/// How well the data determines a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Determination {
    /// Its 95 % interval is within `IDENTIFIED_FACTOR` (or `IDENTIFIED_OFFSET_N`).
    Identified,
    /// Within `WEAK_FACTOR` (`WEAK_OFFSET_N`): fitted, but the data says little.
    Weak,
    /// Wider, or the data does not move it at all: the prior's value is kept, no number given.
    NotIdentifiable,
    /// Not fitted: kept at the prior's value as the user asked (`--fix`).
    Fixed,
}

/// One parameter's result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub name: &'static str,
    pub what: &'static str,
    pub determination: Determination,
    /// The prior's value (the plant's units).
    pub prior: f64,
    /// The fitted value and its 95 % interval; none when not identifiable.
    pub value: Option<f64>,
    pub ci95: Option<(f64, f64)>,
    /// The round in which it was found not identifiable (1 = the first fit).
    pub dropped_in_round: Option<usize>,
}

/// The fit's quality on a set of runs: per channel, NRMSE = rms(prediction − recording) /
/// rms(recording − its mean), over the segments' compared rows.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunFit {
    pub name: String,
    pub rows: usize,
    pub nrmse: [f64; CHANNELS],
}

/// What `identify` found.
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    pub estimates: Vec<Estimate>,
    pub plant: PlantParams,
    pub rounds: usize,
    pub evaluations: usize,
    pub cost_start: f64,
    pub cost: f64,
    /// The residuals' correlation between consecutive samples (widens the intervals).
    pub residual_correlation: f64,
    pub segments: usize,
    pub fit_runs: Vec<RunFit>,
    pub held_out: Vec<RunFit>,
}

/// How `identify` works the data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options<'a> {
    /// Rows per segment (state set from the recording at each segment's start).
    pub segment_rows: usize,
    pub threads: usize,
    /// Candidates (indices into `CANDIDATES`) kept at the prior's value, not fitted.
    pub fixed: &'a [usize],
    /// Most segments the fit simulates per evaluation (evenly spread over all the runs'
    /// segments; the fit's quality is then measured on every segment).
    pub max_segments: usize,
}

/// At most `max` of `segs`, evenly spread (every k-th, k fractional), in order.
fn spread(segs: Vec<Segment>, max: usize) -> Vec<Segment> {
    if segs.len() <= max || max == 0 {
        return segs;
    }
    let step = segs.len() as f64 / max as f64;
    (0..max).map(|i| segs[(i as f64 * step) as usize]).collect()
}

/// Identifies the plant from `fit_recs` starting at `prior`, and checks it on `held_out`.
pub fn identify(
    fit_recs: &[Recording],
    held_out: &[Recording],
    prior: &PlantParams,
    shooting: Shooting,
    opts: Options<'_>,
) -> Result<Identification, IdentifyError> {
    let segs = spread(segments(fit_recs, opts.segment_rows), opts.max_segments);
    if segs.is_empty() {
        return Err(IdentifyError::NoData {
            rows: opts.segment_rows,
        });
    }
    let data = Data {
        recs: fit_recs,
        segs: &segs,
        shooting,
        weights: Data::weights_of(fit_recs, &segs),
        threads: opts.threads,
    };
    let rounds = rounds(&data, prior, opts.fixed)?;
    let plant =
        plant_at(prior, &rounds.active, &rounds.theta).ok_or(IdentifyError::InvalidPlant)?;
    let mut estimates = estimates(prior, &plant, &rounds);
    for &c in opts.fixed {
        estimates[c].determination = Determination::Fixed;
    }
    let quality = |recs: &[Recording]| {
        recs.iter()
            .map(|r| run_fit(r, &plant, &shooting, opts.segment_rows))
            .collect()
    };
    Ok(Identification {
        estimates,
        plant,
        rounds: rounds.count,
        evaluations: rounds.evaluations,
        cost_start: rounds.cost_start,
        cost: rounds.cost,
        residual_correlation: rounds.rho,
        segments: segs.len(),
        fit_runs: quality(fit_recs),
        held_out: quality(held_out),
    })
}

/// The state of the rounds of fitting.
struct Rounds {
    active: Vec<usize>,
    theta: Vec<f64>,
    sd: Vec<f64>,
    dropped: Vec<(usize, usize)>,
    count: usize,
    evaluations: usize,
    cost_start: f64,
    cost: f64,
    rho: f64,
}

/// Fits, drops what the data cannot determine, fits again, until nothing more is dropped.
fn rounds(data: &Data, prior: &PlantParams, fixed: &[usize]) -> Result<Rounds, IdentifyError> {
    let active: Vec<usize> = (0..CANDIDATES.len())
        .filter(|c| !fixed.contains(c))
        .collect();
    let mut r = Rounds {
        theta: vec![0.0; active.len()],
        active,
        sd: Vec::new(),
        dropped: Vec::new(),
        count: 0,
        evaluations: 0,
        cost_start: f64::NAN,
        cost: f64::NAN,
        rho: 0.0,
    };
    while r.count < MAX_ROUNDS && !r.active.is_empty() {
        r.count += 1;
        let f = fit::fit(data, prior, &r.active, &r.theta);
        r.evaluations += f.evaluations;
        if r.count == 1 {
            r.cost_start = f.cost_start;
        }
        if !f.converged {
            return Err(IdentifyError::NotConverged {
                termination: f.termination,
                evaluations: r.evaluations,
                cost_start: r.cost_start,
                cost: f.cost,
            });
        }
        r.theta = f.theta;
        r.cost = f.cost;
        let (sd_theta, rho) = deviations(data, prior, &r.active, &r.theta);
        // θ's deviation carried to the log factor's (the offset's θ is the offset / 10 N)
        let sd: Vec<f64> = r
            .active
            .iter()
            .zip(&sd_theta)
            .zip(&r.theta)
            .map(|((&c, &s), &t)| match CANDIDATES[c].form {
                Form::Factor => s * log_factor_slope(t),
                Form::OffsetN => s,
            })
            .collect();
        r.evaluations += r.active.len() + 1;
        r.rho = rho;
        let keep: Vec<bool> = r
            .active
            .iter()
            .zip(&sd)
            .map(|(&c, &s)| determination(c, s) != Determination::NotIdentifiable)
            .collect();
        r.sd = sd;
        if keep.iter().all(|k| *k) {
            return Ok(r);
        }
        let (active, theta, sd) = (r.active.clone(), r.theta.clone(), r.sd.clone());
        r.active.clear();
        r.theta.clear();
        r.sd.clear();
        for (i, k) in keep.into_iter().enumerate() {
            if k {
                r.active.push(active[i]);
                r.theta.push(theta[i]);
                r.sd.push(sd[i]);
            } else {
                r.dropped.push((active[i], r.count));
            }
        }
    }
    Ok(r)
}

/// How well a standard deviation of θ determines candidate `c`.
fn determination(c: usize, sd: f64) -> Determination {
    let half = 1.96 * sd;
    let (ok, weak) = match CANDIDATES[c].form {
        Form::Factor => (IDENTIFIED_FACTOR.ln(), WEAK_FACTOR.ln()),
        Form::OffsetN => (
            IDENTIFIED_OFFSET_N / OFFSET_SCALE_N,
            WEAK_OFFSET_N / OFFSET_SCALE_N,
        ),
    };
    if !half.is_finite() || half > weak {
        Determination::NotIdentifiable
    } else if half > ok {
        Determination::Weak
    } else {
        Determination::Identified
    }
}

fn estimates(prior: &PlantParams, plant: &PlantParams, r: &Rounds) -> Vec<Estimate> {
    CANDIDATES
        .iter()
        .enumerate()
        .map(|(c, cand)| {
            let base = Estimate {
                name: cand.name,
                what: cand.what,
                determination: Determination::NotIdentifiable,
                prior: value(prior, cand.name),
                value: None,
                ci95: None,
                dropped_in_round: r.dropped.iter().find(|d| d.0 == c).map(|d| d.1),
            };
            let Some(i) = r.active.iter().position(|&a| a == c) else {
                return base;
            };
            let v = value(plant, cand.name);
            let half = 1.96 * r.sd[i];
            let ci = match cand.form {
                Form::Factor => (v * (-half).exp(), v * half.exp()),
                Form::OffsetN => (v - half * OFFSET_SCALE_N, v + half * OFFSET_SCALE_N),
            };
            Estimate {
                determination: determination(c, r.sd[i]),
                value: Some(v),
                ci95: Some(ci),
                ..base
            }
        })
        .collect()
}

/// NRMSE per channel of plant `p` on recording `rec`'s segments.
pub fn run_fit(rec: &Recording, p: &PlantParams, sh: &Shooting, segment_rows: usize) -> RunFit {
    let segs: Vec<Segment> = segments(std::slice::from_ref(rec), segment_rows);
    let mut err = [0.0; CHANNELS];
    let (mut sum, mut sq) = ([0.0; CHANNELS], [0.0; CHANNELS]);
    let mut rows = 0usize;
    let sh = Shooting {
        substeps: sh.substeps.max(p.substeps(sh.period_s)),
        ..*sh
    };
    for seg in &segs {
        let mut out = vec![0.0; seg.predictions()];
        predict(rec, seg, p, &sh, &mut out);
        for (i, k) in seg.compared().enumerate() {
            for c in 0..CHANNELS {
                let y = rec.y[k][c];
                let e = out[i * CHANNELS + c] - y;
                err[c] += e * e;
                sum[c] += y;
                sq[c] += y * y;
            }
            rows += 1;
        }
    }
    let n = rows.max(1) as f64;
    let nrmse = std::array::from_fn(|c| {
        let var = (sq[c] / n - (sum[c] / n).powi(2)).max(0.0);
        if rows == 0 || var == 0.0 {
            f64::NAN
        } else {
            (err[c] / n / var).sqrt()
        }
    });
    RunFit {
        name: rec.name.clone(),
        rows,
        nrmse,
    }
}
