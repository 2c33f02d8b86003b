//! From a parsed command to the file that runs it.

use super::args::Cmd;
use super::error::CliError;
use crate::plan::inputs::Source;

/// Runs `cmd`.
pub fn dispatch(cmd: Cmd) -> Result<(), CliError> {
    match cmd {
        Cmd::Check { common } => super::run::check(&common),
        Cmd::Run { common, json } => super::run::run(&common, json),
        Cmd::Tui {
            common,
            replay: Some(dir),
            speed,
        } => super::run::replay(&common, &dir, speed),
        Cmd::Tui { common, .. } => super::run::tui(common),
        Cmd::Loopbench {
            seconds,
            trials,
            bench,
            cyclictest,
            out,
        } => super::loopbench::loopbench(
            &Source::rig_bench(&bench),
            seconds,
            trials,
            cyclictest,
            &out,
        ),
        Cmd::Margin {
            rig,
            out,
            new_subfolder,
            step,
            max,
            json,
        } => {
            let out = super::margin::out_folder(out, new_subfolder)?;
            super::margin::margin(&rig, &out, (step, max), json)
        }
        Cmd::Merge { out, dirs } => super::merge::merge(&out, &dirs),
        Cmd::Schema => super::schema::schema(),
        Cmd::Ls { dir } => super::browse::ls(dir.as_deref()),
        Cmd::Show { dir } => super::browse::show(&dir),
        Cmd::Report { dir } => super::report::report(&dir, None),
        Cmd::Compare { a, b, out } => super::report::report(&out, Some((&a, &b))),
        Cmd::Replay(a) => super::replay::replay(&a),
        Cmd::Identify(a) => super::identify::identify(&a),
        Cmd::Dbc {
            bench,
            out,
            replace,
        } => super::dbc::dbc(&Source::rig_bench(&bench), out.as_deref(), replace),
        Cmd::Tare {
            rig,
            samples,
            sign,
            write,
        } => super::tare::tare(&rig, samples, sign, write),
        Cmd::Devices {
            rig,
            sdo_timeout_ms,
        } => super::devices::devices(&rig, sdo_timeout_ms),
        Cmd::Busload { bench, bus } => {
            super::busload::busload(&Source::rig_bench(&bench), bus.as_deref())
        }
        Cmd::Eds { file, node, json } => super::eds::eds(&file, node, json),
        Cmd::Sdo { op } => super::sdo::dispatch(op),
        Cmd::Nmt { command, node, rig } => super::sdo::nmt(&rig, command, node.as_deref()),
        Cmd::Completions { shell } => super::manual::completions(shell),
        Cmd::Man { out } => super::manual::man(out.as_deref()),
    }
}
