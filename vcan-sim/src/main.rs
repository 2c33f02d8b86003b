//! `vcan-sim`: the emulated bench as its own process on SocketCAN (vcan or a real bus).
//! tokio multiplexes socketcan's own async sockets, the wall-clock tick (real-time mode) and
//! the signals; the emulator itself is the same deterministic library the controller runs
//! in-process, configured from the same bench.toml schema.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use bench_config::BenchConfig;
use bench_config::faults::Fault;
use bench_config::located::{Checker, FieldPath};
use clap::Parser;
use drivers::socketcan_bus::{from_socketcan, id_filters, to_socketcan};
use socketcan::SocketOptions;
use socketcan::tokio::CanFdSocket;
use tokio::signal::unix::{SignalKind, signal};
use vcan_sim::faults::FaultSchedule;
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
    /// Bench configuration (node IDs, bus map, loop rate, heartbeats); the shipped one if none.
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
    /// Valves go to HOLD when no SYNC arrives for this long (wall clock). Default: 100 ms in
    /// real-time mode, off in lock-step (the plant cannot move without SYNC there, and a
    /// slow host would trip it).
    #[arg(long)]
    sync_timeout_ms: Option<u64>,
    /// A fault: KIND[:DEVICE]@AT_S[+DURATION_S][*VALUE], e.g. dropout:position_d@3. Repeatable.
    #[arg(long = "fault")]
    faults: Vec<String>,
}

/// A line on stdout; a closed pipe (`| head`) is no reason to panic the bench.
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout().lock(), "{line}");
}

