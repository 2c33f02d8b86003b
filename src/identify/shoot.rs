//! Multiple shooting: the recording cut into short segments, each simulated on the candidate
//! plant from the state its own first rows measured, driven by the commands the controller
//! sent, its sensors compared with the recorded ones. A plant that integrates valve flow into
//! position drifts over a whole run with any gain error; over a segment of a few hundred
//! milliseconds the drift is the information, not a failure. Pure: plant and recording in,
//! predictions out.

use vcan_sim::PlantParams;
use vcan_sim::plant::{self, D, Inputs, P1, P2, State, T, V, W, X, XV};

use super::record::{CHANNELS, Recording, Sample};

/// Rows each side of a segment's first row whose readings set its initial state (a local
/// line through 2·HALF_WINDOW + 1 samples: the mean is the value, the slope the speed).
pub const HALF_WINDOW: usize = 4;

/// Rows the spool is simulated before a segment starts (from rest at the command then): the
/// spool's lag (ζω ≈ 480 1/s on the shipped valve) has forgotten its start long before.
const SPOOL_LEAD_ROWS: usize = 40;

/// When each valve's command acts after the SYNC of the cycle that computed it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandTiming {
    /// CiA 301 synchronous RPDO: at the next SYNC (one period late, held a period).
    NextSync,
    /// Applied on receipt, `arrival_s` (tested, disturbance) after the SYNC.
    OnReceipt { arrival_s: [f64; 2] },
}

/// How the recordings are simulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shooting {
    pub period_s: f64,
    pub timing: CommandTiming,
    /// RK4 steps per period (the candidate plant's own count when that is larger).
    pub substeps: u32,
    /// How each valve's command travels (tested, disturbance): the spool sees the command
    /// rounded to the RPDO's increments (CiA 408 0x6311; 610 µV on the shipped valves,
    /// a sizeable share of the tested valve's millivolt commands).
    pub spool: [drivers::devices::SpoolScale; 2],
}

/// One segment: recording `rec`, initial state at row `start`, predictions for the `len`
/// rows after it; the first `HALF_WINDOW` of them are not compared (they set the state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub rec: usize,
    pub start: usize,
    pub len: usize,
}

impl Segment {
    /// The rows compared: `start + HALF_WINDOW + 1 ..= start + len`.
    pub fn compared(&self) -> std::ops::RangeInclusive<usize> {
        self.start + HALF_WINDOW + 1..=self.start + self.len
    }

    /// Predicted values this segment gives (one per compared row and channel).
    pub fn predictions(&self) -> usize {
        (self.len - HALF_WINDOW) * CHANNELS
    }
}

/// Segments of `len` rows laid end to end inside each recording's spans (a span too short
/// for one is left out; each segment's window and spool lead stay inside its span).
pub fn segments(recs: &[Recording], len: usize) -> Vec<Segment> {
    let mut out = Vec::new();
    for (r, rec) in recs.iter().enumerate() {
        for &(from, to) in &rec.spans {
            let mut start = from + HALF_WINDOW;
            while start + len < to {
                out.push(Segment { rec: r, start, len });
                start += len;
            }
        }
    }
    out
}

/// The plant's idea of what the sensors read in state `s` (the force sensor's zero offset
/// included: it is a plant parameter like the others).
pub fn readings(s: &State, p: &PlantParams) -> Sample {
    [
        plant::coupling_force_n(s, p) + p.sensors.force_zero_offset_n,
        s[T + X],
        s[D + X],
        s[T + P1],
        s[T + P2],
        s[D + P1],
        s[D + P2],
    ]
}

/// Mean and slope per row of `y` over rows `k - HALF_WINDOW ..= k + HALF_WINDOW`.
fn local_line(rec: &Recording, k: usize, c: usize) -> (f64, f64) {
    let w = HALF_WINDOW as isize;
    let (mut sum, mut moment, mut norm) = (0.0, 0.0, 0.0);
    for i in -w..=w {
        let y = rec.y[(k as isize + i) as usize][c];
        sum += y;
        moment += i as f64 * y;
        norm += (i * i) as f64;
    }
    (sum / (2 * w + 1) as f64, moment / norm)
}

