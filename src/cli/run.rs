//! `check`, `run` and `tui`: the same inputs, validated once; `check` stops before anything
//! moves, `run` plays the campaign with a progress line, `tui` with the operator's screen.

use std::io::IsTerminal;

use super::args::RunArgs;
use super::error::CliError;
use crate::campaign::play::{self as campaign, Options};
use crate::output::inputs::KeepError;
use crate::output::outdir::{self, OutDir, Reuse};
use crate::output::runlog::CsvOptions;
use crate::output::summary::SummaryEntry;
use crate::output::table;
use crate::output::terminal::{say, say_err};
use crate::plan::budget::human_bytes;
use crate::plan::inputs::{self, Prepared};

fn warn(p: &Prepared) {
    for w in p.cfg.warnings() {
        say_err(&format!("warning: {w}"));
    }
    for w in crate::plan::units::unit_warnings(&p.plan) {
        say_err(&format!("warning: {}: {w}", p.plan.file.display()));
    }
}

/// `--out` (or the default folder) and how it is reused.
fn out_folder(a: &RunArgs, p: &Prepared) -> (std::path::PathBuf, Reuse) {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| outdir::default_path(&p.plan));
    let reuse = if a.new_subfolder {
        Reuse::NewSubfolder
    } else {
        Reuse::Refuse
    };
    (out, reuse)
}

/// Whether the force loop can be shown stable (the linearised whole bench,
/// `analysis::stability`): where a run adapts, Gcf2's and Gcf3's bounds over the plant set
/// around the plant; a profile without an adapting mode, its own plant with the reserve;
/// each run's own plant factors on that plant. `--beyond-margin` turns a refusal into a
/// warning.
fn margin_check(a: &RunArgs, p: &Prepared) -> Result<Option<String>, CliError> {
    let problem = bench_problem(p)
        .map(|why| format!("{}: {why}", p.texts.bench.1.display()))
        .or_else(|| run_plants_problem(p).map(|why| format!("{}: {why}", p.plan.file.display())));
    match problem {
        None => Ok(None),
        Some(why) if a.beyond_margin => {
            say_err(&format!("warning: --beyond-margin: {why}"));
            Ok(Some(why))
        }
        Some(why) => Err(CliError::Input(format!(
            "{why}; or pass --beyond-margin for a stability study"
        ))),
    }
}

/// The bench against the plant file: the set's bound where a run adapts, else the plant's own
/// margin.
fn bench_problem(p: &Prepared) -> Option<String> {
    use crate::analysis::stability;
    if !p.plan.runs.iter().any(|r| r.mode.uses_gcf2_gcf3()) {
        let m = stability::model_margin(&p.cfg, &p.plant).map(|m| m.gain_margin);
        return m.is_none_or(|m| m < stability::SET_RESERVE).then(|| {
            format!(
                "the force loop's gain margin on this plant is {} (the linearised bench), below the reserve of {}: lower force_loop.kp and kd",
                m.map_or("not found".to_string(), |m| format!("{m:.2}")),
                stability::SET_RESERVE
            )
        });
    }
    let b = match stability::bound(&stability::model_set(&p.cfg, &p.plant), &p.cfg) {
        Err(e) => return Some(e.to_string()),
        Ok(b) if b.within => return None,
        Ok(b) => b,
    };
    let advice = match b.max_gain_ratio() {
        _ if b.allowed_factor < 1.0 => "the set leaves Gcf2 and Gcf3 no room at all: play modes without them (none, gcf1), or lower force_loop.kp and kd".to_string(),
        r if r >= 1.0 => format!("lower gcf3.max_gain_ratio to {r:.3} or below"),
        _ => "Gcf2's bound alone exceeds it: lower gcf2.k_adapt_max_pa, or play modes without Gcf2 + Gcf3 (none, gcf1)".to_string(),
    };
    Some(format!(
        "Gcf2 and Gcf3 may raise the force loop's gain by {:.3} (gcf3.max_gain_ratio {} x Gcf2's {:.4}), but the plant set allows {:.3} (its worst plant, {} of the plant given, has a model gain margin of {:.2}; / {} in reserve): {advice} (`hivc-bench margin` also measures it)",
        b.bench_factor,
        p.cfg.gcf3().max_gain_ratio,
        stability::gcf2_factor(&p.cfg),
        b.allowed_factor,
        b.worst,
        b.worst_margin,
        stability::SET_RESERVE,
    ))
}

