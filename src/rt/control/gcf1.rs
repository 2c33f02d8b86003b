//! Gcf1 (paper Eqs. 8–9, practical form; Eqs. 10–11 reconstructed in the docs/model.md §6):
//! feed-forward of the disturbance rod velocity from the measured position through a
//! Butterworth low-pass, divided by the load-dependent flow gain.
//!
//! Per tick: X_f = BW(X_L); V_f = (X_f[k] − X_f[k−1])/T_s; σ = sgn(V_f);
//! U_cf1 = A_p·V_f / (K_sv·K̂_q), K̂_q = K_d·√(max(p_s − p_0 − σ·p̂_L, 0.1(p_s − p_0))/c).
//! Optional (off by default, as in the paper): the 2nd-order term of Eq. 9, (2ζ/ω)·A_f.

use iir_filters::filter::{DirectForm2Transposed, Filter};
use iir_filters::filter_design::{FilterType, butter};
use iir_filters::sos::zpk2sos;

use bench_config::{Gcf1Config, PlantConstants};

use super::ControlError;

/// Gcf1's state.
pub struct Gcf1 {
    filter: DirectForm2Transposed,
    ts: f64,
    k: PlantConstants,
    c: f64,
    second_order: bool,
    prev_xf: Option<f64>,
    prev_vf: f64,
    a_f: f64,
}

/// Designs the Butterworth low-pass (a maintained crate does the design; scipy's algorithm).
/// Order and cut-off are validated with the bench config (1..=8, below a quarter of the
/// loop rate); the design can still refuse, which is an error before the run, never in it.
pub fn butterworth(
    order: u32,
    cutoff_hz: f64,
    fs_hz: f64,
) -> Result<DirectForm2Transposed, ControlError> {
    let bad = |e: String| ControlError::FilterDesign(e);
    if order == 0 || order > 8 || !(cutoff_hz > 0.0 && cutoff_hz < 0.5 * fs_hz) {
        return Err(bad(format!(
            "order {order} and cut-off {cutoff_hz} Hz: need 1..=8 and (0, {}) Hz",
            0.5 * fs_hz
        )));
    }
    let zpk =
        butter(order, FilterType::LowPass(cutoff_hz), fs_hz).map_err(|e| bad(format!("{e:?}")))?;
    let sos = zpk2sos(&zpk, None).map_err(|e| bad(format!("{e:?}")))?;
    Ok(DirectForm2Transposed::new(&sos))
}

impl Gcf1 {
    /// A compensator at rest.
    pub fn new(c: &Gcf1Config, k: &PlantConstants, ts: f64) -> Result<Self, ControlError> {
        Ok(Self {
            filter: butterworth(c.filter_order, c.cutoff_hz, 1.0 / ts)?,
            ts,
            k: *k,
            c: c.flow_constant,
            second_order: c.second_order,
            prev_xf: None,
            prev_vf: 0.0,
            a_f: 0.0,
        })
    }