/// The state at row `k` as the recording measured it, the spools from `spool`; the tested
/// rod's position from the force (the load cell resolves the rods' sum far finer than the
/// position sensors), with the candidate's stiffness, damping and offset.
fn measured_state(
    rec: &Recording,
    k: usize,
    p: &PlantParams,
    period_s: f64,
    spool: [f64; 4],
) -> State {
    let (x_d, dx_d) = local_line(rec, k, 2);
    let (_, dx_t) = local_line(rec, k, 1);
    let (force, _) = local_line(rec, k, 0);
    let (v_t, v_d) = (dx_t / period_s, dx_d / period_s);
    let cp = &p.coupling;
    let sum_m = (force - p.sensors.force_zero_offset_n - cp.b_n_s_m * (v_t + v_d)) / cp.k_n_m;
    let mut s = State::zeros();
    s[T + X] = sum_m - x_d;
    s[T + V] = v_t;
    s[D + X] = x_d;
    s[D + V] = v_d;
    for (at, c) in [(T + P1, 3), (T + P2, 4), (D + P1, 5), (D + P2, 6)] {
        s[at] = local_line(rec, k, c).0;
    }
    (s[T + XV], s[T + W], s[D + XV], s[D + W]) = (spool[0], spool[1], spool[2], spool[3]);
    s
}

/// The commands acting during cycle `j` (from its SYNC to the next) as pieces
/// (duration, tested V, disturbance V): the previous cycle's until each valve's arrival.
fn pieces(rec: &Recording, j: usize, sh: &Shooting) -> ([(f64, f64, f64); 3], usize) {
    let sent = |u: [f64; 2]| -> [f64; 2] {
        std::array::from_fn(|i| sh.spool[i].to_volts(sh.spool[i].to_increments(u[i])))
    };
    let before = sent(rec.u_v[j.saturating_sub(1)]);
    match sh.timing {
        CommandTiming::NextSync => (
            [
                (sh.period_s, before[0], before[1]),
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0),
            ],
            1,
        ),
        CommandTiming::OnReceipt { arrival_s } => {
            let now = sent(rec.u_v[j]);
            let (a, b) = (
                arrival_s[0].min(arrival_s[1]),
                arrival_s[0].max(arrival_s[1]),
            );
            let mid = if arrival_s[0] <= arrival_s[1] {
                (now[0], before[1])
            } else {
                (before[0], now[1])
            };
            (
                [
                    (a, before[0], before[1]),
                    (b - a, mid.0, mid.1),
                    (sh.period_s - b, now[0], now[1]),
                ],
                3,
            )
        }
    }
}

/// The spools' states (tested xv, w, disturbance xv, w) at row `k`: the valve alone (its
/// motion depends on nothing else) simulated from rest over the rows before.
fn spool_state(rec: &Recording, k: usize, p: &PlantParams, sh: &Shooting) -> [f64; 4] {
    let from = k.saturating_sub(SPOOL_LEAD_ROWS);
    let valves = [&p.tested.valve, &p.disturbance.valve];
    let mut st = [0.0; 4];
    for (side, v) in valves.iter().enumerate() {
        st[2 * side] = v.k_sv_m_per_v * v.limited_input_v(rec.u_v[from.saturating_sub(1)][side]);
    }
    for j in from..k {
        let (ps, n) = pieces(rec, j, sh);
        for &(dt_s, u_t, u_d) in &ps[..n] {
            for (side, v) in valves.iter().enumerate() {
                let target = v.k_sv_m_per_v * v.limited_input_v([u_t, u_d][side]);
                let steps = steps_for(dt_s, sh);
                let h = dt_s / steps as f64;
                for _ in 0..steps {
                    spool_rk4(
                        &mut st[2 * side..2 * side + 2],
                        target,
                        v.omega_rad_s,
                        v.zeta,
                        h,
                    );
                }
            }
        }
    }
    st
}

/// One RK4 step of the spool's second-order lag (plant::cylinder_rhs's `dw`).
fn spool_rk4(xw: &mut [f64], target: f64, omega: f64, zeta: f64, h: f64) {
    let f = |x: f64, w: f64| (w, omega * omega * (target - x) - 2.0 * zeta * omega * w);
    let (x, w) = (xw[0], xw[1]);
    let k1 = f(x, w);
    let k2 = f(x + 0.5 * h * k1.0, w + 0.5 * h * k1.1);
    let k3 = f(x + 0.5 * h * k2.0, w + 0.5 * h * k2.1);
    let k4 = f(x + h * k3.0, w + h * k3.1);
    xw[0] = x + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
    xw[1] = w + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
}

/// RK4 steps for a piece of `dt_s`: the period's count in proportion, at least one.
fn steps_for(dt_s: f64, sh: &Shooting) -> u32 {
    ((f64::from(sh.substeps) * dt_s / sh.period_s).ceil() as u32).max(1)
}

