//! Before anything moves: the bench configuration, the plant and the profile, read once and
//! validated into types (finite, in range, cross-checked), expanded into a `RunPlan` whose
//! cost is known, and each run's `rt::spec::LoopSpec`. Errors name `file:line:col`. Pure
//! but for reading the files. `reference` documents every field (`hivc-bench schema`).
//!
//! May use: rt.

pub mod budget;
pub mod disturbance;
pub mod inputs;
pub mod profile;
pub mod reference;
pub mod spec;
pub mod units;
