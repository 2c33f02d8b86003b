//! The fixed-size records each cycle hands to the non-real-time side through lock-free rings.
//! The CSV's header is these field names (serde), so the log cannot drift from the record.

use bench_config::LimitId;
use serde::Serialize;

use super::trip::Trip;

/// Phases of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Startup,
    Check,
    Enable,
    Ramp,
    Settle,
    Disturbance,
    /// The disturbance (or the start of it) frozen by a hold limit or the operator.
    Hold,
    Taper,
    Disable,
    Done,
}

impl Phase {
    /// Whether the force loop is closed (valves enabled and commanded).
    pub fn closed(self) -> bool {
        matches!(
            self,
            Phase::Ramp | Phase::Settle | Phase::Disturbance | Phase::Hold | Phase::Taper
        )
    }

    /// The name as the CSV writes it.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Startup => "startup",
            Phase::Check => "check",
            Phase::Enable => "enable",
            Phase::Ramp => "ramp",
            Phase::Settle => "settle",
            Phase::Disturbance => "disturbance",
            Phase::Hold => "hold",
            Phase::Taper => "taper",
            Phase::Disable => "disable",
            Phase::Done => "done",
        }
    }
}

/// One cycle, `Copy`, no heap: the CSV row and what metrics and screens need.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CycleRecord {
    pub cycle: u64,
    pub time_s: f64,
    /// The phase the cycle ended in (the one its commands were sent for).
    pub phase: Phase,
    /// Inside the evaluation window of the enhancement ratio.
    pub window: bool,
    pub force_ref_n: f64,
    pub force_n: f64,
    pub force_error_n: f64,
    pub x_d_ref_m: f64,
    pub x_d_m: f64,
    pub x_t_m: f64,
    pub p_a_t_pa: f64,
    pub p_b_t_pa: f64,
    pub p_a_d_pa: f64,
    pub p_b_d_pa: f64,
    pub p_s_pa: f64,
    /// The commands sent.
    pub u_t_v: f64,
    pub u_d_v: f64,
    pub u_pid_v: f64,
    pub u_cf1_v: f64,
    pub u_cf2_v: f64,
    pub u_ff_v: f64,
    pub kp_gain: f64,
    pub k_adapt_pa: f64,
    /// Wake-up lateness (real-time mode only; 0 in lock-step so logs stay deterministic).
    pub lateness_us: f64,
    /// The limit detector outside its bound this cycle (empty: none).
    pub limit_tripped: Option<LimitId>,
    pub missing_frames: u32,
    /// Whole periods skipped before this cycle after a stall (real time).
    pub missed_periods: u32,
}

impl CycleRecord {
    /// A startup record of cycle 0 with every number `v` (the CSV's widest row is sized with
    /// it).
    pub fn filled(v: f64) -> Self {
        Self {
            cycle: 0,
            phase: Phase::Startup,
            window: false,
            time_s: v,
            force_ref_n: v,
            force_n: v,
            force_error_n: v,
            x_d_ref_m: v,
            x_d_m: v,
            x_t_m: v,
            p_a_t_pa: v,
            p_b_t_pa: v,
            p_a_d_pa: v,
            p_b_d_pa: v,
            p_s_pa: v,
            u_t_v: v,
            u_d_v: v,
            u_pid_v: v,
            u_cf1_v: v,
            u_cf2_v: v,
            u_ff_v: v,
            kp_gain: v,
            k_adapt_pa: v,
            lateness_us: v,
            limit_tripped: None,
            missing_frames: 0,
            missed_periods: 0,
        }
    }
}

/// What the operator's screen needs beyond the cycle records: loop, bus and device state.
/// Sent every few cycles through its own ring; `Copy`, no heap.
#[derive(Debug, Clone, Copy)]
pub struct StatusSnapshot {
    pub cycle: u64,
    pub phase: Phase,
    pub holding: bool,
    pub lockstep: bool,
    pub rate_hz: f64,
    pub lateness: super::stats::TimingSummary,
    pub compute: super::stats::TimingSummary,
    pub overruns: u64,
    pub buses: u8,
    pub bus: [drivers::BusCounters; 2],
    /// Each bus's controller state (error-active / warning / passive / bus-off), as the
    /// transport knows it from the error frames.
    pub bus_state: [drivers::BusState; 2],
    pub rejected: drivers::router::RejectCounters,
    pub valve_state: [Option<drivers::devices::ValveState>; 2],
    pub nmt: drivers::nodes::PerDevice<Option<drivers::canopen::NmtState>>,
    pub heartbeat_age_cycles: drivers::nodes::PerDevice<u64>,
    pub limit_tripped: Option<LimitId>,
    /// The run's trip, once there is one.
    pub trip: Option<Trip>,
}
