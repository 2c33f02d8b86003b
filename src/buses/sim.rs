//! The in-process bench as a transport: in-memory buses with the emulator (vcan-sim's
//! library) as the second node. It implements `rt::transport::Transport` from outside `rt`,
//! so the loop cannot tell it from a real bus: the emulator runs when the controller waits
//! for frames, so the exchange is deterministic.

use drivers::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use drivers::devices::ValveState;
use drivers::frame::Frame;
use drivers::mem_bus::MemBus;
use vcan_sim::Emulator;

use crate::rt::transport::Transport;

const CONTROLLER: usize = 0;
const EMULATOR: usize = 1;

/// The in-process bench: in-memory buses with the emulator as the second node. The emulator
/// runs when the controller waits for frames, so the exchange is deterministic.
pub struct SimTransport {
    buses: Vec<MemBus>,
    emu: Emulator,
}

impl SimTransport {
    /// Wraps an emulator on `n` in-memory buses.
    pub fn new(emu: Emulator, n: usize, fd: bool) -> Self {
        Self {
            buses: (0..n.max(1)).map(|_| MemBus::new(2, 4096, fd)).collect(),
            emu,
        }
    }

    /// The emulated bench (tests look into its devices' dictionaries).
    pub fn emulator(&self) -> &Emulator {
        &self.emu
    }

    /// Delivers the controller's frames to the emulator and the emulator's back (also what
    /// it had queued on its own, its power-on boot-up messages); false when nothing moved.
    fn pump(&mut self) -> bool {
        let mut any = false;
        for b in 0..self.buses.len() {
            while let Some(f) = self.buses[b].recv(EMULATOR) {
                self.emu.on_frame(b, &f);
                any = true;
            }
        }
        let n = self.buses.len();
        for (b, f) in self.emu.drain_outbox() {
            let _ = self.buses[b.min(n - 1)].send(EMULATOR, &f);
            any = true;
        }
        self.emu.drain_events().for_each(drop);
        any
    }
}

impl Bus for SimTransport {
    fn bus_count(&self) -> usize {
        self.buses.len()
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        match self.buses.get_mut(bus) {
            Some(b) => b.send(CONTROLLER, frame),
            None => Err(TxError::Unsupported),
        }
    }

    /// Never waits on the wall clock: the emulator answers at once or not at all.
    fn recv_until(&mut self, _deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        loop {
            for (b, bus) in self.buses.iter_mut().enumerate() {
                if let Some(frame) = bus.recv(CONTROLLER) {
                    let rx = RxFrame {
                        frame,
                        timestamp_ns: None,
                    };
                    return Ok(Some((b, rx)));
                }
            }
            if !self.pump() {
                return Ok(None);
            }
        }
    }

    fn counters(&self, bus: usize) -> BusCounters {
        self.buses
            .get(bus)
            .map(|b| b.counters(CONTROLLER))
            .unwrap_or_default()
    }

    fn state(&self, bus: usize) -> BusState {
        if self.emu.bus_off(bus) {
            BusState::BusOff
        } else {
            BusState::ErrorActive
        }
    }
}

impl Transport for SimTransport {
    fn describe(&self) -> String {
        format!(
            "sim ({} in-memory bus{})",
            self.buses.len(),
            if self.buses.len() > 1 { "es" } else { "" }
        )
    }