    /// One tick: `x_l_m` the measured load position X_L (= −x_D), `p_l_pa` the estimated load
    /// pressure of the tested cylinder, `p_s_pa` the supply. Returns U_cf1 in volts.
    pub fn step(&mut self, x_l_m: f64, p_l_pa: f64, p_s_pa: f64) -> f64 {
        // inputs are sanitized (finite, bounded), so a stable filter's state stays finite
        let xf = self.filter.filter(x_l_m);
        let vf = self.prev_xf.map_or(0.0, |p| (xf - p) / self.ts);
        self.prev_xf = Some(xf);
        self.a_f = (vf - self.prev_vf) / self.ts;
        self.prev_vf = vf;
        let sigma = if vf >= 0.0 { 1.0 } else { -1.0 };
        let kq = super::flow_gain(&self.k, p_s_pa, p_l_pa, sigma, self.c) / self.k.k_sv_m_per_v;
        let mut motion = vf;
        if self.second_order {
            motion += 2.0 * self.k.zeta / self.k.omega_rad_s * self.a_f;
        }
        self.k.a_p_m2 * motion / (self.k.k_sv_m_per_v * kq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn consts() -> PlantConstants {
        *bench_config::BenchConfig::shipped().plant_constants()
    }

    fn cfg(second_order: bool) -> Gcf1Config {
        Gcf1Config {
            filter_order: 2,
            cutoff_hz: 4.0,
            flow_constant: 1.0,
            second_order,
            load_pressure: bench_config::LoadPressureSource::Measured,
        }
    }

    /// Steady-state sine response: amplitude and phase of the output relative to the input.
    fn response(g: &mut Gcf1, f_hz: f64, ts: f64) -> (f64, f64) {
        crate::rt::control::sine_response(f_hz, ts, 1e-3, |x| g.step(x, 0.0, 1e7))
    }

    /// The practical form against its transfer function: G(s) = A_p·s/(K_sv·K_d·√(p_s − p_0))
    /// times a 2nd-order Butterworth at 4 Hz and the backward difference, at p̂_L = 0.
    #[test]
    fn frequency_response_matches_the_practical_transfer_function() {
        use std::f64::consts::{PI, TAU};
        let k = consts();
        let ts = 1e-3;
        let gain = k.a_p_m2 / (k.k_sv_m_per_v * k.k_d * (k.p_s_pa - k.p_0_pa).sqrt());
        for f in [0.5, 1.0, 2.0, 8.0] {
            let mut g = Gcf1::new(&cfg(false), &k, ts).unwrap();
            let (mag, ph) = response(&mut g, f, ts);
            let w = TAU * f;
            let wc = TAU * 4.0;
            let bw_mag = 1.0 / (1.0 + (w / wc).powi(4)).sqrt();
            let bw_ph = -(std::f64::consts::SQRT_2 * w / wc).atan2(1.0 - (w / wc).powi(2));
            // backward difference: magnitude 2 sin(wT/2)/T, phase +pi/2 - wT/2
            let d_mag = 2.0 * (w * ts / 2.0).sin() / ts;
            let want_mag = gain * bw_mag * d_mag;
            let want_ph = bw_ph + PI / 2.0 - w * ts / 2.0;
            assert!(
                (mag / want_mag - 1.0).abs() < 0.02,
                "{f} Hz: |G| {mag} vs {want_mag}"
            );
            assert!(
                (ph - want_ph).abs() < 0.03,
                "{f} Hz: phase {ph} vs {want_ph}"
            );
        }
    }

    /// With the 2nd-order term on, the output gains the Eq. 9 factor (1 + j·2ζω/ω_v).
    #[test]
    fn second_order_term_adds_the_valve_lead_of_eq_9() {
        let k = consts();
        let ts = 1e-3;
        for f in [2.0, 8.0] {
            let (m1, p1) = response(&mut Gcf1::new(&cfg(false), &k, ts).unwrap(), f, ts);
            let (m2, p2) = response(&mut Gcf1::new(&cfg(true), &k, ts).unwrap(), f, ts);
            let w = std::f64::consts::TAU * f;
            let lead = 2.0 * k.zeta * w / k.omega_rad_s;
            assert!(
                (m2 / m1 - (1.0 + lead * lead).sqrt()).abs() < 0.02,
                "{f} Hz"
            );
            assert!(((p2 - p1) - lead.atan()).abs() < 0.03, "{f} Hz");
        }
    }

    #[test]
    fn bad_filter_settings_are_refused() {
        let k = consts();
        let mut c = cfg(false);
        c.cutoff_hz = 600.0;
        assert!(
            Gcf1::new(&c, &k, 1e-3)
                .err()
                .unwrap()
                .to_string()
                .contains("cut-off 600 Hz")
        );
        c.cutoff_hz = 4.0;
        c.filter_order = 0;
        assert!(Gcf1::new(&c, &k, 1e-3).is_err());
    }
}
