//! Any text as a profile: parsed and validated against the shipped bench configuration.
//! It must be accepted or refused with an error, never panic.
#![no_main]

use hivc_bench::config::{BenchConfig, DEFAULT_BENCH_TOML};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let bench: BenchConfig = toml::from_str(DEFAULT_BENCH_TOML).expect("bench.toml");
    let _ = hivc_bench::profile::parse(text, std::path::Path::new("fuzz.toml"), &bench);
});
