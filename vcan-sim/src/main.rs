//! `vcan-sim`: the emulated bench as its own process on SocketCAN (vcan or a real bus).
//! tokio multiplexes the sockets, the wall-clock tick (real-time mode) and the signals;
//! the emulator itself is the same deterministic library the controller runs in-process.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use drivers::Bus;
use drivers::config::BenchConfig;
use drivers::config::located::{Checker, FieldPath};
use drivers::socketcan_bus::{RxFilter, SocketCanBus};
use tokio::io::unix::AsyncFd;
use tokio::signal::unix::{SignalKind, signal};
use vcan_sim::faults::{Fault, FaultSchedule};
use vcan_sim::{Emulator, EmulatorConfig, Event, PlantParams};

#[derive(Parser)]
#[command(
    name = "vcan-sim",
    version,
    about = "The two-cylinder HIVC bench emulated on SocketCAN"
)]
struct Args {
    /// First (or only) CAN interface: the tested side.
    #[arg(long)]
    can: String,
    /// Second CAN interface: the disturbance side and the supply unit.
    #[arg(long)]
    can2: Option<String>,
    /// Plant parameters.
    #[arg(long, default_value = "bench-profiles/plant.toml")]
    plant: PathBuf,
    /// Bench configuration to read node IDs, bus map and loop rate from.
    #[arg(long)]
    bench: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The plant advances exactly one period per SYNC (default).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// The plant follows the wall clock (and keeps moving if SYNC stops).
    #[arg(long)]
    realtime: bool,
    /// Open CAN FD sockets (the interfaces need MTU 72).
    #[arg(long)]
    fd: bool,
    /// Valves go to HOLD when no SYNC arrives for this long (wall clock). Default: 100 ms in
    /// real-time mode, off in lock-step (the plant cannot move without SYNC there, and a
    /// slow host would trip it).
    #[arg(long)]
    sync_timeout_ms: Option<u64>,
    /// A fault: KIND[:DEVICE]@AT_S[+DURATION_S][*VALUE], e.g. dropout:position_d@3. Repeatable.
    #[arg(long = "fault")]
    faults: Vec<String>,
}

fn print_event(e: &Event, t_s: f64) {
    let what = match e {
        Event::Nmt(d, s) => format!("{} NMT {:?}", d.name(), s),
        Event::Valve(d, s) => format!("{} valve {:?}", d.name(), s),
        Event::Emcy(d, code) => format!("{} EMCY 0x{code:04X}", d.name()),
        Event::FaultStarted(k) => format!("fault {k:?} begins"),
    };
    println!("[{t_s:9.3} s] {what}");
}

