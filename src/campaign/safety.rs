//! The last line of defence for panics outside the loop thread (the loop catches its own and
//! commands the valves safe on its own bus). The hook raises `PANICKED`, which the loop turns
//! into an e-stop, and on SocketCAN opens fresh sockets to send both valves a disable command
//! with a 0 V spool, a SYNC so the devices apply it at once, and NMT stop to every node.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use bench_config::BenchConfig;
use drivers::canopen::{self, NmtCommand};
use drivers::devices::ValveCommand;
use drivers::nodes::{BusMap, Device, NodeIds};
use drivers::socketcan_bus::{RxFilter, SocketCanBus};

/// Raised by the panic hook; a hook can only reach a static.
pub static PANICKED: AtomicBool = AtomicBool::new(false);

struct SafeStop {
    ifaces: Vec<String>,
    nodes: NodeIds,
    map: BusMap,
}

static SAFE_STOP: OnceLock<SafeStop> = OnceLock::new();

/// Installs the hook (once per process) for the buses of `cfg`.
pub fn install_panic_hook(cfg: &BenchConfig) {
    let ifaces = if cfg.is_sim() {
        Vec::new()
    } else {
        cfg.bus().interfaces.clone()
    };
    let stop = SafeStop {
        ifaces,
        nodes: cfg.nodes(),
        map: cfg.bus_map(),
    };
    if SAFE_STOP.set(stop).is_err() {
        return;
    }
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        PANICKED.store(true, Ordering::Relaxed);
        previous(info);
        if let Some(s) = SAFE_STOP.get() {
            // never `eprintln!` in a hook: it panics on a closed stderr, and that aborts
            crate::output::terminal::say_err(&command_safe(s));
        }
    }));
}

fn command_safe(s: &SafeStop) -> String {
    if s.ifaces.is_empty() {
        return "panic: in-process emulator; the loop commands its valves safe (and without SYNC or heartbeat they hold fail-safe)".into();
    }
    let mut sent = Vec::new();
    for (b, iface) in s.ifaces.iter().enumerate() {
        let Ok(mut bus) = SocketCanBus::open(iface, false, &RxFilter::Ids(Vec::new())) else {
            sent.push(format!("{iface}: cannot open"));
            continue;
        };
        for d in [Device::ValveT, Device::ValveD] {
            // DISABLED (CiA 408): the fail-safe spool, whatever the set-point's scaling
            let cmd = ValveCommand {
                control: drivers::devices::control_word::DISABLED,
                spool_cmd_v: 0.0,
            };
            if s.map.of(d) == b
                && let Ok(f) = cmd.encode(s.nodes.rpdo(d), &Default::default())
            {
                let _ = bus.send(&f);
            }
        }
        let _ = bus.send(&canopen::sync_frame(1));
        let _ = bus.send(&canopen::nmt_frame(NmtCommand::Stop, 0));
        sent.push(format!("{iface}: valves disabled, SYNC, NMT stop"));
    }
    format!("panic: valves commanded safe ({})", sent.join("; "))
}
