//! `devices`: every configured CANopen node over SDO (profile, identity, name, heartbeat,
//! TPDO1 mapping, NMT state).

use super::args::RigArgs;
use super::error::CliError;
use crate::output::terminal::say;
use crate::plan::inputs::Source;

pub fn devices(rig: &RigArgs, timeout_ms: u64) -> Result<(), CliError> {
    if !(1..=60_000).contains(&timeout_ms) {
        return Err(CliError::Input(format!(
            "--sdo-timeout-ms {timeout_ms}: need 1 to 60000"
        )));
    }
    let cfg = Source::rig_bench(&rig.bench)
        .bench(rig.bus.as_deref())
        .map_err(CliError::input)?;
    let plant = Source::rig_plant(&rig.plant)
        .plant(cfg.period_s())
        .map_err(CliError::input)?;
    if !cfg.is_sim() {
        for info in crate::buses::open::check_interfaces(&cfg).map_err(CliError::input)? {
            say(&format!("{info}\n"));
        }
    }
    let mut buses = crate::buses::open::open_buses(&cfg, plant).map_err(CliError::input)?;
    let reports = crate::buses::devices::scan(&cfg, buses.as_mut(), timeout_ms);
    say(&crate::buses::devices::describe(&reports));
    let missing = reports.iter().filter(|r| r.device_type.is_err()).count();
    if missing > 0 {
        return Err(CliError::Aborted(format!(
            "{missing} of {} configured nodes did not answer",
            reports.len()
        )));
    }
    Ok(())
}
