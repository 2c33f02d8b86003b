//! How far Gcf2 and Gcf3 may raise the force loop's gain (issue #20). Both scale the loop
//! gain at zero load: Gcf3 the PID by up to `max_gain_ratio`, Gcf2 by up to
//! 1 + K_max / (2(p_s − p_0)) (U_cf2 = K_ad·U_PID / D). Their product must stay below the
//! gain margin of every plant the bench may be, with a reserve: the plant set is each of
//! `PLANT_SET`'s factors alone around the plant given, the margin is the smaller of the
//! measured (the loop-gain sweep, on the emulator) and the linearised whole bench's.
//! Pure: the measured margins come in, the model's are computed here.

use bench_config::BenchConfig;
use serde::Serialize;
use vcan_sim::PlantParams;

use crate::analysis::model::{self, ModelMargin};
use crate::rt::control::Mode;

/// The plant set: each factor alone (coupling stiffness, bulk modulus, supply, the tested
/// valve's gain).
pub const PLANT_SET: [(&str, f64); 8] = [
    ("coupling.k_n_m", 0.5),
    ("coupling.k_n_m", 2.0),
    ("fluid.beta_e_pa", 0.6),
    ("fluid.beta_e_pa", 1.2),
    ("fluid.p_s_pa", 0.7),
    ("fluid.p_s_pa", 1.2),
    ("tested.valve.k_sv_m_per_v", 0.8),
    ("tested.valve.k_sv_m_per_v", 1.2),
];

/// The combined factor keeps this share of the worst margin in reserve (1.1: 0.8 dB): the
/// set already holds the plant's spread; the reserve covers what the sweep and the model
/// disagree on (≤ 8 % on the emulator).
pub const SET_RESERVE: f64 = 1.1;

/// One plant of the set: its name (`nominal`, `coupling.k_n_m x2`), the margin measured by
/// the loop-gain sweep (none: not measured, or no phase crossover in the sweep) and the
/// model's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Variation {
    pub name: String,
    pub sweep_gain_margin: Option<f64>,
    pub sweep_phase_crossover_hz: Option<f64>,
    pub model: Option<ModelMargin>,
}

impl Variation {
    /// The smaller of the two margins.
    pub fn margin(&self) -> Option<f64> {
        let m = self.model.map(|m| m.gain_margin);
        match (self.sweep_gain_margin, m) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}

/// What the set allows, against what the bench asks for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AdaptiveBound {
    /// The plant with the smallest margin, and that margin.
    pub worst: String,
    pub worst_margin: f64,
    /// worst_margin / `SET_RESERVE`: the most Gcf2 and Gcf3 together may multiply the gain.
    pub allowed_factor: f64,
    /// The bench's: max_gain_ratio · (1 + k_adapt_max_pa / (2(p_s − p_0))).
    pub bench_factor: f64,
    /// bench_factor ≤ allowed_factor.
    pub within: bool,
    /// Gcf2's share of the bench's factor, 1 + K_max / (2(p_s − p_0)).
    pub gcf2_factor: f64,
}

impl AdaptiveBound {
    /// The largest `gcf3.max_gain_ratio` the set allows with the bench's Gcf2 bound.
    pub fn max_gain_ratio(&self) -> f64 {
        self.allowed_factor / self.gcf2_factor
    }
}

/// Gcf2's largest gain factor at zero load, 1 + K_max / (2(p_s − p_0)).
pub fn gcf2_factor(bench: &BenchConfig) -> f64 {
    let k = bench.plant_constants();
    1.0 + bench.gcf2().k_adapt_max_pa / (2.0 * (k.p_s_pa - k.p_0_pa))
}

/// Gcf2's and Gcf3's bounds together.
pub fn adaptive_factor(bench: &BenchConfig) -> f64 {
    bench.gcf3().max_gain_ratio * gcf2_factor(bench)
}

/// Why a bound cannot be given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoundError {
    #[error(
        "the force loop is unstable at its own gains on the plant {name} (gain margin {margin:.2} < 1): no Gcf2/Gcf3 bound can be given; lower force_loop.kp / kd or check the plant"
    )]
    UnstableAtGainOne { name: String, margin: f64 },
    #[error(
        "no margin could be found on any plant of the set (no phase crossover below 0.45 of the loop rate)"
    )]
    NoMargin,
}

