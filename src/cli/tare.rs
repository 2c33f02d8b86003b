//! `tare`: the load cell's zero at rest; written into the bench file only with `--write`.

use super::args::RigArgs;
use super::error::CliError;
use crate::output::terminal::say;
use crate::plan::inputs::Source;
use crate::rig::tare;

pub fn tare(rig: &RigArgs, samples: usize, sign: Option<f64>, write: bool) -> Result<(), CliError> {
    if !(10..=1_000_000).contains(&samples) {
        return Err(CliError::Input(format!(
            "--samples {samples}: need 10 to 1000000"
        )));
    }
    if sign.is_some_and(|s| s != 1.0 && s != -1.0) {
        return Err(CliError::Input("--sign: 1 or -1".into()));
    }
    let bench = Source::rig_bench(&rig.bench);
    // the file is held before anything is measured: a second tare of it is refused at once
    let held = match (&bench, write) {
        (Source::File(file), true) => Some(tare::HeldBench::hold(file).map_err(CliError::input)?),
        (_, true) => {
            return Err(CliError::Input(
                "--write: the bench is the built-in one; give the file to write with --bench"
                    .into(),
            ));
        }
        _ => None,
    };
    let cfg = bench.bench(rig.bus.as_deref()).map_err(CliError::input)?;
    let plant = Source::rig_plant(&rig.plant)
        .plant(cfg.period_s())
        .map_err(CliError::input)?;
    let mut buses = crate::buses::open::open_buses(&cfg, plant).map_err(CliError::input)?;
    let t = tare::measure(&cfg, buses.as_mut(), samples).map_err(CliError::aborted)?;
    let sign = sign.unwrap_or(cfg.tare().force_sign);
    say(&format!(
        "load cell at rest: {:.2} N mean, {:.2} N standard deviation over {} samples (configured offset {:.2} N, sign {})\n",
        t.mean_n,
        t.std_n,
        t.samples,
        cfg.tare().force_offset_n,
        cfg.tare().force_sign
    ));
    let Some(held) = held else {
        say(&format!(
            "not written (use --write); the bench file would get:\n[tare]\nforce_offset_n = {:.2}\nforce_sign = {sign}\n",
            t.mean_n
        ));
        return Ok(());
    };
    held.write(t.mean_n, sign).map_err(CliError::aborted)?;
    say(&format!(
        "written to {}: [tare] force_offset_n = {:.2}, force_sign = {sign}\n",
        bench.path().display(),
        t.mean_n
    ));
    Ok(())
}
