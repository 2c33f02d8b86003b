//! The output-error fit: Levenberg-Marquardt (the `levenberg-marquardt` crate, a port of
//! MINPACK's lmder) over θ, the candidates' log factors, minimising the weighted difference
//! between the segments' predicted and recorded sensors; the Jacobian by forward
//! differences; the confidence intervals from the Jacobian at the optimum, widened for the
//! residuals' correlation from one sample to the next.

use std::cell::RefCell;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt, TerminationReason};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use vcan_sim::PlantParams;

use super::catalogue::plant_at;
use super::record::{CHANNELS, Recording};
use super::shoot::{Segment, Shooting, predict};

/// θ's step for the forward-difference Jacobian (1 % of a factor).
const FD_STEP: f64 = 1e-2;

/// The prior's spread of θ (a factor of e either way) in the fit's cost.
const PRIOR_SD: f64 = 1.0;

/// A residual that could not be computed (the candidate's state left the finite numbers):
/// large, so the optimiser backs off, not NaN, which would end it.
const LOST_RESIDUAL: f64 = 1e3;

/// The channels the fit compares (indices into `CHANNEL_NAMES`): the force and both rods'
/// positions. The chamber pressures are predicted and their NRMSE reported, but not fitted:
/// near rest the Coulomb friction's sign sets the load pressure (±2 F_c / A_p, 240 kPa on
/// the shipped rods), so their residual jumps with the smallest change of a slow rod's speed
/// and the cost has a narrow basin at the rig's values and others around it (measured: from
/// the shipped prior a fit with them stopped at β +10 %, K −7 %, viscous friction ×2; without
/// them every parameter came within 10 %). The mean chamber pressure drifts like an integrator
/// over a segment (the null leakage is its only anchor).
pub const FIT_CHANNELS: [usize; 3] = [0, 1, 2];

/// Each fitted channel's least scale: about its sensor's noise (N, m), so that a channel
/// that hardly moves is not blown up to the others' size.
pub const CHANNEL_FLOORS: [f64; 3] = [2.0, 2e-6, 2e-6];

/// The data of a fit and how it is compared.
pub struct Data<'a> {
    pub recs: &'a [Recording],
    pub segs: &'a [Segment],
    pub shooting: Shooting,
    /// Per fitted channel: 1 / its scale.
    pub weights: [f64; FIT_CHANNELS.len()],
    /// Threads the evaluations are spread over.
    pub threads: usize,
}

/// Residual rows of segment `seg` (compared rows × fitted channels).
pub fn residual_rows(seg: &Segment) -> usize {
    seg.compared().count() * FIT_CHANNELS.len()
}