/// The bound from the set's margins (the first the plant given).
pub fn bound(set: &[Variation], bench: &BenchConfig) -> Result<AdaptiveBound, BoundError> {
    let (worst, margin) = set
        .iter()
        .filter_map(|v| Some((v.name.clone(), v.margin()?)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or(BoundError::NoMargin)?;
    if margin < 1.0 {
        return Err(BoundError::UnstableAtGainOne {
            name: worst,
            margin,
        });
    }
    let (allowed_factor, bench_factor) = (margin / SET_RESERVE, adaptive_factor(bench));
    Ok(AdaptiveBound {
        worst,
        worst_margin: margin,
        allowed_factor,
        bench_factor,
        within: bench_factor <= allowed_factor,
        gcf2_factor: gcf2_factor(bench),
    })
}

/// The plants of the set around `plant`: (name, plant); the first is `plant` itself. A
/// factor that makes the plant invalid is left out.
pub fn plants(plant: &PlantParams) -> Vec<(String, PlantParams)> {
    let mut v = vec![("nominal".to_string(), *plant)];
    for (name, f) in PLANT_SET {
        let mut p = *plant;
        if p.scale(name, f).is_ok() {
            v.push((format!("{name} x{f}"), p));
        }
    }
    v
}

/// The model's margin of the uncompensated loop (the bench's own gains) on `plant`, with
/// the commands acting when the bench's valves take them (`command_delay_periods`).
pub fn model_margin(bench: &BenchConfig, plant: &PlantParams) -> Option<ModelMargin> {
    model_margin_at(bench, plant, command_delay_periods(bench))
}

/// How long after its samples the tested valve acts on a command, in periods: one with
/// synchronous RPDOs (CANopen's SYNC semantics), its arrival after the SYNC with
/// `pdo.valve_rpdo = "on_receipt"` (the bus model's, 0.615 on the shipped two buses).
pub fn command_delay_periods(bench: &BenchConfig) -> f64 {
    match bench.raw().pdo.valve_rpdo {
        bench_config::RpdoTiming::Sync => model::SYNC_DELAY_PERIODS,
        bench_config::RpdoTiming::OnReceipt => {
            bench.command_arrival_s(bench.bus_count())[0] / bench.period_s()
        }
    }
}

/// As `model_margin` with the commands acting `delay_periods` after their samples.
pub fn model_margin_at(
    bench: &BenchConfig,
    plant: &PlantParams,
    delay_periods: f64,
) -> Option<ModelMargin> {
    let ctl = model::Controller::new(bench, bench.plant_constants(), Mode::None)?;
    let kp_d = bench.disturbance_loop().kp_v_per_m;
    model::model_margin(&model::linearise_bench(plant), &ctl, kp_d, delay_periods)
}

/// The transport delay as a design choice (the model only): for a command delay (periods),
/// the margin on the plant given, the worst over the set and the Gcf2 × Gcf3 factor it allows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DelayStudy {
    pub delay_periods: f64,
    pub nominal_margin: Option<f64>,
    pub worst_margin: Option<f64>,
    pub allowed_factor: Option<f64>,
}

/// The delays compared: SYNC semantics (1), a command sent 0.6 of a period after its
/// samples (the receive deadline, then the computation) to valves that apply it at once, and
/// none.
pub const STUDY_DELAYS: [f64; 3] = [1.0, 0.6, 0.0];

/// The model's margins for each of `STUDY_DELAYS` over the set around `plant`.
pub fn delay_study(bench: &BenchConfig, plant: &PlantParams) -> Vec<DelayStudy> {
    let set = plants(plant);
    STUDY_DELAYS
        .iter()
        .map(|&d| {
            let margins: Vec<Option<f64>> = set
                .iter()
                .map(|(_, p)| model_margin_at(bench, p, d).map(|m| m.gain_margin))
                .collect();
            let worst = margins.iter().flatten().copied().reduce(f64::min);
            DelayStudy {
                delay_periods: d,
                nominal_margin: margins[0],
                worst_margin: worst,
                allowed_factor: worst.map(|w| w / SET_RESERVE),
            }
        })
        .collect()
}

/// The set around `plant` with the model's margins only (what `check` can know without
/// running the bench).
pub fn model_set(bench: &BenchConfig, plant: &PlantParams) -> Vec<Variation> {
    plants(plant)
        .into_iter()
        .map(|(name, p)| Variation {
            name,
            sweep_gain_margin: None,
            sweep_phase_crossover_hz: None,
            model: model_margin(bench, &p),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gcf2's factor is 1 + 1e6 / (2 · 9.5e6) with the shipped constants: the bench's
    /// combined factor is the Gcf3 ratio times it; the model's worst plant is the stiff
    /// coupling (the issue measured a margin of about 1.33 there).
    #[test]
    fn the_bound_is_the_worst_plants_margin_less_the_reserve() {
        let bench = BenchConfig::shipped();
        assert!((gcf2_factor(&bench) - (1.0 + 1e6 / 1.9e7)).abs() < 1e-12);
        let set = model_set(&bench, &PlantParams::default());
        assert_eq!(set.len(), 9);
        let b = bound(&set, &bench).unwrap();
        assert_eq!(b.worst, "coupling.k_n_m x2");
        assert!((1.25..1.40).contains(&b.worst_margin), "{b:?}");
        assert_eq!(b.allowed_factor, b.worst_margin / SET_RESERVE);
        // a measured margin below the model's takes over
        let mut measured = set.clone();
        measured[0].sweep_gain_margin = Some(1.2);
        let m = bound(&measured, &bench).unwrap();
        assert_eq!((m.worst.as_str(), m.worst_margin), ("nominal", 1.2));
        // a plant unstable at the loop's own gains: said so, no bound
        measured[0].sweep_gain_margin = Some(0.9);
        let e = bound(&measured, &bench).unwrap_err();
        assert!(
            e.to_string()
                .contains("unstable at its own gains on the plant nominal"),
            "{e}"
        );
        assert_eq!(bound(&[], &bench), Err(BoundError::NoMargin));
    }

    /// A shorter transport delay buys margin: each plant's margin grows as the delay falls
    /// (the linear model: 1.94 at one period, 2.24 at 0.6, 3.02 without, nominal).
    #[test]
    fn a_shorter_command_delay_raises_every_margin() {
        let bench = BenchConfig::shipped();
        let s = delay_study(&bench, &PlantParams::default());
        assert_eq!(s.len(), 3);
        let nominal: Vec<f64> = s.iter().map(|d| d.nominal_margin.unwrap()).collect();
        for (got, want) in nominal.iter().zip([1.94, 2.24, 3.02]) {
            assert!((got / want - 1.0).abs() < 0.03, "{nominal:?}");
        }
        assert!(
            s.windows(2).all(|w| w[1].worst_margin > w[0].worst_margin),
            "{s:?}"
        );
        assert_eq!(
            s[0].worst_margin,
            bound(&model_set(&bench, &PlantParams::default()), &bench)
                .ok()
                .map(|b| b.worst_margin)
        );
    }
}