/// Runs whose own plant factors (a profile's `plant` / `plant_variations`) leave the loop
/// less margin than its mode needs (Gcf2 × Gcf3's factor where it adapts, 1 elsewhere, each
/// times the reserve; the model on that plant alone): the first, and how many more.
fn run_plants_problem(p: &Prepared) -> Option<String> {
    use crate::analysis::stability;
    let mut seen: Vec<(Vec<(&str, f64)>, bool)> = Vec::new();
    let mut first: Option<String> = None;
    let mut more = 0usize;
    for r in &p.plan.runs {
        let factors: Vec<(&str, f64)> = r.plant_factors().collect();
        let adapts = r.mode.uses_gcf2_gcf3();
        if factors.is_empty() || seen.iter().any(|(f, a)| *f == factors && *a == adapts) {
            continue;
        }
        seen.push((factors.clone(), adapts));
        let mut plant = p.plant;
        if factors.iter().any(|(k, f)| plant.scale(k, *f).is_err()) {
            continue; // refused by the plant's own check already
        }
        let named = factors
            .iter()
            .map(|(k, f)| format!("{k} x{f}"))
            .collect::<Vec<_>>()
            .join(", ");
        let need = if adapts {
            stability::adaptive_factor(&p.cfg)
        } else {
            1.0
        };
        let margin = stability::model_margin(&p.cfg, &plant).map(|m| m.gain_margin);
        let why = if margin.is_none_or(|m| m < need * stability::SET_RESERVE) {
            Some(format!(
                "run {} ({}): on its plant ({named}) the force loop's gain margin is {} (the linearised bench), below the {:.3} its mode needs ({:.3} x {} in reserve); narrow the run's plant factors",
                r.index,
                r.name,
                margin.map_or("not found".to_string(), |m| format!("{m:.2}")),
                need * stability::SET_RESERVE,
                need,
                stability::SET_RESERVE,
            ))
        } else {
            None
        };
        match (&first, why) {
            (None, Some(w)) => first = Some(w),
            (Some(_), Some(_)) => more += 1,
            _ => {}
        }
    }
    first.map(|w| match more {
        0 => w,
        n => format!("{w} (and {n} more runs' plants)"),
    })
}

/// The preflight `check` and `run` share (the same folder rules and disk arithmetic), and
/// the stability check's refusal that `--beyond-margin` passed, if any.
fn preflight(a: &RunArgs, p: &Prepared) -> Result<(outdir::DiskPlan, Option<String>), CliError> {
    let beyond = margin_check(a, p)?;
    let (out, reuse) = out_folder(a, p);
    let copies = [&p.texts.bench.0, &p.texts.plant.0, &p.texts.profile]
        .iter()
        .map(|t| t.len() as u64)
        .sum();
    let disk = outdir::preflight(&out, reuse, &p.plan, a.csv_options(), a.candump, copies)
        .map_err(CliError::input)?;
    Ok((disk, beyond))
}

/// `check`: everything `run` would use, without moving anything.
pub fn check(a: &RunArgs) -> Result<(), CliError> {
    if let Some(e) = super::args::note_error(a.note.as_deref()) {
        return Err(CliError::Input(e));
    }
    let p = inputs::prepare(&a.request()).map_err(CliError::input)?;
    // the devices are not asked (nothing moves, no bus traffic), but their EDS files must read
    for d in drivers::nodes::Device::ALL {
        crate::buses::devices::description(&p.cfg, d).map_err(CliError::input)?;
    }
    warn(&p);
    let (disk, _) = preflight(a, &p)?;
    let csv = a.csv_options();
    let written = if csv == CsvOptions::default() {
        String::new()
    } else {
        format!(
            " (written with --csv {}{})",
            csv.rows,
            if csv.gzip { " --gzip" } else { "" },
        )
    };
    let (out, _) = out_folder(a, &p);
    say(&format!(
        "{}: ok ({}, {}): {}; CSVs{written} about {}, at most {}; {} free for {}\n",
        a.profile.display(),
        p.plan.name,
        if p.lockstep { "lock-step" } else { "real time" },
        p.plan.budget.describe(p.cfg.loop_().rate_hz),
        human_bytes(disk.csv_expected),
        human_bytes(disk.csv_max),
        disk.free.map_or("unknown".into(), human_bytes),
        out.display(),
    ));
    warn_disk(&disk);
    let mut trajectories: Vec<&str> = Vec::new();
    for r in &p.plan.runs {
        if let crate::plan::disturbance::Disturbance::Csv { file } = &r.disturbance
            && !trajectories.contains(&file.as_str())
        {
            trajectories.push(file);
        }
    }
    let tables = if trajectories.is_empty() {
        String::new()
    } else {
        format!(", trajectories {}", trajectories.join(", "))
    };
    say(&format!(
        "inputs: bench {}, plant {}{tables} (sha256 of all the inputs {})\n",
        a.bench_source().path().display(),
        a.plant_source().path().display(),
        p.hash.get(..16).unwrap_or(&p.hash)
    ));
    say(&what_runs_report(&p.plan));
    Ok(())
}

