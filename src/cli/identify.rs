//! `identify DIR... --out plant.toml`: the shell around `crate::identify`. Reads each
//! campaign's run logs and its copy of the bench file (the period and when the valves take
//! their commands), holds every N-th run out, fits, and writes the plant file and its report
//! (identify.json, identify.md) only when the optimiser converged.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use vcan_sim::PlantParams;

use super::args::IdentifyArgs;
use super::error::CliError;
use crate::identify::record::{self, CHANNEL_NAMES, Recording};
use crate::identify::shoot::{CommandTiming, Shooting};
use crate::identify::{Determination, Identification, Options, identify as fit_plant};
use crate::output::terminal::{say, say_err};

/// `identify`: exit 0 with a plant written, 1 when the fit did not converge (nothing
/// written), 2 on bad input.
pub fn identify(a: &IdentifyArgs) -> Result<(), CliError> {
    if !(a.segment_s.is_finite() && (0.02..=10.0).contains(&a.segment_s)) {
        return Err(CliError::Input(format!(
            "--segment-s {}: give 0.02 to 10 s",
            a.segment_s
        )));
    }
    let report_dir = report_dir(&a.out)?;
    if std::fs::symlink_metadata(&a.out).is_ok() {
        return Err(CliError::Input(format!(
            "--out {}: exists; give a new file (an identified plant never overwrites one)",
            a.out.display()
        )));
    }
    crate::output::outdir::new_or_empty(&report_dir)
        .map_err(|e| CliError::Input(format!("{}: {e}", report_dir.display())))?;
    // the report is written here first and renamed into place: made now, so that a folder
    // that cannot be written is said before the fit, and taken away on every way out
    let staging = Staging::new(&report_dir)?;
    let (prior_text, prior) = prior(a.prior.as_deref())?;
    let mut notes = Vec::new();
    let (recs, shooting, tare_n) = recordings(&a.dirs, &prior, &mut notes)?;
    // the logs' force is the reading less the tare: the fit's offset is in their terms
    let mut prior_in_logs = prior;
    prior_in_logs.sensors.force_zero_offset_n -= tare_n;
    let (fit_recs, held): (Vec<_>, Vec<_>) = split(recs, a.hold_out);
    if held.is_empty() {
        notes.push("no run held out: the fit is not validated on data it did not see (--hold-out N, with at least two runs)".into());
    }
    for n in &notes {
        say_err(&format!("note: {n}"));
    }
    let fixed = fixed(&a.fix)?;
    let opts = Options {
        fixed: &fixed,
        segment_rows: ((a.segment_s / shooting.period_s).round() as usize).max(10),
        max_segments: a.max_segments,
        threads: a
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
    };
    let started = std::time::Instant::now();
    let found =
        fit_plant(&fit_recs, &held, &prior_in_logs, shooting, opts).map_err(|e| match e {
            crate::identify::IdentifyError::NotConverged { .. } => CliError::aborted(e),
            e => CliError::input(e),
        })?;
    let found = with_tare(found, tare_n);
    let seconds = started.elapsed().as_secs_f64();
    let text = plant_file(&prior_text, &found, &a.dirs)?;
    let report = report_json(&found, a, &notes, seconds, &fit_recs, &held);
    let drawn = drawn_runs(&held, &fit_recs);
    // the figures compare with the logs: the twin's force in their terms (less the tare)
    let mut in_logs = found.plant;
    in_logs.sensors.force_zero_offset_n -= tare_n;
    let figures = |dir: &Path| draw(dir, &drawn, &in_logs, &shooting, opts.segment_rows);
    let stems: Vec<String> = drawn.iter().map(|d| d.0.clone()).collect();
    let md = markdown(&found, a, seconds, &stems);
    write_all(&a.out, &text, staging, &report_dir, &report, &md, &figures)?;
    say(&words(&found, &a.out, &report_dir, seconds));
    Ok(())
}

/// The runs drawn: the first four held out and the first fitted, with their figures' names.
fn drawn_runs<'a>(held: &'a [Recording], fit: &'a [Recording]) -> Vec<(String, &'a Recording)> {
    held.iter()
        .take(4)
        .enumerate()
        .map(|(i, r)| (format!("held-out-{}", i + 1), r))
        .chain(fit.first().map(|r| ("fit-1".to_string(), r)))
        .collect()
}