impl Data<'_> {
    /// Residual rows in all.
    pub fn rows(&self) -> usize {
        self.segs.iter().map(residual_rows).sum()
    }

    /// Weighted residuals (prediction − recording) of plant `p`, segment by segment, spread
    /// over `threads` (each writes its own segments' rows: the same numbers whatever the
    /// number of threads).
    pub fn residuals(&self, p: &PlantParams) -> DVector<f64> {
        let mut r = DVector::zeros(self.rows());
        let sh = Shooting {
            substeps: self
                .shooting
                .substeps
                .max(p.substeps(self.shooting.period_s)),
            ..self.shooting
        };
        let per = self.segs.len().div_ceil(self.threads.max(1)).max(1);
        std::thread::scope(|scope| {
            let mut rest: &mut [f64] = r.as_mut_slice();
            for chunk in self.segs.chunks(per) {
                let n: usize = chunk.iter().map(residual_rows).sum();
                let (mine, more) = rest.split_at_mut(n);
                rest = more;
                scope.spawn(move || self.fill(chunk, p, &sh, mine));
            }
        });
        r
    }

    fn fill(&self, segs: &[Segment], p: &PlantParams, sh: &Shooting, out: &mut [f64]) {
        let mut at = 0;
        let mut predicted = Vec::new();
        for seg in segs {
            let rec = &self.recs[seg.rec];
            predicted.resize(seg.predictions(), 0.0);
            predict(rec, seg, p, sh, &mut predicted);
            for (i, k) in seg.compared().enumerate() {
                for (w, &c) in FIT_CHANNELS.iter().enumerate() {
                    let e = (predicted[i * CHANNELS + c] - rec.y[k][c]) * self.weights[w];
                    out[at] = if e.is_finite() { e } else { LOST_RESIDUAL };
                    at += 1;
                }
            }
        }
    }

    /// The fitted channels' weights for these recordings: 1 / max(rms about the mean,
    /// floor), over the rows the segments compare.
    pub fn weights_of(recs: &[Recording], segs: &[Segment]) -> [f64; FIT_CHANNELS.len()] {
        let mut sum = [0.0; FIT_CHANNELS.len()];
        let mut sq = [0.0; FIT_CHANNELS.len()];
        let mut n: f64 = 0.0;
        for seg in segs {
            for k in seg.compared() {
                for (w, &c) in FIT_CHANNELS.iter().enumerate() {
                    let y = recs[seg.rec].y[k][c];
                    sum[w] += y;
                    sq[w] += y * y;
                }
                n += 1.0;
            }
        }
        std::array::from_fn(|w| {
            let mean = sum[w] / n.max(1.0);
            let rms = (sq[w] / n.max(1.0) - mean * mean).max(0.0).sqrt();
            1.0 / rms.max(CHANNEL_FLOORS[w])
        })
    }
}

/// The least-squares problem the optimiser sees.
struct Problem<'a> {
    data: &'a Data<'a>,
    prior: &'a PlantParams,
    active: &'a [usize],
    theta: DVector<f64>,
    /// The residuals at the θ they were computed for: the Jacobian reuses them.
    last: RefCell<Option<(DVector<f64>, DVector<f64>)>>,
    evaluations: RefCell<usize>,
}

impl Problem<'_> {
    fn residuals_at(&self, theta: &DVector<f64>) -> DVector<f64> {
        *self.evaluations.borrow_mut() += 1;
        let data = match plant_at(self.prior, self.active, theta.as_slice()) {
            Some(p) => self.data.residuals(&p),
            None => DVector::from_element(self.data.rows(), LOST_RESIDUAL),
        };
        // the prior as residuals θ / PRIOR_SD: it keeps what the data does not determine near
        // the prior and the optimiser's steps sane; beside the data's curvature it is nothing
        DVector::from_iterator(
            data.len() + theta.len(),
            data.iter()
                .copied()
                .chain(theta.iter().map(|t| t / PRIOR_SD)),
        )
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.theta.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.theta.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.residuals_at(&self.theta);
        *self.last.borrow_mut() = Some((self.theta.clone(), r.clone()));
        Some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let base = match self.last.borrow().as_ref() {
            Some((th, r)) if *th == self.theta => r.clone(),
            _ => self.residuals_at(&self.theta),
        };
        Some(jacobian(&base, &self.theta, |th| self.residuals_at(th)))
    }
}

/// Forward-difference Jacobian of `f` at `theta`, whose value there is `base`.
fn jacobian(
    base: &DVector<f64>,
    theta: &DVector<f64>,
    f: impl Fn(&DVector<f64>) -> DVector<f64>,
) -> DMatrix<f64> {
    let mut j = DMatrix::zeros(base.len(), theta.len());
    for i in 0..theta.len() {
        let mut th = theta.clone();
        th[i] += FD_STEP;
        let col = (f(&th) - base) / FD_STEP;
        j.set_column(i, &col);
    }
    j
}

/// How a fit ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Fitted {
    pub theta: Vec<f64>,
    pub converged: bool,
    /// The optimiser's own words for why it stopped.
    pub termination: String,
    pub evaluations: usize,
    /// Sum of squared weighted residuals, before and after.
    pub cost_start: f64,
    pub cost: f64,
}