/// What each condition of `plan` will report, one line per disturbance label (in the
/// profile's order, at most 40): its modes, the evaluation window and the compliance it
/// gives, and whether a `none` run scores it.
fn what_runs_report(plan: &crate::plan::profile::RunPlan) -> String {
    use crate::rt::reference::Trajectory;
    // by condition (what a none run pairs with: disturbance, set-point, preload, faults, …)
    let mut labels: Vec<(usize, String, Vec<&crate::plan::profile::RunSpec>)> = Vec::new();
    for r in &plan.runs {
        match labels.iter_mut().find(|(c, _, _)| *c == r.condition) {
            Some((_, _, v)) => v.push(r),
            None => {
                // named as the report names a condition: repetition and plant factors too
                let mut label = r.disturbance.label();
                if r.repetition > 1 {
                    label += &format!(" rep {}", r.repetition);
                }
                for (k, v) in &r.plant_overrides {
                    label += &format!(" {k}×{v}");
                }
                labels.push((r.condition, label, vec![r]))
            }
        }
    }
    let shared = |label: &str| labels.iter().filter(|(_, l, _)| l == label).count() > 1;
    let mut out = String::from("what each condition reports:\n");
    for (condition, label, runs) in labels.iter().take(40) {
        let r = runs[0];
        let label = if shared(label) {
            format!("{label} (condition {condition})")
        } else {
            label.clone()
        };
        let (a, b) = crate::rt::sequencer::window_s(&r.trajectory, r.transient_s);
        let z = match r.trajectory.as_ref() {
            Trajectory::Sine { f_hz, .. } => format!("; Z_sf at {f_hz} Hz (lock-in)"),
            Trajectory::Chirp { f0_hz, f1_hz, .. } => {
                let (lo, hi) = crate::analysis::metrics::chirp_band(*f0_hz, *f1_hz);
                format!("; Z_sf over {lo:.3}–{hi:.3} Hz (H1, 20 per decade)")
            }
            Trajectory::Multisine { lines, .. } => format!(
                "; Z_sf at its {} line{}, {}–{} Hz",
                lines.len(),
                if lines.len() == 1 { "" } else { "s" },
                lines.first().map_or(0.0, |l| l.0),
                lines.last().map_or(0.0, |l| l.0)
            ),
            _ => String::new(),
        };
        let modes: Vec<&str> = runs.iter().map(|r| r.mode.name()).collect();
        let scored = match (modes.contains(&"none"), modes.len()) {
            (true, 1) => "the baseline only (no compensated mode)",
            (true, _) => "the compensated modes scored against its none run",
            (false, _) => "no none run: no ratios",
        };
        out += &format!(
            "  {label} [{}]: mean and peak |e| over {a:.3}–{b:.3} s of the disturbance{z}; {scored}\n",
            modes.join(", ")
        );
    }
    if labels.len() > 40 {
        out += &format!("  … and {} more conditions\n", labels.len() - 40);
    }
    out
}

