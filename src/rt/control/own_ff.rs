//! Beyond the paper, realisable on a robot joint: feed-forward of the tested rod's *own*
//! motion through flow continuity. It reads only the tested cylinder's own sensors (its rod
//! position and speed, its chamber pressures, the supply) and the configuration, never the
//! disturbance side, so it is what a legged robot's joint can run.
//!
//! Why it works: the force is the sensor's compression, so holding it while the load moves
//! means the tested rod must follow the load: the valve has to deliver Q = A_p·v_t. Reading
//! v_t on the joint itself and commanding that flow keeps the chamber pressures, hence the
//! force, from changing with the motion (the "extra force" of load simulators, removed with
//! the actuator's own velocity). Per tick:
//!
//! v̂ = BW(v_t) (or the difference of BW(x_t)); â = Δv̂/T_s;
//! v_p = v̂ + τ·â (prediction over the CAN period and the valve lag);
//! U_own = g·A_p·v_p / K̂_q(p_s, p_L, σ = sgn v_p, c), the flow gain of `flow_gain`.
//!
//! On an impact (a step of the load) the force error rises within milliseconds, faster than
//! the linear loop can answer; `impact_gain` adds a proportional kick on the force error's
//! rate while it is above `impact_rate_n_s`, a switching reaction that stays quiet in the
//! steady state (it never acts on a slow sine) and then rests for `impact_refractory_s`.

use iir_filters::filter::{DirectForm2Transposed, Filter};

use bench_config::{OwnFfConfig, PlantConstants, VelocitySource};

use super::ControlError;

/// The compensator's state.
pub struct OwnFf {
    filter: DirectForm2Transposed,
    cfg: OwnFfConfig,
    k: PlantConstants,
    ts: f64,
    prev_xf: Option<f64>,
    prev_vf: f64,
    prev_err_n: Option<f64>,
    /// A kick is under way.
    kicking: bool,
    /// Ticks left in the refractory time after a kick.
    quiet_ticks: u64,
    /// The mean |Δe| per tick of the quiet ticks (N), an exponential average.
    noise_abs_step_n: f64,
    /// Its smoothing factor per tick.
    noise_alpha: f64,
}

/// mean|x| = σ·√(2/π) for Gaussian noise: the rms from the mean absolute step.
const RMS_PER_MEAN_ABS: f64 = 1.253_314_137_315_500_3;

impl OwnFf {
    /// A compensator at rest (designs its filter: call before the cycle).
    pub fn new(c: &OwnFfConfig, k: &PlantConstants, ts: f64) -> Result<Self, ControlError> {
        Ok(Self {
            filter: super::gcf1::butterworth(c.filter_order, c.cutoff_hz, 1.0 / ts)?,
            cfg: c.clone(),
            k: *k,
            ts,
            prev_xf: None,
            prev_vf: 0.0,
            prev_err_n: None,
            kicking: false,
            quiet_ticks: 0,
            noise_abs_step_n: 0.0,
            noise_alpha: 1.0 - (-ts / c.impact_noise_window_s.max(ts)).exp(),
        })
    }

    /// The rod speed estimate from the configured source, filtered.
    fn speed_m_s(&mut self, x_t_m: f64, v_t_m_s: f64) -> f64 {
        match self.cfg.velocity_source {
            VelocitySource::Sensor => self.filter.filter(v_t_m_s),
            VelocitySource::Position => {
                let xf = self.filter.filter(x_t_m);
                let v = self.prev_xf.map_or(0.0, |p| (xf - p) / self.ts);
                self.prev_xf = Some(xf);
                v
            }
        }
    }

    /// The impact kick: proportional to the force error's rate while the error grows fast
    /// (|rate| above the threshold, the error moving away from zero). After a kick it stays
    /// quiet for the refractory time, so that it never answers its own effect (that is a
    /// limit cycle: seen at 800 N peak-to-peak without it).
    fn impact_v(&mut self, force_err_n: f64) -> f64 {
        let rate = self.prev_err_n.map_or(0.0, |p| (force_err_n - p) / self.ts);
        self.prev_err_n = Some(force_err_n);
        let threshold = self.threshold_n_s();
        self.learn_noise(rate, threshold);
        let growing = force_err_n * rate > 0.0;
        let over = rate.abs() - threshold;
        let fire = self.cfg.impact_gain > 0.0 && growing && over > 0.0;
        if self.quiet_ticks > 0 && !self.kicking {
            self.quiet_ticks -= 1;
            return 0.0;
        }
        if fire {
            self.kicking = true;
            self.cfg.impact_gain * self.ts * over.copysign(rate)
        } else {
            if self.kicking {
                self.kicking = false;
                self.quiet_ticks = (self.cfg.impact_refractory_s / self.ts).round() as u64;
            }
            0.0
        }
    }

