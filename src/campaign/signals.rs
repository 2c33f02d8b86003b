//! Terminating signals: SIGINT, SIGTERM, SIGHUP (a closed terminal or tmux window), SIGQUIT,
//! SIGUSR1 and SIGUSR2 all ask for the same safe stop (signal-hook stores the signal's number
//! where the loop reads it). Nothing else happens in the handler.

use std::sync::Arc;
use std::sync::atomic::AtomicUsize;

use signal_hook::consts::signal::{SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2};

/// The signals that stop a campaign safely.
pub const STOP_SIGNALS: [i32; 6] = [SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR1, SIGUSR2];

/// Registers every stop signal to store its number in `flag`.
pub fn install(flag: &Arc<AtomicUsize>) -> std::io::Result<()> {
    for s in STOP_SIGNALS {
        signal_hook::flag::register_usize(s, flag.clone(), s as usize)?;
    }
    Ok(())
}

/// What a campaign needs before it moves, once: the stop signals stored in a new set of
/// flags, and the panic hook for the buses of `cfg`.
pub fn arm(cfg: &bench_config::BenchConfig) -> std::io::Result<Arc<crate::rt::cycle::Flags>> {
    let flags = Arc::new(crate::rt::cycle::Flags::default());
    install(&flags.signal)?;
    super::safety::install_panic_hook(cfg);
    Ok(flags)
}