/// The CSVs' upper bound beyond the free disk is said (not refused: it needs every run at its
/// longest hold; a disk that fills stops the run and keeps the manifest).
fn warn_disk(disk: &outdir::DiskPlan) {
    if let Some(free) = disk.free
        && disk.csv_max > free
    {
        say_err(&format!(
            "warning: if every run took its longest (every timeout and hold), the CSVs could reach {}, more than the {} free; a disk that fills stops the run and keeps its manifest",
            human_bytes(disk.csv_max),
            human_bytes(free)
        ));
    }
}

/// `run` and `tui` alike: everything validated, the bus opened once, the folder created and
/// locked, the inputs kept, the signal handlers and the panic hook installed.
pub fn start(a: &RunArgs) -> Result<(Prepared, OutDir, Options), CliError> {
    if let Some(e) = super::args::note_error(a.note.as_deref()) {
        return Err(CliError::Input(e));
    }
    let p = inputs::prepare(&a.request()).map_err(CliError::input)?;
    warn(&p);
    let (disk, beyond_margin) = preflight(a, &p)?;
    warn_disk(&disk);
    crate::buses::open::preflight(&p.cfg).map_err(CliError::input)?;
    if p.cfg.devices().check_identity {
        let mut buses = crate::buses::open::open_buses(&p.cfg, p.plant).map_err(CliError::input)?;
        crate::buses::devices::verify(&p.cfg, buses.as_mut()).map_err(CliError::input)?;
    }
    let (out, reuse) = out_folder(a, &p);
    let dir = OutDir::open(&out, reuse).map_err(CliError::input)?;
    let kept = match crate::output::inputs::keep(&a.profile, &p, dir.path()) {
        Ok(k) => k,
        Err(e) => {
            if !matches!(e, KeepError::Exists(_)) {
                let _ = std::fs::remove_dir_all(dir.path().join("inputs"));
            }
            dir.abandon();
            return Err(CliError::input(e));
        }
    };
    let flags = crate::campaign::signals::arm(&p.cfg)
        .map_err(|e| CliError::Input(format!("cannot install signal handlers: {e}")))?;
    let mut opts = a.options(&p, kept, flags);
    opts.files.beyond_margin = beyond_margin;
    Ok((p, dir, opts))
}

/// `run`: the campaign with a progress bar (or lines), then the tables and the report.
pub fn run(a: &RunArgs, json: bool) -> Result<(), CliError> {
    let (p, mut dir, opts) = start(a)?;
    let total = p.plan.runs.len();
    let mut clock = crate::campaign::progress::CampaignClock::new(&p.plan);
    let started = std::time::Instant::now();
    let bar = (!json && std::io::stdout().is_terminal() && std::io::stderr().is_terminal())
        .then(|| progress_bar(total, &clock));
    let mut progress = |_: usize, e: &SummaryEntry| {
        // the run's place in this plan (a shard's runs keep their campaign-wide index)
        let k = p.plan.runs.iter().position(|r| r.index == e.index);
        let line = progress_line(k.map_or(e.index, |k| k + 1), total, e);
        if let Some(k) = k {
            clock.finished(k);
        }
        let when = clock.describe(started.elapsed().as_secs_f64());
        match &bar {
            Some(b) => {
                b.set_message(line);
                b.set_prefix(when);
                b.inc(1);
            }
            None if !json => say_err(&format!("{line}  | {when}")),
            None => {}
        }
    };
    let o =
        campaign::run_campaign(&p.plan, &p.cfg, &opts, &mut dir, &mut progress).map_err(|e| {
            CliError::Aborted(format!(
                "cannot write the manifest in {}: {e}",
                dir.path().display()
            ))
        })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    super::report::after(dir.path(), Some(opts.jobs));
    if json {
        let text = serde_json::to_string_pretty(
            &serde_json::json!({ "profile": p.plan.name, "runs": o.entries }),
        )
        .unwrap_or_default();
        say(&(text + "\n"));
    } else {
        let rows = table::rows(&o.entries);
        say(&table::results_table(&rows));
        say(&table::variation_table(&rows));
        say(&format!("outputs: {}\n", dir.path().display()));
    }
    if let Some(e) = &o.manifest_error {
        say_err(&format!("error: the manifest could not be written: {e}"));
    }
    match &o.reason {
        None => Ok(()),
        Some(r) => Err(CliError::Aborted(format!("aborted: {r}"))),
    }
}

