//! The controller's compute time per cycle in the real-time loop (from the complete TPDO set
//! to the record pushed), as `hivc-bench loopbench` measures it on the in-process emulator:
//! five trials of 5 s, the median of the per-trial p99s (goal ≤ 5 µs); the wake-up lateness
//! beside it. Run: `cargo bench --bench loop_compute` (HIVC_BENCH_SMOKE=1: one trial of 1 s).

use std::process::Command;

fn main() {
    let bin = env!("CARGO_BIN_EXE_hivc-bench");
    let smoke = std::env::var_os("HIVC_BENCH_SMOKE").is_some();
    let (seconds, trials) = if smoke { ("1", "1") } else { ("5", "5") };
    let out = std::env::temp_dir().join(format!("hivc-bench-loop-{}", std::process::id()));
    let o = Command::new(bin)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "loopbench",
            "--seconds",
            seconds,
            "--trials",
            trials,
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run hivc-bench loopbench");
    print!("{}", String::from_utf8_lossy(&o.stdout));
    eprint!("{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&out);
    assert!(o.status.success(), "loopbench failed");
}
