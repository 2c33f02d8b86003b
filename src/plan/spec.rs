//! From a validated bench and run to the loop's one input (`rt::spec::LoopSpec`).

use bench_config::faults::FaultKind;
use bench_config::{Action, BenchConfig, Limits};

use super::profile::RunSpec;
use crate::rt::io::IoConfig;
use crate::rt::sequencer::{SequencerConfig, cycles};
use crate::rt::spec::{LoopSpec, SelfFaults};
use crate::rt::supervisor::SupervisorConfig;

/// Everything the loop reads for `run` on `bench`, with the campaign's narrowed `limits`.
pub fn loop_spec(bench: &BenchConfig, run: &RunSpec, limits: &Limits, lockstep: bool) -> LoopSpec {
    let control = bench.control();
    let model = run.model_constants(&control.plant);
    let at = |kind| run.faults.iter().find(|f| f.kind == kind).copied();
    let ts = bench.period_s();
    LoopSpec {
        rate_hz: bench.loop_().rate_hz,
        lockstep,
        io: io_config(bench, lockstep),
        supervisor: SupervisorConfig {
            oscillation_corner_hz: crate::rt::oscillation::highest_hz(&run.trajectory)
                .and_then(|f| crate::rt::oscillation::corner_hz(f, bench.loop_().rate_hz)),
            ..supervisor_config(bench, limits, lockstep)
        },
        sequencer: SequencerConfig {
            timing: run.timing,
            setpoint: run.force_setpoint,
            rest_force_n: bench.sequence().rest_force_max_n,
            rest_position_m: bench.sequence().rest_position_max_m,
            supply_min_pa: limits.supply_pressure_min_pa.bound,
        },
        load_pressure: control.gcf1.load_pressure,
        control,
        mode: run.mode,
        model,
        trajectory: run.trajectory.clone(),
        injection: run.injection,
        self_faults: SelfFaults {
            panic_at: at(FaultKind::ControllerPanic).map(|f| cycles(f.at_s, ts)),
            stall: at(FaultKind::ControllerStall),
        },
    }
}

/// How the I/O stage talks to the bench.
pub fn io_config(bench: &BenchConfig, lockstep: bool) -> IoConfig {
    let ts = bench.period_s();
    let lp = bench.loop_();
    IoConfig {
        nodes: bench.nodes(),
        map: bench.bus_map(),
        lockstep,
        lockstep_timeout_ns: (lp.lockstep_rx_timeout_s * 1e9) as u64,
        rx_window_ns: (ts * lp.rx_deadline_fraction * 1e9) as u64,
        heartbeat_every: cycles(bench.timeouts().heartbeat_period_s, ts).max(1),
        layouts: bench.tpdo_layouts(),
        tare: *bench.tare(),
        // the CiA 408 default until the boot reads the valves' own 0x6311:1
        spool: [drivers::devices::SpoolScale::default(); 2],
        sync_counter: bench.bus().sync_counter,
    }
}

/// The supervisors' settings (in cycles).
fn supervisor_config(bench: &BenchConfig, limits: &Limits, lockstep: bool) -> SupervisorConfig {
    let ts = bench.period_s();
    let to = bench.timeouts();
    SupervisorConfig {
        ts,
        tpdo_stale_cycles: to.tpdo_stale_cycles as u64,
        hb_timeout_cycles: cycles(to.heartbeat_timeout_s, ts),
        overrun_burst: if lockstep { 0 } else { to.overrun_burst },
        // the in-process emulator advances exactly one period per cycle: an overrun there
        // only delays the bench, it cannot hurt it
        overrun_action: if bench.is_sim() {
            Action::Indicate
        } else {
            Action::Stop
        },
        lockstep,
        stuck_cycles: to.stuck_cycles,
        limits: *limits,
        emcy: drivers::nodes::PerDevice::from_fn(|d| (&bench.devices().emcy_for(d)).into()),
        oscillation_corner_hz: None,
    }
}
