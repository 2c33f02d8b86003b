//! Opening the buses: the in-process emulator (with a run's plant factors and faults) or
//! the configured SocketCAN interfaces, checked over netlink first.

use bench_config::BenchConfig;
use drivers::socketcan_bus::SocketCanBuses;

use super::sim::SimTransport;
use crate::plan::profile::RunSpec;
use crate::rt::transport::Transport;

/// Buses that cannot be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error(transparent)]
    Interface(#[from] drivers::iface::InterfaceError),
    #[error(transparent)]
    Override(#[from] vcan_sim::params::OverrideError),
    #[error("cannot open CAN interface `{iface}`: {source}")]
    Open {
        iface: String,
        #[source]
        source: std::io::Error,
    },
}

/// The plant of one run: the configured one with the run's plant factors.
pub fn run_plant(
    mut plant: vcan_sim::PlantParams,
    spec: &RunSpec,
) -> Result<vcan_sim::PlantParams, vcan_sim::params::OverrideError> {
    for (k, f) in spec.plant_factors() {
        plant.scale(k, f)?;
    }
    Ok(plant)
}

/// The transport of one run: the in-process emulator (with the run's plant factors and
/// faults) or the configured SocketCAN interfaces.
/// The interface names a bench's frames are logged under: the configured SocketCAN ones, or
/// `sim0`, `sim1` for the in-process emulator (one per bus it opens).
pub fn log_interfaces(cfg: &BenchConfig) -> Vec<String> {
    if cfg.is_sim() {
        (0..cfg.bus_count()).map(|b| format!("sim{b}")).collect()
    } else {
        cfg.bus().interfaces.clone()
    }
}

pub fn make_transport(
    cfg: &BenchConfig,
    spec: &RunSpec,
    plant: vcan_sim::PlantParams,
    seed: u64,
) -> Result<Box<dyn Transport>, OpenError> {
    if cfg.is_sim() {
        let plant = run_plant(plant, spec)?;
        let faults = vcan_sim::faults::FaultSchedule {
            faults: spec.faults.clone(),
        };
        Ok(Box::new(sim_transport(cfg, plant, seed, faults)))
    } else {
        let filter =
            drivers::socketcan_bus::RxFilter::Masks(drivers::nodes::NodeIds::controller_rx_masks());
        Ok(Box::new(socketcan(cfg, &filter)?))
    }
}

/// The in-process emulator wired as `cfg` says.
fn sim_transport(
    cfg: &BenchConfig,
    plant: vcan_sim::PlantParams,
    seed: u64,
    faults: vcan_sim::faults::FaultSchedule,
) -> SimTransport {
    let ecfg = vcan_sim::EmulatorConfig::from_bench(cfg, cfg.bus_count(), true);
    let emu = vcan_sim::Emulator::new(plant, ecfg, seed, faults);
    SimTransport::new(emu, cfg.bus_count(), cfg.bus().fd)
}

/// The configured SocketCAN interfaces, checked over netlink first, with `filter`.
fn socketcan(
    cfg: &BenchConfig,
    filter: &drivers::socketcan_bus::RxFilter,
) -> Result<SocketCanBuses, OpenError> {
    check_interfaces(cfg)?;
    SocketCanBuses::open(&cfg.bus().interfaces, cfg.bus().fd, filter)
        .map_err(|(iface, source)| OpenError::Open { iface, source })
}

/// The buses outside a run (`devices`, `tare`): the in-process emulator at rest (fresh,
/// seed 1, no faults) or the configured SocketCAN interfaces with every frame let through.
pub fn open_buses(
    cfg: &BenchConfig,
    plant: vcan_sim::PlantParams,
) -> Result<Box<dyn drivers::Bus>, OpenError> {
    if cfg.is_sim() {
        Ok(Box::new(sim_transport(cfg, plant, 1, Default::default())))
    } else {
        let all = drivers::socketcan_bus::RxFilter::All;
        Ok(Box::new(socketcan(cfg, &all)?))
    }
}

/// Every configured SocketCAN interface is up, at `bitrate_bps` and not bus-off (netlink).
pub fn check_interfaces(
    cfg: &BenchConfig,
) -> Result<Vec<drivers::iface::InterfaceInfo>, OpenError> {
    let mut infos = Vec::new();
    for name in &cfg.bus().interfaces {
        let info = drivers::iface::read(name)?;
        drivers::iface::check(&info, cfg.bus().bitrate_bps.round() as u32)?;
        infos.push(info);
    }
    Ok(infos)
}

/// A bus that cannot be opened is bad input, found before any folder exists.
pub fn preflight(cfg: &BenchConfig) -> Result<(), OpenError> {
    if cfg.is_sim() {
        return Ok(());
    }
    for iface in &cfg.bus().interfaces {
        drivers::socketcan_bus::SocketCanBus::open(
            iface,
            cfg.bus().fd,
            &drivers::socketcan_bus::RxFilter::Ids(vec![]),
        )
        .map_err(|source| OpenError::Open {
            iface: iface.clone(),
            source,
        })?;
    }
    Ok(())
}
