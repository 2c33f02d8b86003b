//! Any text as a profile: parsed and validated against the shipped bench configuration, and
//! any text as a bench configuration. Each must be accepted or refused with an error, never
//! panic.
#![no_main]

use bench_config::BenchConfig;
use hivc_bench::plan::profile;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let bench = BenchConfig::shipped();
    let _ = profile::parse(text, std::path::Path::new("fuzz.toml"), &bench);
    let _ = BenchConfig::parse(text, std::path::Path::new("bench.toml"));
});
