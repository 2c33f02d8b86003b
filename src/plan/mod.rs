//! Before anything moves: the bench configuration, the plant and the profile, read once and
//! validated into types (finite, in range, cross-checked), expanded into a `RunPlan` whose
//! cost is known. Errors name `file:line:col`. Pure but for reading the files.

pub mod budget;
pub mod disturbance;
pub mod profile;
pub mod spec;

pub use bench_config::{BenchConfig, RawBench};