fn setup(args: &Args) -> Result<(Emulator, Vec<SocketCanBus>), String> {
    let bench = match &args.bench {
        Some(p) => BenchConfig::load(p).map_err(|e| e.to_string())?,
        None => BenchConfig::shipped(),
    };
    let plant = PlantParams::load(&args.plant, bench.period_s()).map_err(|e| e.to_string())?;
    let ifaces: Vec<&str> = std::iter::once(args.can.as_str())
        .chain(args.can2.as_deref())
        .collect();
    let mut faults = Vec::new();
    let mut c = Checker::default();
    for (i, spec) in args.faults.iter().enumerate() {
        let f = Fault::parse(spec)?;
        f.validate(
            &FieldPath::root().key("--fault").index(i),
            ifaces.len(),
            f64::MAX,
            &mut c,
        );
        faults.push(f);
    }
    c.finish(()).map_err(|e| {
        e.iter()
            .map(|e| e.to_string())
            .collect::<Vec<_>>()
            .join("; ")
    })?;
    let cfg = EmulatorConfig::from_bench(&bench, ifaces.len(), !args.realtime);
    let nodes = cfg.nodes;
    let emu = Emulator::new(plant, cfg, args.seed, FaultSchedule { faults });
    let buses = ifaces
        .iter()
        .map(|i| {
            SocketCanBus::open(i, args.fd, &RxFilter::Ids(nodes.device_rx_ids()))
                .map_err(|e| format!("cannot open CAN interface `{i}`: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((emu, buses))
}

fn flush(emu: &mut Emulator, buses: &mut [AsyncFd<SocketCanBus>], overflow: &mut u64) {
    let n = buses.len();
    for (b, f) in emu.drain_outbox() {
        if buses[b.min(n - 1)].get_mut().send(&f).is_err() {
            *overflow += 1;
        }
    }
    let t = emu.time_s();
    for e in emu.drain_events() {
        print_event(&e, t);
    }
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> ExitCode {
    let args = Args::parse();
    let (mut emu, sockets) = match setup(&args) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("vcan-sim: {e}");
            return ExitCode::from(2);
        }
    };
    // SAFETY: each SocketCanBus owns its socket; the fd stays open and unchanged for as long
    // as the AsyncFd owns the bus.
    let buses: Result<Vec<AsyncFd<SocketCanBus>>, _> = sockets
        .into_iter()
        .map(|b| unsafe { AsyncFd::register(b) })
        .collect();
    let mut buses = match buses {
        Ok(v) => v,
        Err(e) => {
            eprintln!("vcan-sim: cannot register the CAN sockets with tokio: {e}");
            return ExitCode::from(2);
        }
    };
    let (Ok(mut term), Ok(mut int)) = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) else {
        eprintln!("vcan-sim: cannot install signal handlers");
        return ExitCode::from(2);
    };
    let mode = if args.realtime {
        "real-time"
    } else {
        "lock-step"
    };
    println!(
        "vcan-sim: {} bus(es) [{}{}], {mode}, seed {}",
        buses.len(),
        args.can,
        args.can2
            .as_deref()
            .map(|c| format!(", {c}"))
            .unwrap_or_default(),
        args.seed
    );
    let mut overflow = 0u64;
    flush(&mut emu, &mut buses, &mut overflow);
    let period_s = emu.period_s();
    let period = Duration::from_secs_f64(period_s);
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    // Wall time that corresponds to bench time 0; re-anchored when a reset (the start of a
    // run) power-cycles the bench, so the plant does not race to catch up.
    let mut start = Instant::now();
    let mut last_t = 0.0f64;
    let mut last_sync_wall: Option<Instant> = None;
    let mut syncs_seen = 0u64;
    let mut comm_lost = false;
    let sync_timeout = args
        .sync_timeout_ms
        .or(args.realtime.then_some(100))
        .filter(|&ms| ms > 0)
        .map(Duration::from_millis);
    loop {
        let two = buses.len() > 1;
        let (first, rest) = buses.split_at_mut(1);
        tokio::select! {
            r = first[0].readable_mut() => {
                if let Ok(mut g) = r {
                    g.clear_ready();
                    drain(g.get_inner_mut(), 0, &mut emu);
                }
            }
            r = async { if two { rest[0].readable_mut().await } else { std::future::pending().await } } => {
                if let Ok(mut g) = r {
                    g.clear_ready();
                    drain(g.get_inner_mut(), 1, &mut emu);
                }
            }
            _ = tick.tick() => {
                if args.realtime {
                    if emu.time_s() < last_t {
                        start = Instant::now() - Duration::from_secs_f64(emu.time_s());
                    }
                    let target = start.elapsed().as_secs_f64();
                    while emu.time_s() + period_s <= target + 1e-9 {
                        emu.advance(period_s);
                    }
                    last_t = emu.time_s();
                }
            }
            _ = term.recv() => break,
            _ = int.recv() => break,
        }
        if emu.syncs() != syncs_seen {
            syncs_seen = emu.syncs();
            last_sync_wall = Some(Instant::now());
            comm_lost = false;
        }
        if !comm_lost
            && sync_timeout.is_some_and(|to| last_sync_wall.is_some_and(|t| t.elapsed() > to))
        {
            comm_lost = true;
            println!(
                "[{:9.3} s] SYNC lost for {:?}: valves to HOLD",
                emu.time_s(),
                sync_timeout.unwrap_or_default()
            );
            emu.communication_lost();
        }
        flush(&mut emu, &mut buses, &mut overflow);
    }
    let c: Vec<String> = buses
        .iter()
        .map(|b| {
            let (b, c) = (b.get_ref(), b.get_ref().counters());
            format!(
                "{} tx {} rx {} overflow {}",
                b.iface(),
                c.tx_frames,
                c.rx_frames,
                c.tx_overflow
            )
        })
        .collect();
    println!(
        "vcan-sim: stopped after {} SYNCs, {:.3} s bench time; {}; device rejects {}",
        emu.syncs(),
        emu.time_s(),
        c.join("; "),
        emu.rejects.total()
    );
    ExitCode::SUCCESS
}

fn drain(bus: &mut SocketCanBus, b: usize, emu: &mut Emulator) {
    while let Ok(Some(f)) = bus.try_recv() {
        emu.on_frame(b, &f.frame);
    }
}
