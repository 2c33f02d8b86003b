//! Simulated bench seconds per wall second of the full 12-state model (RK4, 20 substeps per
//! 1 ms period), without CAN. Goal: >= 100x real time (a 36-run campaign of ~10 s in under 4 s
//! of plant time). Run: `cargo bench -p vcan-sim --bench plant_speed`.

use std::hint::black_box;
use std::time::Instant;

use vcan_sim::PlantParams;
use vcan_sim::plant::{Inputs, advance, initial_state};

fn main() {
    let p = PlantParams::default();
    let period = 1e-3;
    let sim_s = 10.0;
    let mut factors = Vec::new();
    for rep in 0..7 {
        let mut s = initial_state(&p);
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
            s = advance(&s, black_box(&inp), &p, period, p.substeps(period));
        }
        black_box(&s);
        let wall = start.elapsed().as_secs_f64();
        if rep > 0 {
            factors.push(sim_s / wall);
        }
    }
    factors.sort_by(f64::total_cmp);
    let median = factors[factors.len() / 2];
    println!(
        "plant: RK4, h = {:.0} us ({} substeps per 1 ms): {:.0}x real time (median of {}; min {:.0}x, max {:.0}x); 360 s campaign = {:.2} s of plant time",
        period / p.substeps(period) as f64 * 1e6,
        p.substeps(period),
        median,
        factors.len(),
        factors[0],
        factors[factors.len() - 1],
        360.0 / median
    );
}