/// A line on stderr, ignoring a closed stream.
fn say_err(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

fn print_event(e: &Event, t_s: f64) {
    let what = match e {
        Event::Nmt(d, s) => format!("{} NMT {:?}", d.name(), s),
        Event::Valve(d, s) => format!("{} valve {:?}", d.name(), s),
        Event::Emcy(d, code) => format!("{} EMCY 0x{code:04X}", d.name()),
        Event::FaultStarted(k) => format!("fault {k:?} begins"),
    };
    say(&format!("[{t_s:9.3} s] {what}"));
}

/// The emulator and its sockets, from the command line (errors are bad input).
fn setup(args: &Args) -> Result<(Emulator, Vec<CanFdSocket>), String> {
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
        let f = Fault::parse(spec).map_err(|e| e.to_string())?;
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
    let filters = id_filters(&cfg.nodes.device_rx_ids());
    let emu = Emulator::new(plant, cfg, args.seed, FaultSchedule { faults });
    let socks = ifaces
        .iter()
        .map(|i| {
            let s = CanFdSocket::open(i)
                .map_err(|e| format!("cannot open CAN interface `{i}`: {e}"))?;
            s.set_filters(&filters)
                .map_err(|e| format!("{i}: cannot set the kernel filter: {e}"))?;
            Ok(s)
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok((emu, socks))
}

/// The emulator between its sockets and the clock.
struct Shell {
    emu: Emulator,
    socks: Vec<CanFdSocket>,
    overflow: u64,
    tx: Vec<u64>,
    rx: Vec<u64>,
    realtime: bool,
    /// Wall time of bench time 0; re-anchored when a reset (the start of a run)
    /// power-cycles the bench, so the plant does not race to catch up.
    start: Instant,
    last_t: f64,
    syncs_seen: u64,
    last_sync: Option<Instant>,
    comm_lost: bool,
    sync_timeout: Option<Duration>,
}

impl Shell {
    /// Frames received on bus `b`.
    fn on_frame(&mut self, b: usize, f: &socketcan::CanAnyFrame) {
        self.rx[b] += 1;
        if let Some(frame) = from_socketcan(f) {
            self.emu.on_frame(b, &frame);
        }
    }

    /// The outbox to the sockets (a full queue is a counted overflow), events to stdout.
    fn flush(&mut self) {
        let n = self.socks.len();
        for (b, f) in self.emu.drain_outbox() {
            let b = b.min(n - 1);
            match to_socketcan(&f).map(|f| self.socks[b].try_write_frame(&f)) {
                Ok(Ok(())) => self.tx[b] += 1,
                _ => self.overflow += 1,
            }
        }
        let t = self.emu.time_s();
        for e in self.emu.drain_events() {
            print_event(&e, t);
        }
    }

    /// The real-time clock: the plant follows the wall.
    fn tick(&mut self) {
        if !self.realtime {
            return;
        }
        let period_s = self.emu.period_s();
        if self.emu.time_s() < self.last_t {
            self.start = Instant::now() - Duration::from_secs_f64(self.emu.time_s());
        }
        let target = self.start.elapsed().as_secs_f64();
        while self.emu.time_s() + period_s <= target + 1e-9 {
            self.emu.advance(period_s);
        }
        self.last_t = self.emu.time_s();
    }

    /// The valves' SYNC watchdog (wall clock).
    fn watch_sync(&mut self) {
        if self.emu.syncs() != self.syncs_seen {
            self.syncs_seen = self.emu.syncs();
            self.last_sync = Some(Instant::now());
            self.comm_lost = false;
        }
        let lost = self
            .sync_timeout
            .is_some_and(|to| self.last_sync.is_some_and(|t| t.elapsed() > to));
        if lost && !self.comm_lost {
            self.comm_lost = true;
            say(&format!(
                "[{:9.3} s] SYNC lost for {:?}: valves to HOLD",
                self.emu.time_s(),
                self.sync_timeout.unwrap_or_default()
            ));
            self.emu.communication_lost();
        }
    }

    fn report(&self) -> String {
        let buses: Vec<String> = (0..self.socks.len())
            .map(|b| format!("bus {b} tx {} rx {}", self.tx[b], self.rx[b]))
            .collect();
        format!(
            "vcan-sim: stopped after {} SYNCs, {:.3} s bench time; {}; tx overflow {}; device rejects {}",
            self.emu.syncs(),
            self.emu.time_s(),
            buses.join("; "),
            self.overflow,
            self.emu.rejects.total()
        )
    }
}

/// Reads the next frame of bus 1, or never (one bus).
async fn second(socks: &[CanFdSocket]) -> std::io::Result<socketcan::CanAnyFrame> {
    match socks.get(1) {
        Some(s) => s.read_frame().await,
        None => std::future::pending().await,
    }
}

async fn serve(mut sh: Shell) -> Result<String, String> {
    let (mut term, mut int) = match (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) {
        (Ok(t), Ok(i)) => (t, i),
        _ => return Err("cannot install signal handlers".into()),
    };
    let mut tick = tokio::time::interval(Duration::from_secs_f64(sh.emu.period_s()));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    sh.flush();
    loop {
        tokio::select! {
            r = sh.socks[0].read_frame() => match r {
                Ok(f) => sh.on_frame(0, &f),
                Err(e) => return Err(format!("bus 0: {e}")),
            },
            r = second(&sh.socks) => match r {
                Ok(f) => sh.on_frame(1, &f),
                Err(e) => return Err(format!("bus 1: {e}")),
            },
            _ = tick.tick() => sh.tick(),
            _ = term.recv() => break,
            _ = int.recv() => break,
        }
        sh.watch_sync();
        sh.flush();
    }
    Ok(sh.report())
}

#[tokio::main(flavor = "current_thread")]
async fn main() -> ExitCode {
    let args = Args::parse();
    let (emu, socks) = match setup(&args) {
        Ok(x) => x,
        Err(e) => {
            say_err(&format!("vcan-sim: {e}"));
            return ExitCode::from(2);
        }
    };
    let mode = if args.realtime {
        "real-time"
    } else {
        "lock-step"
    };
    let names = std::iter::once(args.can.clone())
        .chain(args.can2.clone())
        .collect::<Vec<_>>();
    say(&format!(
        "vcan-sim: {} bus(es) [{}], {mode}, seed {}",
        socks.len(),
        names.join(", "),
        args.seed
    ));
    let n = socks.len();
    let shell = Shell {
        emu,
        socks,
        overflow: 0,
        tx: vec![0; n],
        rx: vec![0; n],
        realtime: args.realtime,
        start: Instant::now(),
        last_t: 0.0,
        syncs_seen: 0,
        last_sync: None,
        comm_lost: false,
        sync_timeout: args
            .sync_timeout_ms
            .or(args.realtime.then_some(100))
            .filter(|&ms| ms > 0)
            .map(Duration::from_millis),
    };
    match serve(shell).await {
        Ok(report) => {
            say(&report);
            ExitCode::SUCCESS
        }
        Err(e) => {
            say_err(&format!("vcan-sim: {e}"));
            ExitCode::from(1)
        }
    }
}
