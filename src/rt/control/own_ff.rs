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

use drivers::config::{OwnFfConfig, PlantConstants, VelocitySource};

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
}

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
        let growing = force_err_n * rate > 0.0;
        let over = rate.abs() - self.cfg.impact_rate_n_s;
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
    ) -> f64 {
        let vf = self.speed_m_s(x_t_m, v_t_m_s);
        let af = (vf - self.prev_vf) / self.ts;
        self.prev_vf = vf;
        let vp = vf + self.cfg.lead_s * af;
        let sigma = if vp >= 0.0 { 1.0 } else { -1.0 };
        let kq = super::flow_gain(&self.k, p_s_pa, p_l_pa, sigma, self.cfg.flow_constant);
        self.cfg.gain * self.k.a_p_m2 * vp / kq + self.impact_v(force_err_n)
    }
}
