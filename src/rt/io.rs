//! The I/O stage: SYNC out, the TPDO set in (decoded into the `Sample`), commands and
//! heartbeats out. The only part of the cycle that touches the bus; everything it finds is
//! counted (rejected, late, failed sends), nothing is dropped silently.

use drivers::canopen::{self, NmtCommand, NmtState};
use drivers::devices::{SUPPLY_SYNC_DIVIDER, SpoolScale, ValveCommand, control_word};
use drivers::nodes::{BusMap, Device, NodeIds, PerDevice};
use drivers::pdo::PdoLayout;
use drivers::router::{ControllerRouter, RejectCounters, RejectReason, ToController};

use super::sample::{self, Inbox, Sample, dev_index};
use super::sequencer::Gate;
use super::transport::Transport;

/// How the stage talks to the bench.
#[derive(Debug, Clone, Copy)]
pub struct IoConfig {
    pub nodes: NodeIds,
    pub map: BusMap,
    pub lockstep: bool,
    /// Lock-step: how long (wall) to wait for the TPDO set.
    pub lockstep_timeout_ns: u64,
    /// Real time: the receive window after the cycle's start.
    pub rx_window_ns: u64,
    /// The controller's heartbeat every this many cycles.
    pub heartbeat_every: u64,
    /// Each device's TPDO layout (`Device::ALL` order).
    pub layouts: PerDevice<PdoLayout>,
    /// The load cell's zero and sign.
    pub tare: bench_config::TareConfig,
    /// Each valve's spool scaling, as it reported it at boot (0x6311:1), tested first.
    pub spool: [SpoolScale; 2],
    /// The SYNC counter's overflow value (0x1019); 0: SYNC without a counter.
    pub sync_counter: u8,
}

/// The I/O stage's state and counters.
#[derive(Debug, Clone)]
pub struct Io {
    cfg: IoConfig,
    router: ControllerRouter,
    /// TPDOs that arrived for an earlier SYNC, per device.
    pub late_frames: PerDevice<u64>,
    pub rejected: RejectCounters,
    /// Sends that failed, per bus (all of them, for the manifest).
    pub send_errors: [u64; 2],
    /// Every send of the last cycle failed, per bus (for the watchdog).
    pub send_failed: [bool; 2],
}

impl Io {
    /// The stage for one run.
    pub fn new(cfg: IoConfig) -> Self {
        Self {
            cfg,
            router: ControllerRouter {
                nodes: cfg.nodes,
                layouts: cfg.layouts,
                spool: cfg.spool,
            },
            late_frames: PerDevice::splat(0),
            rejected: RejectCounters::default(),
            send_errors: [0; 2],
            send_failed: [false; 2],
        }
    }

    /// Starts every node (NMT start), before the first SYNC; the boot-up (reset and
    /// configuration, `host::boot`) came before.
    pub fn start(&mut self, tr: &mut dyn Transport) {
        for b in 0..tr.bus_count() {
            let ok = tr
                .send(b, &canopen::nmt_frame(NmtCommand::Start, 0))
                .is_ok();
            self.count(b, ok);
        }
    }

    fn count(&mut self, bus: usize, ok: bool) {
        if !ok && bus < 2 {
            self.send_errors[bus] += 1;
        }
    }

    /// SYNC `k` on every bus.
    pub fn sync(&mut self, tr: &mut dyn Transport, k: u64) {
        let f = canopen::sync_frame_of(canopen::sync_counter_in(k, self.cfg.sync_counter));
        for b in 0..tr.bus_count() {
            let ok = tr.send(b, &f).is_ok();
            self.count(b, ok);
        }
    }

    /// The devices whose TPDO cycle `k` waits for: in lock-step every due one (deterministic
    /// whatever the transport), in real time only those known to be operational.
    pub fn due(&self, k: u64, nmt: &PerDevice<Option<NmtState>>) -> PerDevice<bool> {
        let supply_due = k.is_multiple_of(SUPPLY_SYNC_DIVIDER);
        let mut need = PerDevice::splat(false);
        for d in Device::ALL {
            let i = dev_index(d);
            need[i] = (d != Device::Supply || supply_due)
                && (self.cfg.lockstep || nmt[i] == Some(NmtState::Operational));
        }
        need
    }

