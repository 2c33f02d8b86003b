//! The loop's one input contract: everything a run of the loop reads, built once by `plan`
//! before the run starts (its timing included). The loop reads nothing else: no bench file,
//! no profile, no emulator.

use std::sync::Arc;

use bench_config::faults::Fault;
use bench_config::{ControlConfig, LoadPressureSource, PlantConstants};

use super::control::Mode;
use super::io::IoConfig;
use super::reference::{Injection, Trajectory};
use super::sequencer::{SequencerConfig, Timing};
use super::supervisor::SupervisorConfig;

/// One run of the loop, fully specified.
#[derive(Debug, Clone)]
pub struct LoopSpec {
    pub rate_hz: f64,
    /// Lock-step: the bench answers every SYNC before the next (no wall clock).
    pub lockstep: bool,
    pub io: IoConfig,
    pub supervisor: SupervisorConfig,
    pub sequencer: SequencerConfig,
    /// The bench's controllers (gains, compensators, the plant constants).
    pub control: ControlConfig,
    pub mode: Mode,
    /// The compensators' model of the plant (the bench's, or a robustness run's `model.*`).
    pub model: PlantConstants,
    /// Where Gcf1 and Gcf2 take the load pressure from.
    pub load_pressure: LoadPressureSource,
    pub trajectory: Arc<Trajectory>,
    /// A sine added to the tested valve's command (loop-gain measurement), if any.
    pub injection: Option<Injection>,
    pub self_faults: SelfFaults,
}

impl LoopSpec {
    pub fn period_s(&self) -> f64 {
        self.control.period_s
    }

    pub fn timing(&self) -> &Timing {
        &self.sequencer.timing
    }
}

/// Fault injection on the controller itself (tests of the panic path and the overrun
/// watchdog), from the run's faults.
#[derive(Debug, Clone, Copy, Default)]
pub struct SelfFaults {
    /// The loop thread panics at this cycle.
    pub panic_at: Option<u64>,
    /// Every cycle takes longer while this fault is active.
    pub stall: Option<Fault>,
}