/// `tui`: the same campaign on the operator's screen, paced in real time unless asked for
/// a fast replay (`--lockstep`).
/// `tui --replay DIR`: a past campaign on the screen; a profile beside it is refused.
pub fn replay(a: &RunArgs, dir: &std::path::Path, speed: f64) -> Result<(), CliError> {
    if a.profile.as_os_str() != super::args::NO_PROFILE {
        return Err(CliError::Input(
            "give a profile to play or --replay DIR to look at a past campaign, not both".into(),
        ));
    }
    let given = [
        ("--bench", a.bench.is_some()),
        ("--bus", a.bus.is_some()),
        ("--out", a.out.is_some()),
        ("--new-subfolder", a.new_subfolder),
        ("--seed", a.seed.is_some()),
        ("--jobs", a.jobs.is_some()),
        ("--gzip", a.gzip),
        ("--candump", a.candump),
        ("--shard", a.shard.is_some()),
        ("--plant", a.plant.is_some()),
        ("--lockstep", a.lockstep),
        ("--realtime", a.realtime),
        ("--note", a.note.is_some()),
    ];
    let extra: Vec<&str> = given.iter().filter(|g| g.1).map(|g| g.0).collect();
    if !extra.is_empty() {
        return Err(CliError::Input(format!(
            "--replay plays the folder as it was recorded; it takes only --speed, not {}",
            extra.join(", ")
        )));
    }
    if !(speed.is_finite() && (0.1..=10_000.0).contains(&speed)) {
        return Err(CliError::Input(format!(
            "--speed {speed}: need 0.1 to 10000 bench seconds per second"
        )));
    }
    crate::tui::app::run_replay(dir, speed).map_err(CliError::Input)
}

pub fn tui(mut a: RunArgs) -> Result<(), CliError> {
    if a.profile.as_os_str() == super::args::NO_PROFILE {
        return Err(CliError::Input(
            "a profile is needed (or --replay DIR for a past campaign)".into(),
        ));
    }
    if a.jobs.is_some() {
        return Err(CliError::Input(
            "the screen plays one run at a time: --jobs is for `run`".into(),
        ));
    }
    a.realtime = !a.lockstep;
    let (p, dir, opts) = start(&a)?;
    let out = dir.path().to_path_buf();
    let Some(o) = crate::tui::app::run_tui(p.plan, p.cfg, opts, dir).map_err(CliError::Aborted)?
    else {
        say(&format!(
            "quit before the start: nothing ran ({} holds the inputs only)\n",
            out.display()
        ));
        return Ok(());
    };
    // the same outputs and the same last words as `run`
    super::report::after(&out, None);
    let rows = table::rows(&o.entries);
    say(&table::results_table(&rows));
    say(&table::variation_table(&rows));
    say(&format!("outputs: {}\n", out.display()));
    if let Some(e) = &o.manifest_error {
        say_err(&format!("error: the manifest could not be written: {e}"));
    }
    match &o.reason {
        None => {
            say(&format!("completed: every run ({})\n", o.entries.len()));
            Ok(())
        }
        Some(r) => Err(CliError::Aborted(format!("aborted: {r}"))),
    }
}

fn progress_bar(
    total: usize,
    clock: &crate::campaign::progress::CampaignClock,
) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(total as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs  {prefix}\n{msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_prefix(clock.describe(0.0));
    b.enable_steady_tick(std::time::Duration::from_millis(500));
    b
}

/// One finished run's line: `place` of `total` counts from 1 (the run's number, but in a
/// shard its place in the shard).
fn progress_line(place: usize, total: usize, e: &SummaryEntry) -> String {
    let f = |v: Option<f64>| v.map_or("-".into(), crate::output::decimal::one);
    // a shard's place differs from the run's number: both are said
    let name = if place == e.index {
        e.name.clone()
    } else {
        format!("run {} {}", e.index, e.name)
    };
    format!(
        "[{:>3}/{total}] {:<40} {:<10} mean |e| {:>8} N  peak {:>8} N{}",
        place,
        name,
        format!("{:?}", e.outcome).to_lowercase(),
        f(e.mean_abs_error_n),
        f(e.peak_abs_error_n),
        e.invalid
            .as_ref()
            .map(|i| format!("  INVALID: {i}"))
            .unwrap_or_default()
    )
}