    /// Collects the TPDO set of SYNC `k` into `s`, waiting for the devices in `need` until
    /// the deadline (real time: `cycle_start_ns` plus the receive window), then draining
    /// what is already there.
    pub fn collect(
        &mut self,
        tr: &mut dyn Transport,
        k: u64,
        cycle_start_ns: u64,
        need: PerDevice<bool>,
        s: &mut Sample,
    ) -> Inbox {
        // the echo a TPDO carries (layouts with an echo need a counter: `check` says so)
        let sync = canopen::sync_counter_in(k, self.cfg.sync_counter).unwrap_or(0);
        let mut inbox = Inbox::default();
        let deadline = if self.cfg.lockstep {
            super::thread::now_ns() + self.cfg.lockstep_timeout_ns
        } else {
            cycle_start_ns + self.cfg.rx_window_ns
        };
        loop {
            let waiting = (0..6).any(|i| need[i] && !inbox.got[i]);
            let until = if waiting { deadline } else { 0 };
            let Ok(Some((_, rx))) = tr.recv_until(until) else {
                break;
            };
            inbox.frames += 1;
            let tpdo_of = Device::ALL
                .into_iter()
                .position(|d| self.cfg.nodes.tpdo(d) == rx.frame.id);
            let decoded = match tpdo_of {
                // No SYNC echo: staleness by reception timing. A second TPDO from one device
                // within one cycle's window means one of them belongs to another SYNC.
                Some(i) if inbox.got[i] && !self.cfg.layouts[i].has_sync_echo() => {
                    Err(RejectReason::StaleSync)
                }
                _ => self.router.decode(&rx.frame, sync),
            };
            match decoded {
                Ok(ToController::Force(mut f)) => {
                    f.force_n = self.cfg.tare.apply(f.force_n);
                    sample::apply(ToController::Force(f), s, &mut inbox);
                }
                Ok(m) => sample::apply(m, s, &mut inbox),
                Err(r) => {
                    self.rejected.count(r);
                    if r == RejectReason::StaleSync
                        && let Some(i) = tpdo_of
                    {
                        self.late_frames[i] += 1;
                    }
                }
            }
        }
        inbox
    }