/// Simulates segment `seg` on plant `p` and writes its predictions for the compared rows
/// into `out` (`seg.predictions()` values, row by row in `CHANNEL_NAMES`' order). A state
/// that leaves the finite numbers (a candidate far off) predicts NaN from there on.
pub fn predict(rec: &Recording, seg: &Segment, p: &PlantParams, sh: &Shooting, out: &mut [f64]) {
    let spool = spool_state(rec, seg.start, p, sh);
    let mut s = measured_state(rec, seg.start, p, sh.period_s, spool);
    let rows = seg.start..seg.start + seg.len;
    let p_s_pa = rows.clone().map(|k| rec.p_s_pa[k]).sum::<f64>() / seg.len as f64;
    let mut at = 0;
    for j in rows {
        let (ps, n) = pieces(rec, j, sh);
        for &(dt_s, u_t_v, u_d_v) in &ps[..n] {
            if dt_s <= 0.0 {
                continue;
            }
            let inp = Inputs {
                u_t_v,
                u_d_v,
                p_s_pa,
                x_d_imposed_m: 0.0,
                v_d_imposed_m_s: 0.0,
            };
            s = plant::advance(&s, &inp, p, dt_s, steps_for(dt_s, sh));
        }
        if seg.compared().contains(&(j + 1)) {
            let y = readings(&s, p);
            out[at..at + CHANNELS].copy_from_slice(&y);
            at += CHANNELS;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording made by the plant itself (no noise): with the true plant and the true
    /// initial state the prediction is the recording (the state estimate's error aside).
    fn synthetic(p: &PlantParams, rows: usize) -> Recording {
        let sh = Shooting {
            period_s: 1e-3,
            timing: CommandTiming::NextSync,
            substeps: p.substeps(1e-3),
            spool: Default::default(),
        };
        let mut s = plant::initial_state(p);
        let mut rec = Recording {
            name: "synthetic".into(),
            u_v: Vec::new(),
            y: Vec::new(),
            p_s_pa: Vec::new(),
            spans: vec![(1, rows)],
            bad_lines: 0,
            bad_values: 0,
            gaps: 0,
        };
        for j in 0..rows {
            let t = j as f64 * 1e-3;
            rec.u_v
                .push([0.02 * libm::sin(9.0 * t), 0.05 * libm::sin(6.0 * t)]);
            rec.y.push(readings(&s, p));
            rec.p_s_pa.push(p.fluid.p_s_pa);
            let (ps, _) = pieces(&rec, j, &sh);
            let inp = Inputs {
                u_t_v: ps[0].1,
                u_d_v: ps[0].2,
                p_s_pa: p.fluid.p_s_pa,
                x_d_imposed_m: 0.0,
                v_d_imposed_m_s: 0.0,
            };
            s = plant::advance(&s, &inp, p, 1e-3, sh.substeps);
        }
        rec
    }

    #[test]
    fn the_true_plant_predicts_its_own_recording_and_a_wrong_gain_does_not() {
        let p = PlantParams::default();
        let rec = synthetic(&p, 1200);
        let sh = Shooting {
            period_s: 1e-3,
            timing: CommandTiming::NextSync,
            substeps: p.substeps(1e-3),
            spool: Default::default(),
        };
        let segs = segments(std::slice::from_ref(&rec), 200);
        assert_eq!(segs.len(), 5);
        let error = |p: &PlantParams, c: usize| {
            let mut worst: f64 = 0.0;
            for seg in &segs {
                let mut out = vec![0.0; seg.predictions()];
                predict(&rec, seg, p, &sh, &mut out);
                for (i, k) in seg.compared().enumerate() {
                    worst = worst.max((out[i * CHANNELS + c] - rec.y[k][c]).abs());
                }
            }
            worst
        };
        let (force, x_d) = (error(&p, 0), error(&p, 2));
        // the initial state from a local line through noise-free samples: a few N, a few µm
        assert!(
            force < 10.0 && x_d < 10e-6,
            "true plant: {force} N, {x_d} m"
        );
        let mut wrong = p;
        wrong.scale("disturbance.valve.k_sv_m_per_v", 1.2).unwrap();
        let x_d_wrong = error(&wrong, 2);
        assert!(
            x_d_wrong > 20.0 * x_d.max(1e-7),
            "{x_d_wrong} m against {x_d} m"
        );
    }
}
