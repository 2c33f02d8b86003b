//! Fault injection: the faults of a run (the schema is `bench_config::faults`) as a schedule
//! in bench time. Pure data; the emulator asks it what is active at a given time, so
//! lock-step fault runs stay deterministic.

use bench_config::faults::{Fault, FaultKind};
use drivers::nodes::Device;

/// The faults of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultSchedule {
    pub faults: Vec<Fault>,
}

impl FaultSchedule {
    /// The first active fault of `kind` that concerns `dev`.
    pub fn active(&self, kind: FaultKind, dev: Option<Device>, t_s: f64) -> Option<&Fault> {
        self.faults
            .iter()
            .find(|f| f.kind == kind && f.active(t_s) && dev.is_none_or(|d| f.hits(d)))
    }
}