    /// Sends the gated commands (and the heartbeat, and NMT stop at the end).
    pub fn write(&mut self, tr: &mut dyn Transport, k: u64, gate: &Gate, u_v: [f64; 2]) {
        let mut sent = [0u32; 2];
        let mut failed = [0u32; 2];
        let mut tally = |b: usize, ok: bool| {
            if b < 2 {
                if ok { sent[b] += 1 } else { failed[b] += 1 }
            }
        };
        if gate.send {
            for (i, d) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
                let cmd = ValveCommand {
                    control: gate.control_words[i],
                    spool_cmd_v: u_v[i],
                };
                if let Ok(f) = cmd.encode(self.cfg.nodes.rpdo(d), &self.cfg.spool[i]) {
                    let b = self.cfg.map.of(d);
                    tally(b, tr.send(b, &f).is_ok());
                }
            }
            if k.is_multiple_of(self.cfg.heartbeat_every) {
                let hb = canopen::heartbeat_frame(self.cfg.nodes.controller, NmtState::Operational);
                for b in 0..tr.bus_count() {
                    tally(b, tr.send(b, &hb).is_ok());
                }
            }
        }
        if gate.nmt_stop {
            for b in 0..tr.bus_count() {
                tally(
                    b,
                    tr.send(b, &canopen::nmt_frame(NmtCommand::Stop, 0)).is_ok(),
                );
            }
        }
        for b in 0..2 {
            self.send_errors[b] += failed[b] as u64;
            self.send_failed[b] = failed[b] > 0 && sent[b] == 0;
        }
    }

    /// The last resort after a panic in the loop, first half: both valves DISABLED (CiA 408, fail-safe spool) with a
    /// 0 V spool and a SYNC so that the devices apply it now (CANopen devices act on RPDOs at
    /// SYNC). `nmt_stop_all` follows.
    pub fn disable_now(&mut self, tr: &mut dyn Transport, k: u64) {
        for (i, d) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
            let cmd = ValveCommand {
                control: control_word::DISABLED,
                spool_cmd_v: 0.0,
            };
            if let Ok(f) = cmd.encode(self.cfg.nodes.rpdo(d), &self.cfg.spool[i]) {
                let b = self.cfg.map.of(d);
                let ok = tr.send(b, &f).is_ok();
                self.count(b, ok);
            }
        }
        self.sync(tr, k);
    }

    /// NMT stop to every node on every bus.
    pub fn nmt_stop_all(&mut self, tr: &mut dyn Transport) {
        for b in 0..tr.bus_count() {
            let ok = tr.send(b, &canopen::nmt_frame(NmtCommand::Stop, 0)).is_ok();
            self.count(b, ok);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bench_config::BenchConfig;

    /// The I/O stage for the shipped bench with `layouts`.
    fn io_with(layouts: PerDevice<PdoLayout>) -> Io {
        let cfg = BenchConfig::shipped();
        Io::new(IoConfig {
            nodes: cfg.nodes(),
            map: cfg.bus_map(),
            lockstep: true,
            lockstep_timeout_ns: 1_000_000,
            rx_window_ns: 600_000,
            heartbeat_every: 100,
            layouts,
            tare: Default::default(),
            spool: Default::default(),
            sync_counter: 240,
        })
    }

    /// Frames handed out in order, then nothing (what a bus delivered in one window).
    struct Scripted(std::collections::VecDeque<drivers::Frame>);

    impl drivers::Bus for Scripted {
        fn bus_count(&self) -> usize {
            1
        }
        fn send(&mut self, _: usize, _: &drivers::Frame) -> Result<(), drivers::TxError> {
            Ok(())
        }
        fn recv_until(
            &mut self,
            _: u64,
        ) -> Result<Option<(usize, drivers::RxFrame)>, drivers::BusError> {
            Ok(self.0.pop_front().map(|frame| {
                (
                    0,
                    drivers::RxFrame {
                        frame,
                        timestamp_ns: None,
                    },
                )
            }))
        }
        fn counters(&self, _: usize) -> drivers::BusCounters {
            Default::default()
        }
        fn state(&self, _: usize) -> drivers::BusState {
            drivers::BusState::ErrorActive
        }
    }

    impl Transport for Scripted {
        fn describe(&self) -> String {
            "scripted".into()
        }
    }

    /// Without a SYNC echo (the CiA layout) a second TPDO of one device within one cycle's
    /// window is the stale one: counted late and stale, the first one kept.
    #[test]
    fn without_a_sync_echo_a_second_tpdo_in_one_window_is_stale() {
        use drivers::devices::ForceSample;
        use drivers::pdo::{Kind, Preset};
        let cia = PerDevice::from_fn(|d| PdoLayout::preset(Preset::Cia, Kind::of(d)));
        let mut io = io_with(cia);
        let cob = io.cfg.nodes.tpdo(Device::Force);
        let frame = |force_n| {
            ForceSample {
                force_n,
                status: 0,
                sync: None,
            }
            .encode(&cia[dev_index(Device::Force)], cob)
            .unwrap()
        };
        let mut tr = Scripted([frame(10.0), frame(20.0)].into());
        let mut s = Sample::default();
        let inbox = io.collect(&mut tr, 7, 0, PerDevice::splat(false), &mut s);
        assert!(inbox.got[dev_index(Device::Force)]);
        assert_eq!(s.force_n, 10.0);
        assert_eq!(io.late_frames[dev_index(Device::Force)], 1);
        assert_eq!(io.rejected.get(RejectReason::StaleSync), 1);
        // the next window takes the next one again
        let mut tr = Scripted([frame(30.0)].into());
        io.collect(&mut tr, 8, 0, PerDevice::splat(false), &mut s);
        assert_eq!(s.force_n, 30.0);
        assert_eq!(io.late_frames[dev_index(Device::Force)], 1);
    }
}
