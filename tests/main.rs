//! hivc-bench's integration tests: one binary (it links the crate once), a module per
//! topic. The vcan VM harness is a module too, built with `--features vm-tests`.

mod common;

mod adaptation;
mod boot;
mod browse;
mod calibration;
mod candump;
mod check_errors;
mod csv_options;
mod devices;
mod digests;
mod e2e_smoke;
mod eds;
mod files;
mod force_loop;
mod frequency_response;
mod hostile;
mod identify;
mod layout;
mod limits;
mod manual;
mod margin;
mod oscillation;
mod own_motion;
mod pairing;
mod parallel;
mod paths;
mod preflight;
mod reference;
mod replay;
mod report;
mod results;
mod run_ends;
mod safety;
mod sdo;
mod shards;
mod tare;
mod tui_tmux;
#[cfg(feature = "vm-tests")]
mod vcan_vm;
