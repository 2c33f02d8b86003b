//! The bench configuration (`bench-profiles/bench.toml`), parsed with serde.

use std::collections::BTreeMap;

use drivers::nodes::{BusMap, NodeIds};
use serde::{Deserialize, Serialize};

/// Which buses the controller talks to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    pub interfaces: Vec<String>,
    pub fd: bool,
    pub bitrate_bps: f64,
    pub map: BusMap,
}

impl BusConfig {
    /// The in-process emulator instead of SocketCAN.
    pub fn is_sim(&self) -> bool {
        self.interfaces.first().is_some_and(|i| i == "sim")
    }
}

/// Loop timing and real-time settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    pub rate_hz: f64,
    pub rx_deadline_fraction: f64,
    pub priority: u8,
    pub cpu: i32,
    pub mlock: bool,
    pub lockstep_rx_timeout_s: f64,
}

/// Watchdog timeouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timeouts {
    pub heartbeat_period_s: f64,
    pub heartbeat_timeout_s: f64,
    pub startup_timeout_s: f64,
    pub tpdo_stale_cycles: u32,
    pub overrun_burst: u32,
    /// A sensor reading bit-identical this many cycles in a row is stuck.
    pub stuck_cycles: u32,
    /// A `hold` limit releases the profile this long after its value is back inside.
    pub hold_release_s: f64,
}

/// Force PID on the voltage error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceLoopConfig {
    pub k_f_v_per_n: f64,
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub derivative_filter_s: f64,
    pub output_limit_v: f64,
}

/// Disturbance position loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceLoopConfig {
    pub kp_v_per_m: f64,
    pub ki_v_per_m_s: f64,
    pub velocity_ff: f64,
    pub output_limit_v: f64,
}

/// What the compensators know of the plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConstants {
    pub a_p_m2: f64,
    pub k_sv_m_per_v: f64,
    pub k_d: f64,
    pub p_s_pa: f64,
    pub p_0_pa: f64,
    pub omega_rad_s: f64,
    pub zeta: f64,
}

/// Where Gcf1 takes the load pressure from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoadPressureSource {
    Measured,
    Force,
}

/// Gcf1 settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gcf1Config {
    pub filter_order: u32,
    pub cutoff_hz: f64,
    pub flow_constant: f64,
    pub second_order: bool,
    pub load_pressure: LoadPressureSource,
}

/// Gcf2 settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gcf2Config {
    pub gamma: f64,
    pub leakage_per_s: f64,
    pub k_adapt_initial_pa: f64,
    pub k_adapt_max_pa: f64,
}

/// Gcf3 settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gcf3Config {
    pub gamma_p: f64,
    pub gamma_i: f64,
    pub gamma_d: f64,
    pub leakage_per_s: f64,
    pub max_gain_ratio: f64,
}

/// Disturbance-command feed-forward settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrossFfConfig {
    pub gain: f64,
}

/// Start-up and shut-down timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceConfig {
    pub ramp_s: f64,
    pub taper_s: f64,
    pub enable_timeout_s: f64,
}

/// What a tripped limit detector does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    Indicate,
    Hold,
    Stop,
    Estop,
}

/// One limit detector: an upper and/or lower bound and its action.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limit {
    #[serde(default)]
    pub max: Option<f64>,
    #[serde(default)]
    pub min: Option<f64>,
    pub action: Action,
}

/// The whole bench configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchConfig {
    pub bus: BusConfig,
    pub nodes: NodeIds,
    #[serde(rename = "loop")]
    pub loop_: LoopConfig,
    pub timeouts: Timeouts,
    pub force_loop: ForceLoopConfig,
    pub disturbance_loop: DisturbanceLoopConfig,
    pub plant_constants: PlantConstants,
    pub gcf1: Gcf1Config,
    pub gcf2: Gcf2Config,
    pub gcf3: Gcf3Config,
    pub cross_ff: CrossFfConfig,
    pub sequence: SequenceConfig,
    pub limits: BTreeMap<String, Limit>,
}

/// The limit detectors hivc-bench knows (the names in `[limits]`).
pub const LIMIT_NAMES: &[&str] = &[
    "force_abs_n",
    "force_error_abs_n",
    "position_t_abs_m",
    "position_d_abs_m",
    "chamber_pressure_max_pa",
    "supply_pressure_min_pa",
    "valve_command_abs_v",
    "force_rate_abs_n_s",
];

/// The shipped `bench-profiles/bench.toml`.
pub const DEFAULT_BENCH_TOML: &str = include_str!("../bench-profiles/bench.toml");

/// The shipped bench configuration, for tests.
#[cfg(test)]
pub fn test_bench() -> BenchConfig {
    toml::from_str(DEFAULT_BENCH_TOML).expect("bench.toml")
}

impl BenchConfig {
    /// The loop period.
    pub fn period_s(&self) -> f64 {
        1.0 / self.loop_.rate_hz
    }

    /// The bus map folded onto the configured number of buses.
    pub fn bus_map(&self) -> BusMap {
        self.bus.map.fit(self.bus_count())
    }

    /// Number of buses in use (the sim follows the map: one or two in-memory buses).
    pub fn bus_count(&self) -> usize {
        if self.bus.is_sim() {
            self.bus.map.bus_count().min(2)
        } else {
            self.bus.interfaces.len().clamp(1, 2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_bench_config_parses_and_names_known_limits() {
        let c: BenchConfig = toml::from_str(DEFAULT_BENCH_TOML).unwrap();
        assert_eq!(c.loop_.rate_hz, 1000.0);
        assert!(c.bus.is_sim());
        assert_eq!(c.bus_count(), 2);
        for name in c.limits.keys() {
            assert!(LIMIT_NAMES.contains(&name.as_str()), "{name}");
        }
        assert_eq!(c.limits.len(), LIMIT_NAMES.len());
    }
}