    /// The rate a kick needs: the configured floor, or `impact_noise_sigmas` standard
    /// deviations of the error rate's noise if that is higher (a noisier load cell must not
    /// fire the kick; on the shipped sensors the floor holds).
    pub fn threshold_n_s(&self) -> f64 {
        let sigma_n_s = RMS_PER_MEAN_ABS * self.noise_abs_step_n / self.ts;
        self.cfg
            .impact_rate_n_s
            .max(self.cfg.impact_noise_sigmas * sigma_n_s)
    }

    /// Learns the noise from ticks that are neither a kick, its rest, nor above the
    /// threshold (an impact must not teach it that impacts are noise).
    fn learn_noise(&mut self, rate_n_s: f64, threshold_n_s: f64) {
        if self.kicking || self.quiet_ticks > 0 || rate_n_s.abs() >= threshold_n_s {
            return;
        }
        let step_n = rate_n_s.abs() * self.ts;
        self.noise_abs_step_n += self.noise_alpha * (step_n - self.noise_abs_step_n);
    }

    /// One tick: the tested rod's own position `x_t_m` and speed `v_t_m_s`, its load
    /// pressure `p_l_pa` (p_A − p_B), the supply `p_s_pa` and the force error F_r − F in N.
    /// Returns U_own in volts.
    pub fn step(
        &mut self,
        x_t_m: f64,
        v_t_m_s: f64,
        p_l_pa: f64,
        p_s_pa: f64,
        force_err_n: f64,
        q_hold_m3_s: f64,
    ) -> f64 {
        let vf = self.speed_m_s(x_t_m, v_t_m_s);
        let af = (vf - self.prev_vf) / self.ts;
        self.prev_vf = vf;
        let vp = vf + self.cfg.lead_s * af;
        // the orifice law is inverted once for the whole flow: its gain depends on which
        // edges open, and a holding flow keeps the spool on its side while the rod reverses
        let q = self.cfg.gain * self.k.a_p_m2 * vp + q_hold_m3_s;
        let sigma = if q >= 0.0 { 1.0 } else { -1.0 };
        let kq = super::flow_gain(&self.k, p_s_pa, p_l_pa, sigma, self.cfg.flow_constant);
        q / kq + self.impact_v(force_err_n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn own(c: OwnFfConfig) -> OwnFf {
        OwnFf::new(
            &c,
            bench_config::BenchConfig::shipped().plant_constants(),
            1e-3,
        )
        .unwrap()
    }

    /// A steady rod speed is fed forward as the continuity flow A_p·v over the flow gain.
    #[test]
    fn a_steady_speed_gets_the_continuity_flow() {
        let cfg = OwnFfConfig {
            impact_gain: 0.0,
            ..Default::default()
        };
        let k = *bench_config::BenchConfig::shipped().plant_constants();
        let mut o = own(cfg.clone());
        let mut u = 0.0;
        for _ in 0..2000 {
            u = o.step(0.0, 0.02, 0.0, 1e7, 0.0, 0.0);
        }
        let want = k.a_p_m2 * 0.02 / super::super::flow_gain(&k, 1e7, 0.0, 1.0, cfg.flow_constant);
        assert!((u / want - 1.0).abs() < 1e-6, "{u} vs {want}");
        assert!(o.step(0.0, 0.02, 0.0, 1e7, 0.0, 0.0) > 0.0);
    }

    /// Under a preload the valve holds the leak open; a small retraction only throttles that
    /// flow, through the same metering edges. The expectation is the orifice law written out
    /// (Table 1's K_sv, K_d, C_ip, A_p): one flow, one edge pair, one flow gain. Summing the
    /// two in volts, each through its own direction's gain, asks for half the throttling.
    #[test]
    fn a_holding_flow_and_the_rods_motion_are_inverted_as_one_flow() {
        let cfg = OwnFfConfig {
            impact_gain: 0.0,
            ..Default::default()
        };
        let (a_p, k_sv, k_d, c_ip, p_s, p_0) = (3.368e-4, 4.5e-4, 1.248e-4, 2.38e-13, 1e7, 5e5);
        let p_l = 2000.0 / a_p;
        let q_hold = c_ip * p_l;
        let v = -2e-3; // retracting at 2 mm/s: A_p·v = −6.7e-7 m³/s against a 1.41e-6 leak
        let mut o = own(cfg);
        let mut u = 0.0;
        for _ in 0..2000 {
            u = o.step(0.0, v, p_l, p_s, 0.0, q_hold);
        }
        let extend_gain = k_sv * k_d * ((p_s - p_0 - p_l) / 2.0f64).sqrt();
        let want = (q_hold + a_p * v) / extend_gain;
        assert!((u / want - 1.0).abs() < 1e-6, "{u} V vs {want} V");
        // past the holding flow the spool crosses to the other edges and their larger drop
        let fast = -6e-3;
        for _ in 0..2000 {
            u = o.step(0.0, fast, p_l, p_s, 0.0, q_hold);
        }
        let retract_gain = k_sv * k_d * ((p_s - p_0 + p_l) / 2.0f64).sqrt();
        let want = (q_hold + a_p * fast) / retract_gain;
        assert!((u / want - 1.0).abs() < 1e-6, "{u} V vs {want} V");
    }

    /// Gaussian noise of σ on the force error moves it by √2·σ rms per tick: with 8 N (four
    /// times the shipped load cell's) the kick must need 5·√2·8 N per ms, not the 30 kN/s
    /// floor that this noise crosses every few ticks; with the shipped 2 N the floor holds.
    /// An impact far above the noise still fires.
    #[test]
    fn the_impact_threshold_rises_with_the_noise_it_measures() {
        let mut gauss = super::super::noise::gaussian(0x2545_f491_4f6c_dd1d);
        for (sigma_n, want_n_s) in [(8.0, 5.0 * 2f64.sqrt() * 8.0 / 1e-3), (2.0, 3.0e4)] {
            let mut o = own(OwnFfConfig::default());
            for _ in 0..5000 {
                o.step(0.0, 0.0, 0.0, 1e7, sigma_n * gauss(), 0.0);
            }
            let got = o.threshold_n_s();
            assert!(
                (got / want_n_s - 1.0).abs() < 0.1,
                "σ {sigma_n} N: threshold {got:.0} N/s, want {want_n_s:.0}"
            );
        }
        let mut o = own(OwnFfConfig::default());
        for _ in 0..5000 {
            o.step(0.0, 0.0, 0.0, 1e7, 8.0 * gauss(), 0.0);
        }
        while o.quiet_ticks > 0 || o.kicking {
            o.step(0.0, 0.0, 0.0, 1e7, 0.0, 0.0);
        }
        o.step(0.0, 0.0, 0.0, 1e7, 0.0, 0.0);
        assert!(
            o.step(0.0, 0.0, 0.0, 1e7, -100.0, 0.0) < 0.0,
            "a 1e5 N/s impact"
        );
    }

    /// The impact reaction answers a fast-growing error once, rests for its refractory time,
    /// and never acts on a slow error.
    #[test]
    fn the_impact_kick_fires_once_then_rests_and_ignores_slow_errors() {
        let mut o = own(OwnFfConfig::default());
        // a slow sine error: 200 N at 2 Hz changes by at most 2.5 N per cycle (2.5e3 N/s)
        for k in 0..2000 {
            let e = 200.0 * (std::f64::consts::TAU * 2.0 * k as f64 * 1e-3).sin();
            assert_eq!(o.step(0.0, 0.0, 0.0, 1e7, e, 0.0), 0.0, "cycle {k}");
        }
        let mut o = own(OwnFfConfig::default());
        o.step(0.0, 0.0, 0.0, 1e7, 0.0, 0.0);
        // an impact: the error falls by 100 N per cycle (1e5 N/s) for 5 cycles
        let kicks: Vec<f64> = (1..=5)
            .map(|k| o.step(0.0, 0.0, 0.0, 1e7, -100.0 * k as f64, 0.0))
            .collect();
        assert!(kicks.iter().all(|&u| u < 0.0), "{kicks:?}");
        let want = -0.01 * 1e-3 * (1e5 - 3e4);
        assert!((kicks[0] - want).abs() < 1e-12, "{kicks:?}");
        // it ends, then the same impact inside the 100 ms refractory time is not answered
        assert_eq!(o.step(0.0, 0.0, 0.0, 1e7, -500.0, 0.0), 0.0);
        for k in 1..=50 {
            assert_eq!(
                o.step(0.0, 0.0, 0.0, 1e7, -500.0 - 100.0 * k as f64, 0.0),
                0.0
            );
        }
    }
}
