//! The force PID (on the voltage error, derivative on the filtered measurement, anti-windup)
//! and the disturbance position loop with velocity feed-forward.

use bench_config::{DisturbanceLoopConfig, PlantConstants};

/// Integrators never hold more than this (V·s or m·s): a long saturation cannot overflow.
const MAX_INTEGRAL: f64 = 1e6;

/// Force PID: u = kp·U_e + ki·∫U_e − kd·d(K_F·F)/dt, the derivative through a first-order
/// filter. The integrator stops while the output is saturated in the error's direction.
#[derive(Debug, Clone)]
pub struct ForcePid {
    alpha: f64,
    ts: f64,
    d_filt: f64,
    prev_y: Option<f64>,
    integ: f64,
}

impl ForcePid {
    /// A PID at rest; `tf_s` is the derivative filter's time constant.
    pub fn new(tf_s: f64, ts: f64) -> Self {
        Self {
            alpha: ts / (tf_s + ts),
            ts,
            d_filt: 0.0,
            prev_y: None,
            integ: 0.0,
        }
    }

    /// One step: `u_e` the voltage error, `y` the measured force voltage, gains [kp, ki, kd].
    /// With `closed` false only the filters run (no integration, output 0).
    pub fn step(&mut self, u_e: f64, y: f64, gains: [f64; 3], closed: bool, limit_v: f64) -> f64 {
        let dy = self.prev_y.map_or(0.0, |p| (y - p) / self.ts);
        self.prev_y = Some(y);
        self.d_filt += self.alpha * (dy - self.d_filt);
        if !closed {
            self.integ = 0.0;
            return 0.0;
        }
        let [kp, ki, kd] = gains;
        let unsat = kp * u_e + ki * self.integ - kd * self.d_filt;
        let saturated = unsat.abs() >= limit_v && unsat.signum() == u_e.signum();
        if !saturated {
            self.integ = (self.integ + u_e * self.ts).clamp(-MAX_INTEGRAL, MAX_INTEGRAL);
        }
        if !self.d_filt.is_finite() {
            self.d_filt = 0.0;
        }
        (kp * u_e + ki * self.integ - kd * self.d_filt)
            .max(-limit_v)
            .min(limit_v)
    }
}

/// Disturbance position loop: u = kp·(x_ref − x) + ki·∫ + ff·v_ref / K_v, where K_v is the
/// nominal no-load velocity gain of the valve-cylinder (m/s per V).
#[derive(Debug, Clone)]
pub struct PositionLoop {
    kp: f64,
    ki: f64,
    ff_v_per_m_s: f64,
    limit_v: f64,
    integ: f64,
}

impl PositionLoop {
    /// A loop at rest.
    pub fn new(c: &DisturbanceLoopConfig, k: &PlantConstants) -> Self {
        let kv = k.k_sv_m_per_v * k.k_d * (0.5 * (k.p_s_pa - k.p_0_pa)).sqrt() / k.a_p_m2;
        Self {
            kp: c.kp_v_per_m,
            ki: c.ki_v_per_m_s,
            ff_v_per_m_s: c.velocity_ff / kv,
            limit_v: c.output_limit_v,
            integ: 0.0,
        }
    }

    /// One step. With `closed` false the output is 0.
    pub fn step(&mut self, x_ref: f64, v_ref: f64, x: f64, ts: f64, closed: bool) -> f64 {
        if !closed {
            self.integ = 0.0;
            return 0.0;
        }
        let e = x_ref - x;
        self.integ = (self.integ + e * ts).clamp(-MAX_INTEGRAL, MAX_INTEGRAL);
        (self.kp * e + self.ki * self.integ + self.ff_v_per_m_s * v_ref)
            .max(-self.limit_v)
            .min(self.limit_v)
    }

    /// The output limit (V).
    pub fn limit_v(&self) -> f64 {
        self.limit_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proportional_part_and_derivative_on_measurement() {
        let mut pid = ForcePid::new(0.002, 1e-3);
        let u = pid.step(0.1, 0.0, [0.25, 0.0, 0.0], true, 10.0);
        assert!((u - 0.025).abs() < 1e-15);
        // a rising measurement pulls the output down through the derivative
        let mut pid = ForcePid::new(0.002, 1e-3);
        pid.step(0.0, 0.0, [0.0, 0.0, 3e-4], true, 10.0);
        let u = pid.step(0.0, 0.01, [0.0, 0.0, 3e-4], true, 10.0);
        assert!(u < 0.0);
        // first-order filter: after one step alpha = 1/3 of the raw derivative (10 V/s)
        assert!((u + 3e-4 * 10.0 / 3.0).abs() < 1e-12, "{u}");
    }

    #[test]
    fn the_integrator_does_not_wind_up_in_saturation() {
        let mut pid = ForcePid::new(0.002, 1e-3);
        for _ in 0..10_000 {
            assert_eq!(pid.step(1.0, 0.0, [20.0, 5.0, 0.0], true, 10.0), 10.0);
        }
        // the error reverses: the output leaves saturation at once
        let u = pid.step(-0.1, 0.0, [20.0, 5.0, 0.0], true, 10.0);
        assert!(u < 0.0, "{u}");
    }

    #[test]
    fn position_loop_feeds_the_reference_velocity_forward() {
        let c = DisturbanceLoopConfig {
            kp_v_per_m: 130.0,
            ki_v_per_m_s: 0.0,
            velocity_ff: 1.0,
            output_limit_v: 10.0,
        };
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let mut l = PositionLoop::new(&c, &k);
        let kv = 4.5e-4 * 1.248e-4 * (4.75e6f64).sqrt() / 3.368e-4;
        let u = l.step(0.0, 0.01, 0.0, 1e-3, true);
        assert!((u - 0.01 / kv).abs() < 1e-12);
        assert!((l.step(1e-3, 0.0, 0.0, 1e-3, true) - 0.13).abs() < 1e-12);
        assert_eq!(l.step(1e-3, 0.0, 0.0, 1e-3, false), 0.0);
    }
}

#[cfg(test)]
mod frequency_response {
    use super::*;

    /// The force PID's derivative path against its transfer function −k_d·jω/(1 + jωT_f)
    /// (Gcf3 only rescales k_p, k_i, k_d within their bounds): magnitude within 3 % and phase
    /// within 0.06 rad up to 20 Hz at 1 kHz.
    #[test]
    fn the_filtered_derivative_matches_its_transfer_function() {
        use std::f64::consts::TAU;
        let (kd, tf, ts) = (3e-4, 2e-3, 1e-3);
        for f in [1.0, 5.0, 20.0] {
            let mut pid = ForcePid::new(tf, ts);
            let (mag, ph) = crate::rt::control::sine_response(f, ts, 0.01, |y| {
                pid.step(0.0, y, [0.0, 0.0, kd], true, 10.0)
            });
            let w = TAU * f;
            // -kd jw / (1 + jw tf), plus the half-sample delay of the backward difference
            let want_mag = kd * w / (1.0 + (w * tf).powi(2)).sqrt();
            let want_ph = -std::f64::consts::FRAC_PI_2 - (w * tf).atan() - w * ts / 2.0;
            let dph = (ph - want_ph + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI;
            assert!(
                (mag / want_mag - 1.0).abs() < 0.03,
                "{f} Hz: |G| {mag} vs {want_mag}"
            );
            assert!(dph.abs() < 0.06, "{f} Hz: phase {ph} vs {want_ph}");
        }
    }
}
