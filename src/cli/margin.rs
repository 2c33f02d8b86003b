//! `margin`: the force loop's gain and phase margin on this bench, and the Gcf3 bound they
//! allow.

use std::path::{Path, PathBuf};

use super::args::RigArgs;
use super::error::CliError;
use crate::campaign::play::{Files, Options};
use crate::output::terminal::say;
use crate::plan::inputs::Source;
use crate::rig::margin::{self, MarginError};

/// Where a margin study goes: `--out` (refused when it already holds one, unless
/// `--new-subfolder`: then a new subfolder of it), else `runs/margin-<UTC time>` (with
/// `-2`, `-3`, … when that exists), so that running it again just works.
pub fn out_folder(out: Option<PathBuf>, new_subfolder: bool) -> Result<PathBuf, CliError> {
    let Some(out) = out else {
        return Ok(crate::output::outdir::fresh_folder(
            Path::new("runs"),
            "margin-",
        ));
    };
    let holds_study = std::fs::symlink_metadata(out.join(FIRST_TRIAL)).is_ok();
    match (holds_study, new_subfolder) {
        (false, _) => Ok(out),
        (true, true) => Ok(crate::output::outdir::fresh_folder(&out, "")),
        (true, false) => Err(CliError::Input(format!(
            "--out {} already holds a margin study ({FIRST_TRIAL}/ is there); choose another folder, or pass --new-subfolder to write into a new subfolder of it",
            out.display()
        ))),
    }
}

/// The first trial's subfolder: a folder that has it holds a margin study.
const FIRST_TRIAL: &str = "gain-1.00";

pub fn margin(
    rig: &RigArgs,
    out: &Path,
    (step, max): (f64, f64),
    json: bool,
) -> Result<(), CliError> {
    if !(step.is_finite() && step >= 0.01 && max.is_finite() && (1.0..=20.0).contains(&max)) {
        return Err(CliError::Input(format!(
            "--step {step} and --max {max}: need a step of at least 0.01 and a max in 1..20"
        )));
    }
    let (bench_src, plant_src, bus) = (
        Source::rig_bench(&rig.bench),
        Source::rig_plant(&rig.plant),
        rig.bus.as_deref(),
    );
    let cfg = bench_src.bench(bus).map_err(CliError::input)?;
    crate::buses::open::preflight(&cfg).map_err(CliError::input)?;
    let (text, bench_path) = bench_src.text().map_err(CliError::input)?;
    let plant = plant_src.plant(cfg.period_s()).map_err(CliError::input)?;
    let flags = crate::campaign::signals::arm(&cfg)
        .map_err(|e| CliError::Input(format!("cannot install signal handlers: {e}")))?;
    let opts = Options {
        files: Files {
            profile: out.join("margin.toml"),
            bench: bench_path.clone(),
            plant: plant_src.path(),
            ..Default::default()
        },
        flags,
        ..Options::new(plant, cfg.is_sim())
    };
    let rig = margin::Rig {
        bench_path: &bench_path,
        bench_text: &text,
        bus,
        opts: &opts,
        out,
    };
    let m = margin::run(&rig, (step, max)).map_err(|e| match e {
        MarginError::Config(_) | MarginError::Out(_) => CliError::input(e),
        _ => CliError::aborted(e),
    })?;
    if json {
        say(&(serde_json::to_string_pretty(&m).unwrap_or_default() + "\n"));
    } else {
        say(&margin::describe(&m));
    }
    Ok(())
}