    fn valve_states(&mut self) -> Option<[ValveState; 2]> {
        while self.pump() {}
        Some(self.emu.valve_states())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::io::{Io, IoConfig};
    use crate::rt::sample::{Sample, dev_index};
    use crate::rt::sequencer::Gate;
    use bench_config::BenchConfig;
    use drivers::devices::{SUPPLY_SYNC_DIVIDER, control_word};
    use drivers::nodes::Device;
    use drivers::pdo::PdoLayout;

    /// The I/O stage and the emulated bench, booted (0x1019, mappings, valve modes).
    fn io_and_bench(lockstep: bool) -> (Io, SimTransport) {
        let cfg = BenchConfig::shipped();
        let emu = vcan_sim::Emulator::new(
            vcan_sim::PlantParams::default(),
            vcan_sim::EmulatorConfig::from_bench(&cfg, cfg.bus_count(), true),
            1,
            Default::default(),
        );
        let io = Io::new(IoConfig {
            nodes: cfg.nodes(),
            map: cfg.bus_map(),
            lockstep,
            lockstep_timeout_ns: 1_000_000,
            rx_window_ns: 600_000,
            heartbeat_every: 100,
            layouts: drivers::nodes::PerDevice::from_fn(PdoLayout::hivc),
            tare: Default::default(),
            spool: Default::default(),
            sync_counter: 240,
        });
        let mut tr = SimTransport::new(emu, cfg.bus_count(), false);
        crate::buses::boot::boot(&cfg, &mut tr, &mut |_| {}, &|| None).unwrap();
        (io, tr)
    }

    /// The enable step a controller sends each valve for the states it reported.
    fn enabling(s: &Sample) -> Gate {
        Gate {
            phase: crate::rt::record::Phase::Enable,
            scale: 0.0,
            control_words: s
                .valve_state
                .map(|v| v.map_or(control_word::DISABLED, |v| v.toward_active())),
            send: true,
            nmt_stop: false,
        }
    }

    /// The stage alone against the emulator: after NMT start, every SYNC brings the whole
    /// TPDO set of that SYNC (the supply's on every 10th), decoded into the sample.
    #[test]
    fn each_sync_brings_its_tpdo_set_into_the_sample() {
        let (mut io, mut tr) = io_and_bench(true);
        io.start(&mut tr);
        let mut s = Sample::default();
        let nmt = drivers::nodes::PerDevice::splat(None);
        for k in 0..25u64 {
            io.sync(&mut tr, k);
            let need = io.due(k, &nmt);
            let inbox = io.collect(&mut tr, k, 0, need, &mut s);
            for d in Device::ALL {
                let due = d != Device::Supply || k.is_multiple_of(SUPPLY_SYNC_DIVIDER);
                assert_eq!(inbox.got[dev_index(d)], due, "cycle {k}: {}", d.name());
            }
            io.write(&mut tr, k, &enabling(&s), [0.0; 2]);
        }
        assert!(
            (s.p_s_pa - 1e7).abs() < 1e5,
            "the supply pressure arrived: {}",
            s.p_s_pa
        );
        assert!(s.valve_state.iter().all(|v| v.is_some()));
        assert_eq!(io.rejected.total(), 0);
        assert_eq!(io.send_errors, [0, 0]);
        assert_eq!(
            tr.valve_states(),
            Some([drivers::devices::ValveState::Active; 2])
        );
    }

    /// After a panic: the disable takes effect at the SYNC sent with it.
    #[test]
    fn disable_now_takes_effect_without_a_further_cycle() {
        let (mut io, mut tr) = io_and_bench(true);
        io.start(&mut tr);
        let mut s = Sample::default();
        for k in 0..12u64 {
            io.sync(&mut tr, k);
            io.collect(
                &mut tr,
                k,
                0,
                io.due(k, &drivers::nodes::PerDevice::splat(None)),
                &mut s,
            );
            io.write(&mut tr, k, &enabling(&s), [0.01, 0.0]);
        }
        assert_eq!(
            tr.valve_states(),
            Some([drivers::devices::ValveState::Active; 2])
        );
        io.disable_now(&mut tr, 5);
        assert_eq!(
            tr.valve_states(),
            Some([drivers::devices::ValveState::Disabled; 2])
        );
    }
}

#[cfg(test)]
mod alloc_tests {
    use super::*;
    use crate::rt::cycle::{Flags, Outcome, RunContext, Sinks, run};
    use crate::rt::record::CycleRecord;
    use crate::test_alloc::{allocations_on_this_thread, count_on_this_thread};
    use bench_config::BenchConfig;
    use std::sync::atomic::AtomicBool;

    /// Heap allocations made by one whole lock-step run of `cycles` sine cycles, counted on
    /// the loop thread only (the in-process emulator runs there too).
    fn allocations_for(cycles: u32) -> (u64, u64) {
        let cfg = BenchConfig::shipped();
        let text = format!(
            "name = \"a\"\n[[runs]]\ndisturbance = {{ type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = {cycles} }}\nmode = \"compound\"\n"
        );
        let plan =
            crate::plan::profile::parse(&text, std::path::Path::new("alloc.toml"), &cfg).unwrap();
        let spec = crate::plan::spec::loop_spec(&cfg, &plan.runs[0], &plan.limits, true);
        let emu = vcan_sim::Emulator::new(
            vcan_sim::PlantParams::default(),
            vcan_sim::EmulatorConfig::from_bench(&cfg, cfg.bus_count(), true),
            1,
            Default::default(),
        );
        let mut tr = SimTransport::new(emu, cfg.bus_count(), false);
        crate::buses::boot::boot(&cfg, &mut tr, &mut |_| {}, &|| None).unwrap();
        let (mut prod, mut cons) = rtrb::RingBuffer::<CycleRecord>::new(1 << 16);
        let flags = Flags::default();
        let (no, panicked) = (AtomicBool::new(false), AtomicBool::new(false));
        let ctx = RunContext {
            spec: &spec,
            flags: &flags,
            writer_failed: &no,
            panicked: &panicked,
        };
        let (res, n) = std::thread::scope(|s| {
            let h = s.spawn(|| {
                count_on_this_thread(true);
                let sinks = Sinks {
                    records: &mut prod,
                    status: None,
                };
                let r = run(&ctx, &mut tr, sinks);
                count_on_this_thread(false);
                (r, allocations_on_this_thread())
            });
            h.join().unwrap()
        });
        assert_eq!(res.outcome, Outcome::Completed, "{:?}", res.ending);
        let mut drained = 0;
        while cons.pop().is_ok() {
            drained += 1;
        }
        assert_eq!(drained, res.cycles);
        (n, res.cycles)
    }

    #[test]
    fn the_cycle_allocates_nothing_after_start() {
        let (short, c_short) = allocations_for(2);
        let (long, c_long) = allocations_for(5);
        assert!(c_long > c_short + 2500);
        // set-up allocates (controller, filter); the cycles add nothing
        assert!(short > 0, "the counter counts");
        assert_eq!(
            long,
            short,
            "{} more cycles allocated {} more times",
            c_long - c_short,
            long as i64 - short as i64
        );
    }
}