/// Draws `drawn` into `dir`; the files written.
fn draw(
    dir: &Path,
    drawn: &[(String, &Recording)],
    plant: &PlantParams,
    shooting: &Shooting,
    segment_rows: usize,
) -> Result<Vec<String>, String> {
    let mut names = Vec::new();
    for (stem, rec) in drawn {
        let title = format!("{stem}: {}, recorded and the twin", rec.name);
        crate::identify::plot::write(&dir.join(stem), rec, plant, shooting, segment_rows, &title)?;
        names.extend([format!("{stem}.svg"), format!("{stem}.png")]);
    }
    Ok(names)
}

/// The fit's plant and offset in the plant's terms: the load cell's reading, before the
/// bench's tare (which the twin's bench subtracts again).
fn with_tare(mut found: Identification, tare_n: f64) -> Identification {
    found.plant.sensors.force_zero_offset_n += tare_n;
    for e in found
        .estimates
        .iter_mut()
        .filter(|e| e.name == "sensors.force_zero_offset_n")
    {
        e.prior += tare_n;
        e.value = e.value.map(|v| v + tare_n);
        e.ci95 = e.ci95.map(|(lo, hi)| (lo + tare_n, hi + tare_n));
    }
    found
}

/// The report's folder while it is written (`.<name>.<pid>.tmp` beside it), removed with
/// everything in it unless it was renamed into place.
struct Staging {
    path: PathBuf,
    armed: bool,
}

