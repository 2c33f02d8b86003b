//! The last line of defence: a panic in any thread commands the valves safe. The hook opens
//! fresh sockets (the loop's own may be mid-use), sends both valves a disable command with a
//! 0 V spool and NMT stop to every node, and asks the loop (if it still runs) for an e-stop.
//! The campaign then writes the manifest with the reason; the recorder keeps the log.

use std::sync::OnceLock;
use std::sync::atomic::Ordering;

use drivers::Bus;
use drivers::canopen::{self, NmtCommand};
use drivers::devices::ValveCommand;
use drivers::nodes::{BusMap, Device, NodeIds};
use drivers::socketcan_bus::{RxFilter, SocketCanBus};

struct SafeStop {
    ifaces: Vec<String>,
    nodes: NodeIds,
    map: BusMap,
}

static SAFE_STOP: OnceLock<SafeStop> = OnceLock::new();

/// Installs the hook (once per process) for the buses of `cfg`.
pub fn install_panic_hook(cfg: &crate::config::BenchConfig) {
    let ifaces = if cfg.bus.is_sim() {
        Vec::new()
    } else {
        cfg.bus.interfaces.clone()
    };
    if SAFE_STOP
        .set(SafeStop {
            ifaces,
            nodes: cfg.nodes,
            map: cfg.bus_map(),
        })
        .is_err()
    {
        return;
    }
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        crate::run::ESTOP_REQUESTED.store(true, Ordering::Relaxed);
        previous(info);
        if let Some(s) = SAFE_STOP.get() {
            eprintln!("{}", command_safe(s));
        }
    }));
}

fn command_safe(s: &SafeStop) -> String {
    if s.ifaces.is_empty() {
        return "panic: in-process emulator; its valves hold fail-safe by themselves (no SYNC, no heartbeat)".into();
    }
    let mut sent = Vec::new();
    for (b, iface) in s.ifaces.iter().enumerate() {
        let Ok(mut bus) = SocketCanBus::open(iface, false, &RxFilter::Ids(Vec::new())) else {
            sent.push(format!("{iface}: cannot open"));
            continue;
        };
        for d in [Device::ValveT, Device::ValveD] {
            if s.map.of(d) == b
                && let Ok(f) = (ValveCommand {
                    control: 0,
                    spool_cmd_v: 0.0,
                })
                .encode(s.nodes.rpdo(d))
            {
                let _ = bus.send(&f);
            }
        }
        let _ = bus.send(&canopen::nmt_frame(NmtCommand::Stop, 0));
        sent.push(format!("{iface}: valves disabled, NMT stop"));
    }
    format!("panic: valves commanded safe ({})", sent.join("; "))
}
