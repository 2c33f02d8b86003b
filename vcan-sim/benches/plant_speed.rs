//! Simulated bench seconds per wall second of the full 12-state model without CAN, with the
//! step the plant chooses (`PlantParams::substeps`: 13 RK4 steps per 1 ms on the shipped
//! plant) and, in the same run as the reference, with the fixed 20 steps (50 µs) it used
//! before. Goal: ≥ 300× real time. Run: `cargo bench -p vcan-sim --bench plant_speed`
//! (HIVC_BENCH_SMOKE=1: one short trial).

use std::hint::black_box;
use std::time::Instant;

use vcan_sim::PlantParams;
use vcan_sim::plant::{Inputs, advance, initial_state};

/// Real-time factor of `sim_s` of plant time in `substeps` steps per period.
fn factor(p: &PlantParams, substeps: u32, sim_s: f64) -> f64 {
    let period = 1e-3;
    let mut s = initial_state(p);
    let start = Instant::now();
    for k in 0..(sim_s / period) as usize {
        // a 2 Hz command on both valves keeps every branch of the model busy
        let u = 0.1 * (k as f64 * period * std::f64::consts::TAU * 2.0).sin();
        let inp = Inputs {
            u_t_v: -u,
            u_d_v: u,
            p_s_pa: p.fluid.p_s_pa,
            x_d_imposed_m: 0.0,
            v_d_imposed_m_s: 0.0,
        };
        s = advance(&s, black_box(&inp), p, period, substeps);
    }
    black_box(&s);
    sim_s / start.elapsed().as_secs_f64()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let smoke = std::env::var_os("HIVC_BENCH_SMOKE").is_some();
    let (reps, sim_s) = if smoke { (2, 1.0) } else { (7, 10.0) };
    let p = PlantParams::default();
    let chosen = p.substeps(1e-3);
    let (mut now, mut before, mut ratios) = (vec![], vec![], vec![]);
    for rep in 0..reps {
        let a = factor(&p, chosen, sim_s);
        let b = factor(&p, 20, sim_s);
        if rep > 0 {
            now.push(a);
            before.push(b);
            ratios.push(a / b);
        }
    }
    let median_now = median(now);
    println!(
        "plant: RK4, h = {:.0} us ({chosen} steps per 1 ms): {median_now:.0}x real time; reference 20 steps (50 us) in the same run {:.0}x; ratio {:.2} (medians of {}); 360 s campaign = {:.2} s of plant time",
        1e3 / f64::from(chosen),
        median(before),
        median(ratios),
        reps - 1,
        360.0 / median_now
    );
}