/// Fits `active`'s θ from `start` with the optimiser's tolerances for this problem.
pub fn fit(data: &Data, prior: &PlantParams, active: &[usize], start: &[f64]) -> Fitted {
    let problem = Problem {
        data,
        prior,
        active,
        theta: DVector::from_column_slice(start),
        last: RefCell::new(None),
        evaluations: RefCell::new(0),
    };
    let cost_start = problem.residuals_at(&problem.theta).norm_squared();
    let (solved, report) = LevenbergMarquardt::new()
        .with_ftol(1e-5)
        .with_xtol(1e-4)
        .with_gtol(1e-8)
        .with_patience(12)
        .with_stepbound(1.0)
        .minimize(problem);
    let converged = report.termination.was_successful();
    let termination = match &report.termination {
        TerminationReason::Converged { .. } => "converged".to_string(),
        TerminationReason::LostPatience => "no convergence within its evaluations".to_string(),
        other => format!("{other:?}"),
    };
    Fitted {
        theta: solved.theta.as_slice().to_vec(),
        converged,
        termination,
        evaluations: *solved.evaluations.borrow(),
        cost_start,
        cost: 2.0 * report.objective_function,
    }
}

/// θ's standard deviations at `theta` (∞ where the data does not determine a direction):
/// the cluster-robust ("sandwich") covariance (JᵀJ)⁻¹ (Σ_s J_sᵀ r_s r_sᵀ J_s) (JᵀJ)⁻¹ with the
/// segments as clusters, so that residuals correlated inside a segment (a wrong initial
/// state carried through it) widen the interval instead of passing for independent samples.
/// Also returns the residuals' correlation between consecutive samples of a channel.
pub fn deviations(
    data: &Data,
    prior: &PlantParams,
    active: &[usize],
    theta: &[f64],
) -> (Vec<f64>, f64) {
    let th = DVector::from_column_slice(theta);
    let eval = |t: &DVector<f64>| match plant_at(prior, active, t.as_slice()) {
        Some(p) => data.residuals(&p),
        None => DVector::from_element(data.rows(), LOST_RESIDUAL),
    };
    let base = eval(&th);
    let j = jacobian(&base, &th, eval);
    let rho = lag_one_correlation(data, &base);
    let n = theta.len();
    let svd = j.tr_mul(&j).svd(true, true);
    let top = svd.singular_values.max();
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return (vec![f64::INFINITY; n], rho);
    };
    // (JᵀJ)⁻¹ by its eigen-directions; a direction the data leaves flat is infinite
    let mut inv = DMatrix::zeros(n, n);
    let mut flat = vec![false; n];
    for (k, &sv) in svd.singular_values.iter().enumerate() {
        if sv <= 1e-12 * top {
            for (i, f) in flat.iter_mut().enumerate() {
                *f |= u[(i, k)].abs() > 1e-6;
            }
            continue;
        }
        inv += u.column(k) * vt.row(k) / sv;
    }
    let mut meat = DMatrix::zeros(n, n);
    let mut at = 0;
    for seg in data.segs {
        let rows = residual_rows(seg);
        let g = j.rows(at, rows).tr_mul(&base.rows(at, rows));
        meat += &g * g.transpose();
        at += rows;
    }
    let cov = &inv * meat * &inv;
    let sd = (0..n)
        .map(|i| {
            if flat[i] {
                f64::INFINITY
            } else {
                cov[(i, i)].max(0.0).sqrt()
            }
        })
        .collect();
    (sd, rho)
}

/// The correlation of consecutive residuals of one channel inside a segment, pooled.
fn lag_one_correlation(data: &Data, r: &DVector<f64>) -> f64 {
    let width = FIT_CHANNELS.len();
    let (mut num, mut den) = (0.0, 0.0);
    let mut at = 0;
    for seg in data.segs {
        let rows = residual_rows(seg) / width;
        for i in 0..rows {
            for c in 0..width {
                let x = r[at + i * width + c];
                den += x * x;
                if i + 1 < rows {
                    num += x * r[at + (i + 1) * width + c];
                }
            }
        }
        at += residual_rows(seg);
    }
    if den > 0.0 { num / den } else { 0.0 }
}