impl Staging {
    fn new(report_dir: &Path) -> Result<Self, CliError> {
        let name = report_dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("identify");
        let path = report_dir.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        let _ = std::fs::remove_dir_all(&path); // a dead process's of this pid
        bench_config::fsio::create_dirs(&path)
            .map_err(|e| CliError::Input(format!("the report's folder: {e}")))?;
        Ok(Self { path, armed: true })
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// The candidates `--fix` names, as indices.
fn fixed(names: &[String]) -> Result<Vec<usize>, CliError> {
    use crate::identify::catalogue::CANDIDATES;
    names
        .iter()
        .map(|n| {
            CANDIDATES.iter().position(|c| c.name == n).ok_or_else(|| {
                let all: Vec<&str> = CANDIDATES.iter().map(|c| c.name).collect();
                CliError::Input(format!(
                    "--fix {n}: not a parameter identify fits; these are: {}",
                    all.join(", ")
                ))
            })
        })
        .collect()
}

/// `<out's stem>-identify` beside `--out`.
fn report_dir(out: &Path) -> Result<PathBuf, CliError> {
    let stem = out
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .ok_or_else(|| CliError::Input(format!("--out {}: give a file name", out.display())))?;
    Ok(out.with_file_name(format!("{stem}-identify")))
}

/// The prior's text and plant: `--prior`, or the shipped plant.
fn prior(file: Option<&Path>) -> Result<(String, PlantParams), CliError> {
    let Some(file) = file else {
        return Ok((
            vcan_sim::params::DEFAULT_PLANT_TOML.to_string(),
            PlantParams::default(),
        ));
    };
    let text = bench_config::fsio::read_text(file, bench_config::fsio::Kind::Config)
        .map_err(CliError::input)?;
    let p = PlantParams::parse(&text, file, 1e-3).map_err(CliError::input)?;
    Ok((text, p))
}

fn read_json(path: &Path) -> Result<Value, CliError> {
    let text = bench_config::fsio::read_text(path, bench_config::fsio::Kind::Summary)
        .map_err(CliError::input)?;
    serde_json::from_str(&text)
        .map_err(|e| CliError::Input(format!("{}: not JSON: {e}", path.display())))
}

/// Every usable run of every campaign, and how they are simulated (the same in all).
fn recordings(
    dirs: &[PathBuf],
    prior: &PlantParams,
    notes: &mut Vec<String>,
) -> Result<(Vec<Recording>, Shooting, f64), CliError> {
    let mut recs = Vec::new();
    let mut shooting: Option<(Shooting, PathBuf, f64)> = None;
    let mut seen = std::collections::BTreeSet::new();
    let mut logs = std::collections::BTreeSet::new();
    for dir in dirs {
        let real = std::fs::canonicalize(dir)
            .map_err(|e| CliError::Input(format!("{}: {e}", dir.display())))?;
        if !seen.insert(real) {
            return Err(CliError::Input(format!(
                "{}: given twice (the same folder by another name too): its runs would count twice and be fitted and held out at once",
                dir.display()
            )));
        }
        let manifest = read_json(&dir.join("manifest.json"))?;
        if let Some(outcome) = manifest["outcome"].as_str().filter(|o| *o != "completed") {
            notes.push(format!(
                "{}: the campaign ended {outcome}, not completed: its runs' logs are used as recorded",
                dir.display()
            ));
        }
        notes.extend(
            super::replay::inputs_edited(&manifest, dir)
                .into_iter()
                .map(|n| format!("{}: {n}", dir.display())),
        );
        let (sh, tare_n) = timing_of(&manifest, dir, prior)?;
        if let Some((_, first, t)) = &shooting
            && *t != tare_n
        {
            return Err(CliError::Input(format!(
                "{} was recorded with the load cell tared at {t} N, {} at {tare_n} N: their forces are not on one zero; identify them apart",
                first.display(),
                dir.display()
            )));
        }
        match &shooting {
            Some((s, first, _)) if (s.period_s, s.timing) != (sh.period_s, sh.timing) => {
                return Err(CliError::Input(format!(
                    "{} runs at {} s with {:?}, {} at {} s with {:?}: identify campaigns of one bench setting together",
                    first.display(),
                    s.period_s,
                    s.timing,
                    dir.display(),
                    sh.period_s,
                    sh.timing
                )));
            }
            Some(_) => {}
            None => shooting = Some((sh, dir.clone(), tare_n)),
        }
        recs.extend(campaign_runs(
            dir,
            &manifest,
            sh.period_s,
            notes,
            &mut logs,
        )?);
    }
    let (sh, _, tare_n) =
        shooting.ok_or_else(|| CliError::Input("no campaign folder given".into()))?;
    if recs.is_empty() {
        return Err(CliError::Input(
            "no run log with rows the fit can use in the folders given".into(),
        ));
    }
    Ok((recs, sh, tare_n))
}

/// The period and command timing of a campaign, from its copy of the bench file; and the
/// load cell's tare offset its logs' forces were taken with (N, subtracted from the reading).
fn timing_of(
    manifest: &Value,
    dir: &Path,
    prior: &PlantParams,
) -> Result<(Shooting, f64), CliError> {
    let copy = crate::output::inputs::kept_copy(manifest, dir, "bench").ok_or_else(|| {
        CliError::Input(format!(
            "{}: the manifest names no copy of the bench file (inputs/bench.toml)",
            dir.display()
        ))
    })?;
    let cfg = bench_config::BenchConfig::load(&copy).map_err(CliError::input)?;
    let tare = cfg.raw().tare;
    if tare.force_sign != 1.0 {
        return Err(CliError::Input(format!(
            "{}: the bench's load cell is read with force_sign {} (identify fits logs whose force has the emulator's sign)",
            dir.display(),
            tare.force_sign
        )));
    }
    let period_s = cfg.period_s();
    let timing = match cfg.raw().pdo.valve_rpdo {
        bench_config::RpdoTiming::Sync => CommandTiming::NextSync,
        bench_config::RpdoTiming::OnReceipt => CommandTiming::OnReceipt {
            arrival_s: cfg.command_arrival_s(cfg.bus_count()),
        },
    };
    let sh = Shooting {
        period_s,
        timing,
        substeps: stiffest_substeps(prior, period_s),
        // the valves' own 0x6311 is read at boot and not kept in the campaign: CiA 408's
        // default, which the shipped valves and the emulator use
        spool: Default::default(),
    };
    Ok((sh, tare.force_offset_n))
}

/// RK4 steps per period for the whole fit: the prior's count with its friction, β and
/// coupling 30 % stiffer, so that the step count does not jump between nearby candidates
/// (a jump is a step in the cost that a finite-difference Jacobian reads as a slope).
fn stiffest_substeps(prior: &PlantParams, period_s: f64) -> u32 {
    let mut p = *prior;
    for f in [
        "friction.coulomb_n",
        "friction.static_n",
        "fluid.beta_e_pa",
        "coupling.k_n_m",
    ] {
        let _ = p.scale(f, 1.3);
    }
    p.substeps(period_s).max(prior.substeps(period_s))
}

/// The runs of one campaign whose logs can be read, in the order of its summary.
fn campaign_runs(
    dir: &Path,
    manifest: &Value,
    period_s: f64,
    notes: &mut Vec<String>,
    logs: &mut std::collections::BTreeSet<PathBuf>,
) -> Result<Vec<Recording>, CliError> {
    let summary = read_json(&dir.join("summary.json"))?;
    let mut out = Vec::new();
    for run in summary["runs"].as_array().into_iter().flatten() {
        let Some(csv) = run["csv"].as_str() else {
            continue;
        };
        let label = format!("{}/{csv}", dir.display());
        if !crate::output::outdir::stays_inside(csv) {
            notes.push(format!(
                "{label}: the log's name leaves the folder; left out"
            ));
            continue;
        }
        let faults = manifest["runs"]
            .as_array()
            .into_iter()
            .flatten()
            .find(|r| r["index"] == run["index"])
            .and_then(|r| r["faults"].as_array())
            .is_some_and(|f| !f.is_empty());
        if faults {
            notes.push(format!("{label}: played with injected faults; left out"));
            continue;
        }
        if let Ok(real) = std::fs::canonicalize(dir.join(csv))
            && !logs.insert(real)
        {
            return Err(CliError::Input(format!(
                "{label}: the summary names this log for a second run: it would count twice"
            )));
        }
        let rec = read_log(dir, csv, &label, period_s)?;
        notes.extend(log_notes(&rec, &label, period_s));
        if rec.usable_rows() == 0 {
            continue;
        }
        out.push(rec);
    }
    Ok(out)
}

/// What a log's reading found that the user should know.
fn log_notes(rec: &Recording, label: &str, period_s: f64) -> Vec<String> {
    let mut notes = Vec::new();
    if rec.bad_lines > 0 {
        notes.push(format!(
            "{label}: {} line(s) not whole rows of the log (cut, or edited): left out",
            rec.bad_lines
        ));
    }
    if rec.bad_values > 0 {
        notes.push(format!(
            "{label}: {} row(s) with a reading that is not finite or a command beyond the valves' full scale: left out",
            rec.bad_values
        ));
    }
    if rec.gaps > 0 && rec.gaps * 2 >= rec.y.len() {
        notes.push(format!(
            "{label}: its rows are further apart than the loop's {period_s} s period (a thinned log, `--csv every:N`?): identify needs every cycle (`--csv full`)"
        ));
    } else if rec.gaps > 0 {
        notes.push(format!("{label}: {} break(s) in its time base", rec.gaps));
    }
    if rec.usable_rows() == 0 {
        notes.push(format!(
            "{label}: no row the fit can use (valves active, fresh finite readings): left out"
        ));
    }
    notes
}

fn read_log(dir: &Path, csv: &str, label: &str, period_s: f64) -> Result<Recording, CliError> {
    let path = dir.join(csv);
    let cap = bench_config::fsio::Kind::RunLog.cap_bytes();
    let mut log = crate::report::campaign::LogReader::open(&path, csv.ends_with(".gz"), cap)
        .map_err(CliError::input)?;
    let mut lines = Vec::new();
    while let Some(l) = log.next_line().map_err(CliError::input)? {
        lines.push(l.to_string());
    }
    let full_scale_v = drivers::devices::SpoolScale::default().full_scale_v;
    let mut rec = record::parse(
        label,
        lines.iter().map(String::as_str),
        period_s,
        full_scale_v,
    )
    .map_err(|e| CliError::Input(format!("{label}: {e}")))?;
    rec.bad_lines += usize::from(log.cut);
    Ok(rec)
}

/// Every `every`-th run held out (the 4th, 8th, … of all the folders' runs in order); none
/// when `every` is 0 or only one run was given.
fn split(recs: Vec<Recording>, every: usize) -> (Vec<Recording>, Vec<Recording>) {
    if every == 0 || recs.len() < 2 {
        return (recs, Vec::new());
    }
    let every = every.max(2);
    let (mut fit, mut held) = (Vec::new(), Vec::new());
    for (i, r) in recs.into_iter().enumerate() {
        if (i + 1) % every == 0 {
            &mut held
        } else {
            &mut fit
        }
        .push(r);
    }
    if held.is_empty() {
        held.push(fit.pop().expect("two runs or more"));
    }
    (fit, held)
}

/// The plant file: the prior's text with every fitted value set (its comments kept), a
/// header saying where the values came from; read back and checked to be the fitted plant.
fn plant_file(
    prior_text: &str,
    found: &Identification,
    dirs: &[PathBuf],
) -> Result<String, CliError> {
    let mut doc: toml_edit::DocumentMut = prior_text
        .parse()
        .map_err(|e| CliError::Input(format!("the prior plant file: {e}")))?;
    if doc.get("disturbance").is_none() {
        let side = toml::to_string(&found.plant.disturbance)
            .map_err(|e| CliError::Aborted(format!("the disturbance side: {e}")))?;
        let table: toml_edit::DocumentMut = side
            .parse()
            .map_err(|e| CliError::Aborted(format!("the disturbance side: {e}")))?;
        doc["disturbance"] = toml_edit::Item::Table(table.as_table().clone());
    }
    for e in found.estimates.iter().filter(|e| e.value.is_some()) {
        for field in crate::identify::catalogue::CANDIDATES
            .iter()
            .find(|c| c.name == e.name)
            .map_or(&[][..], |c| c.fields)
        {
            let v = crate::identify::catalogue::value(&found.plant, field);
            let mut item = &mut doc[field.split('.').next().unwrap_or_default()];
            for key in field.split('.').skip(1) {
                item = &mut item[key];
            }
            let decor = item.as_value().map(|old| old.decor().clone());
            *item = toml_edit::value(v);
            if let (Some(d), Some(new)) = (decor, item.as_value_mut()) {
                *new.decor_mut() = d;
            }
        }
    }
    let sources: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    let text = format!(
        "# Identified by `hivc-bench identify` from {} ({} round(s), {} evaluations); the report\n# with each value's 95 % interval is in the folder beside this file. Values the data\n# could not determine are the prior's.\n{doc}",
        sources.join(", "),
        found.rounds,
        found.evaluations
    );
    let back = PlantParams::parse(&text, Path::new("identified plant"), 1e-3)
        .map_err(|e| CliError::Aborted(format!("the written plant does not read back: {e}")))?;
    if back != found.plant {
        return Err(CliError::Aborted(
            "the written plant reads back different from the fitted one".into(),
        ));
    }
    Ok(text)
}

fn report_json(
    found: &Identification,
    a: &IdentifyArgs,
    notes: &[String],
    seconds: f64,
    fit_recs: &[Recording],
    held: &[Recording],
) -> Value {
    let runs = |r: &[crate::identify::RunFit]| -> Vec<Value> {
        r.iter()
            .map(|f| {
                json!({
                    "name": f.name,
                    "rows": f.rows,
                    "nrmse": CHANNEL_NAMES.iter().zip(f.nrmse).map(|(c, v)| (c.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
                })
            })
            .collect()
    };
    json!({
        "plant_file": a.out.display().to_string(),
        "campaigns": a.dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>(),
        "prior": a.prior.as_ref().map_or("the shipped bench-profiles/plant.toml".to_string(), |p| p.display().to_string()),
        "segment_s": a.segment_s,
        "segments": found.segments,
        "runs_fitted": fit_recs.len(),
        "runs_held_out": held.len(),
        "rounds": found.rounds,
        "evaluations": found.evaluations,
        "cost_start": found.cost_start,
        "cost": found.cost,
        "residual_correlation": found.residual_correlation,
        "seconds": seconds,
        "parameters": found.estimates,
        "fit": runs(&found.fit_runs),
        "held_out": runs(&found.held_out),
        "notes": notes,
    })
}

fn markdown(found: &Identification, a: &IdentifyArgs, seconds: f64, figures: &[String]) -> String {
    let mut s = format!(
        "# Plant identification\n\nFrom {}; {} segments of {} s, {} round(s), {} plant evaluations, {seconds:.1} s. Residuals' correlation between consecutive samples {:.3}.\n\n| parameter | prior | identified | 95 % interval (of the noise only, see below) | |\n|---|---|---|---|---|\n",
        a.dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        found.segments,
        a.segment_s,
        found.rounds,
        found.evaluations,
        found.residual_correlation
    );
    for e in &found.estimates {
        let (v, ci) = match (e.value, e.ci95) {
            (Some(v), Some((lo, hi))) => (format!("{v:.4e}"), format!("{lo:.4e} … {hi:.4e}")),
            _ if e.determination == Determination::Fixed => ("fixed".into(), "—".into()),
            _ => ("not identifiable".into(), "—".into()),
        };
        let tag = match e.determination {
            Determination::Identified => "identified",
            Determination::Weak => "weak: the data says little",
            Determination::NotIdentifiable => "prior kept",
            Determination::Fixed => "fixed (--fix): prior kept",
        };
        s += &format!("| `{}` | {:.4e} | {v} | {ci} | {tag} |\n", e.name, e.prior);
    }
    s += "\nNRMSE per channel (rms of prediction − recording over rms of the recording about its mean):\n\n| run | set | ";
    s += &CHANNEL_NAMES.join(" | ");
    s += " |\n|---|---|";
    s += &"---|".repeat(CHANNEL_NAMES.len());
    s += "\n";
    for (set, runs) in [("fit", &found.fit_runs), ("held out", &found.held_out)] {
        for r in runs {
            let cells: Vec<String> = r
                .nrmse
                .iter()
                .map(|v| format!("{:.1} %", 100.0 * v))
                .collect();
            s += &format!("| {} | {set} | {} |\n", r.name, cells.join(" | "));
        }
    }
    s += "\nOnly the force and the rods' positions are fitted; the pressures' NRMSE is the twin's prediction of channels it was not fitted to. The intervals assume the model and the segments' initial states taken from the recording: on emulated rigs the fitted values were up to 7 % off with intervals of ±0.1–2 % (docs/real-bench.md).\n\n";
    for f in figures {
        s += &format!("![{f}]({f}.svg)\n\n");
    }
    s
}

/// The figures drawn into a folder, returning the files written.
type Figures<'a> = dyn Fn(&Path) -> Result<Vec<String>, String> + 'a;

/// The report (figures, identify.md, identify.json) into the staging folder, renamed into
/// place, then the plant file, written new (never over a file, not even one made while the
/// fit ran); all or nothing: a failure takes the report away again.
fn write_all(
    out: &Path,
    plant: &str,
    mut staging: Staging,
    dir: &Path,
    report: &Value,
    md: &str,
    figures: &Figures,
) -> Result<(), CliError> {
    let fail = |e: &dyn std::fmt::Display| {
        CliError::Aborted(format!("cannot write the identification: {e}"))
    };
    let json = serde_json::to_string_pretty(report).map_err(|e| fail(&e))? + "\n";
    let stage = staging.path.clone();
    figures(&stage).map_err(|e| fail(&e))?;
    bench_config::fsio::write_atomic(&stage.join("identify.md"), md.as_bytes())
        .and_then(|()| {
            bench_config::fsio::write_atomic(&stage.join("identify.json"), json.as_bytes())
        })
        .and_then(|()| bench_config::fsio::rename_dir(&stage, dir))
        .map_err(|e| fail(&e))?;
    staging.armed = false;
    bench_config::fsio::write_new(out, plant.as_bytes()).map_err(|e| {
        let _ = std::fs::remove_dir_all(dir);
        fail(&e)
    })
}

fn words(found: &Identification, out: &Path, dir: &Path, seconds: f64) -> String {
    let n = |d: Determination| {
        found
            .estimates
            .iter()
            .filter(|e| e.determination == d)
            .count()
    };
    let worst_force = found
        .held_out
        .iter()
        .map(|r| r.nrmse[0])
        .fold(f64::NAN, f64::max);
    format!(
        "identified {} parameters ({} weakly), {} not identifiable from this data, in {seconds:.1} s; held-out force NRMSE {}\nplant: {}\nreport: {}",
        n(Determination::Identified),
        n(Determination::Weak),
        n(Determination::NotIdentifiable),
        if worst_force.is_finite() {
            format!("{:.1} % at worst", 100.0 * worst_force)
        } else {
            "— (no run held out)".into()
        },
        out.display(),
        dir.display()
    )
}
