//! What the records say: running metrics and the enhancement ratio (`metrics`), frequency
//! responses by H1 with coherence (`response`), and the linearised bench beside every
//! measurement (`model`), limit cycles (`oscillation`). Pure functions of records and configuration.
//!
//! May use: rt, plan.

pub mod metrics;
pub mod model;
pub mod oscillation;
pub mod response;
pub mod stability;
