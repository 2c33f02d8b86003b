//! Writing a campaign's report: the figures into `plots/`, then `report.md` and a
//! self-contained `report.html`.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use super::bode::{self, Curve, Point};
use super::campaign::{Campaign, MAX_TIME_SERIES, ReportError, condition, load, series};
use super::doc::{self, Block, Doc, Written, parallel_map};
use super::plots::{self, Bar, Side};
use super::timeplot;

fn plot_err(name: &str) -> impl Fn(String) -> ReportError + '_ {
    move |detail| ReportError::Plot {
        name: name.into(),
        detail,
    }
}

/// Draws one figure into `plots/<name>.{svg,png}`; returns the PNG's path relative to the
/// folder.
fn figure(
    c: &Campaign,
    name: &str,
    svg: &plots::DrawSvg,
    png: &plots::DrawPng,
) -> Result<String, ReportError> {
    figure_sized(c, name, plots::SIZE, svg, png)
}

/// As `figure`, `size` pixels.
fn figure_sized(
    c: &Campaign,
    name: &str,
    size: (u32, u32),
    svg: &plots::DrawSvg,
    png: &plots::DrawPng,
) -> Result<String, ReportError> {
    let dir = bench_config::fsio::subdir(&c.dir, "plots")?;
    plots::both_sized(&dir.join(name), size, svg, png).map_err(plot_err(name))?;
    Ok(format!("plots/{name}.png"))
}

/// A drawn figure: its path (relative to the folder), its caption and the values it could
/// not place.
struct Drawn {
    path: String,
    alt: String,
    absurd: usize,
}

/// One figure of the report, to be drawn on any thread.
enum Job<'a> {
    Bars(&'static str, Vec<Bar>),
    Bode(Vec<Curve>),
    Spread(Vec<plots::Group>),
    /// A condition's time series over its runs, and its figure's file name.
    Time(String, String, Vec<&'a Value>),
}

/// Every figure the campaign has, in the report's order, and how many conditions are
/// left without a time series.
fn jobs(c: &Campaign) -> (Vec<Job<'_>>, usize) {
    let mut out = Vec::new();
    for which in ["mean", "peak"] {
        let b = bars(c, which);
        if !b.is_empty() {
            out.push(Job::Bars(which, b));
        }
    }
    if let Some(r) = &c.response {
        out.push(Job::Bode(curves(r)));
    }
    if let Some(s) = spread_of(c) {
        out.push(Job::Spread(s));
    }
    let mut by_condition: Vec<(String, Vec<&Value>)> = Vec::new();
    for r in &c.runs {
        let k = condition(r);
        match by_condition.iter_mut().find(|(c, _)| *c == k) {
            Some((_, v)) => v.push(r),
            None => by_condition.push((k, vec![r])),
        }
    }
    let left = by_condition.len().saturating_sub(MAX_TIME_SERIES);
    by_condition.truncate(MAX_TIME_SERIES);
    let mut names: Vec<String> = Vec::new();
    for (cond, runs) in by_condition {
        let name = unique(&mut names, format!("time-{}", file_safe(&cond)));
        out.push(Job::Time(name, cond, runs));
    }
    (out, left)
}

/// A condition's words as a file name's: letters, digits, `.` and `-` kept, the rest `-`
/// (`sine-1mm-0.5hz rep 2` → `sine-1mm-0.5hz-rep-2`), at most 80 characters.
pub fn file_safe(s: &str) -> String {
    let mut out = String::new();
    for ch in s.chars() {
        let keep = ch.is_ascii_alphanumeric() || ch == '.' || ch == '-' || ch == '_';
        if keep {
            out.push(ch.to_ascii_lowercase());
        } else if !out.ends_with('-') {
            out.push('-');
        }
    }
    let out = out.trim_matches(|c| c == '-' || c == '.').to_string();
    let out: String = out.chars().take(80).collect();
    if out.is_empty() {
        "condition".into()
    } else {
        out
    }
}

/// `name`, or `name-2`, `name-3`… if taken; recorded as taken.
fn unique(taken: &mut Vec<String>, name: String) -> String {
    let mut candidate = name.clone();
    let mut k = 2;
    while taken.contains(&candidate) {
        candidate = format!("{name}-{k}");
        k += 1;
    }
    taken.push(candidate.clone());
    candidate
}
/// Draws one job's figure into `plots/`; none for a time series without any log.
fn draw(c: &Campaign, job: &Job) -> Result<Option<Drawn>, ReportError> {
    let (path, alt, absurd) = match job {
        Job::Bars(which, b) => {
            let title =
                format!("{which} |force error| enhancement per cell (black ticks: the paper)");
            let p = figure(
                c,
                &format!("enhancement-{which}"),
                &|a| plots::enhancement_bars(a, &title, b, &[]),
                &|a| plots::enhancement_bars(a, &title, b, &[]),
            )?;
            let values = b
                .iter()
                .flat_map(|b| [b.measured_pct, b.paper_pct])
                .flatten();
            (p, title, plots::out_of_range(values))
        }
        Job::Bode(cv) => {
            let title = BODE_TITLE;
            let p = figure(c, "bode", &|a| bode::bode(a, title, cv), &|a| {
                bode::bode(a, title, cv)
            })?;
            let values = cv.iter().flat_map(|c| {
                c.points
                    .iter()
                    .flat_map(|p| [p.f_hz, p.z_n_per_mm, p.phase_deg])
            });
            (p, bode_caption(cv), plots::out_of_range(values))
        }
        Job::Spread(s) => {
            let title = "spread of the mean enhancement over repeated or perturbed runs";
            let p = figure(c, "spread", &|a| plots::spread(a, title, s), &|a| {
                plots::spread(a, title, s)
            })?;
            let values = s.iter().flat_map(|g| g.values.iter().copied());
            (p, title.to_string(), plots::out_of_range(values))
        }
        Job::Time(name, cond, runs) => return time_series_figure(c, name, cond, runs),
    };
    Ok(Some(Drawn { path, alt, absurd }))
}

const BODE_TITLE: &str = "Z_sf = e / X_L: measured (marks) and the linearised model (dashed)";

/// The Bode figure's caption: what it shows, what hollow points are, which modes have no
/// model line and why.
fn bode_caption(curves: &[Curve]) -> String {
    let mut t = format!("{BODE_TITLE}. A colour per mode, a marker per method and amplitude");
    if curves.iter().any(|c| c.points.iter().any(|p| !p.trusted)) {
        t += &format!("; {}", bode::HOLLOW_NOTE);
    }
    for m in bode::missing_models(curves) {
        t += &format!("; {m}");
    }
    t + "."
}

/// A condition's figure of force, error and disturbance per mode (none without a log).
fn time_series_figure(
    c: &Campaign,
    name: &str,
    cond: &str,
    runs: &[&Value],
) -> Result<Option<Drawn>, ReportError> {
    let mut logs = Vec::new();
    // a log that is missing, empty or damaged costs its own curve, said in the caption, not
    // the whole report; a log named outside the folder is still refused
    let mut not_drawn = Vec::new();
    for r in runs {
        match series(&c.dir, r) {
            Ok(s) => logs.extend(s),
            Err(
                e @ ReportError::Parse {
                    what: "summary's run log",
                    ..
                },
            ) => return Err(e),
            Err(e) => not_drawn.push(format!(
                "run {}'s log not drawn: {e}",
                r["index"].as_u64().unwrap_or(0)
            )),
        }
    }
    if logs.is_empty() {
        return Ok(None);
    }
    let title = if timeplot::size(&logs) == plots::SIZE {
        format!("{cond}: force, error and disturbance per mode")
    } else {
        format!("{cond}: force, error, disturbance and the adaptation per mode")
    };
    let zoom = runs
        .first()
        .map_or(String::new(), |r| super::campaign::zoom_caption(r));
    let path = figure_sized(
        c,
        name,
        timeplot::size(&logs),
        &|a| timeplot::time_series(a, &title, &zoom, &logs),
        &|a| timeplot::time_series(a, &title, &zoom, &logs),
    )?;
    let mut alt = if logs.iter().any(|l| l.cut) {
        format!("{cond} (a log was cut; drawn to its last whole line)")
    } else {
        cond.to_string()
    };
    for n in &not_drawn {
        alt += &format!(" ({n})");
    }
    let absurd = logs.iter().map(timeplot::Series::out_of_range).sum();
    Ok(Some(Drawn { path, alt, absurd }))
}

/// Bars of the mean and peak enhancement per cell, the paper's beside them.
fn bars(c: &Campaign, which: &str) -> Vec<Bar> {
    c.runs
        .iter()
        .filter(|r| r["mode"] != "none")
        .map(|r| Bar {
            cell: condition(r),
            mode: r["mode"].as_str().unwrap_or("?").into(),
            side: Side::Only,
            measured_pct: r[format!("{which}_enhancement_pct")].as_f64(),
            paper_pct: r[format!("paper_{which}_pct")].as_f64(),
            changed: false,
        })
        .filter(|b| b.measured_pct.is_some() || b.paper_pct.is_some())
        .collect()
}

/// The Bode curves from `frequency_response.csv`: measured per mode, method and amplitude
/// (each point trusted or not by its harmonic fraction or coherence), the model per mode.
pub fn curves(response: &(Vec<String>, Vec<Vec<String>>)) -> Vec<Curve> {
    let (h, rows) = response;
    let col = |n: &str| h.iter().position(|x| x == n);
    let (Some(m), Some(me), Some(f), Some(z), Some(ph), Some(mz), Some(mp)) = (
        col("mode"),
        col("method"),
        col("frequency_hz"),
        col("z_n_per_mm"),
        col("phase_deg"),
        col("model_z_n_per_mm"),
        col("model_phase_deg"),
    ) else {
        return Vec::new();
    };
    let (amp, hf, coh) = (
        col("amplitude_mm"),
        col("harmonic_fraction"),
        col("coherence"),
    );
    type Key = (String, String, Option<u64>);
    let mut map: BTreeMap<Key, Vec<Point>> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.len() == h.len()) {
        let num = |i: usize| r[i].parse::<f64>().ok();
        let opt = |i: Option<usize>| i.and_then(num);
        let a = opt(amp);
        if let (Some(fv), Some(zv), Some(pv)) = (num(f), num(z), num(ph)) {
            let trusted = bode::trusted(opt(hf), opt(coh));
            let key = (r[m].clone(), r[me].clone(), a.map(f64::to_bits));
            map.entry(key).or_default().push(point(fv, zv, pv, trusted));
        }
        if let (Some(fv), Some(zv), Some(pv)) = (num(f), num(mz), num(mp)) {
            let key = (r[m].clone(), "model".into(), None);
            map.entry(key).or_default().push(point(fv, zv, pv, true));
        }
    }
    map.into_iter()
        .map(|((mode, method, a), mut points)| {
            points.sort_by(|a, b| a.f_hz.total_cmp(&b.f_hz));
            points.dedup_by(|a, b| a.f_hz == b.f_hz);
            Curve {
                mode,
                method,
                amplitude_mm: a.map(f64::from_bits),
                points,
            }
        })
        .collect()
}

fn point(f_hz: f64, z_n_per_mm: f64, phase_deg: f64, trusted: bool) -> Point {
    Point {
        f_hz,
        z_n_per_mm,
        phase_deg,
        trusted,
    }
}

/// The mean enhancement of the runs of each disturbance and mode, when some group has at
/// least three (repetitions or plant variations: a robustness campaign).
fn spread_of(c: &Campaign) -> Option<Vec<plots::Group>> {
    let mut by: Vec<plots::Group> = Vec::new();
    for r in &c.runs {
        let (Some(label), Some(mode), Some(v)) = (
            r["disturbance_label"].as_str(),
            r["mode"].as_str(),
            r["mean_enhancement_pct"].as_f64(),
        ) else {
            continue;
        };
        match by.iter_mut().find(|g| g.label == label && g.mode == mode) {
            Some(g) => g.values.push(v),
            None => by.push(plots::Group {
                label: label.into(),
                mode: mode.into(),
                values: vec![v],
            }),
        }
    }
    by.iter().any(|g| g.values.len() >= 3).then_some(by)
}

/// Says under a figure how many of its values could not be placed, if any.
fn say_out_of_range(d: &mut Doc, n: usize) {
    if let Some(t) = plots::out_of_range_note(n) {
        d.push(Block::Para(t));
    }
}

/// Makes the figures and writes `report.md` and `report.html` into the campaign's folder.
pub fn write(dir: &Path) -> Result<Written, ReportError> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    write_with(dir, cores)
}

/// `write` drawing the figures on at most `threads` threads (`run --jobs N` gives N): every
/// figure is its own task, so that no core waits on the serial ones at a campaign's end.
pub fn write_with(dir: &Path, threads: usize) -> Result<Written, ReportError> {
    let c = load(dir)?;
    let mut d = doc::campaign_head(&c);
    let (jobs, left) = jobs(&c);
    // the largest figures (time series) are the report's last: drawn first, so that the
    // small ones fill the cores at the end
    let last_first: Vec<&Job> = jobs.iter().rev().collect();
    let mut drawn = parallel_map(&last_first, threads, |_, job| draw(&c, job));
    drawn.reverse();
    let mut figures = Vec::new();
    let mut time_heading = false;
    for (job, drawn) in jobs.iter().zip(drawn) {
        let Some(f) = drawn? else { continue };
        match job {
            Job::Bars(..) => {}
            Job::Bode(_) => {
                d.push(Block::Heading(2, "Dynamic compliance".into()));
                d.push(Block::Para("Every valid run's Z_sf per frequency (frequency_response.csv); the model is linearised at rest (README, docs/model.md).".into()));
                if let Job::Bode(cv) = job {
                    for m in bode::missing_models(cv) {
                        d.push(Block::Para(format!("{m}.")));
                    }
                }
            }
            Job::Spread(_) => d.push(Block::Heading(2, "Robustness".into())),
            Job::Time(..) if !time_heading => {
                time_heading = true;
                d.push(Block::Heading(2, "Time series".into()));
            }
            Job::Time(..) => {}
        }
        d.push(Block::Image {
            path: f.path.clone(),
            alt: f.alt,
        });
        say_out_of_range(&mut d, f.absurd);
        figures.push(f.path);
    }
    if time_heading && left > 0 {
        d.push(Block::Para(format!(
            "{left} more conditions are not drawn (at most {MAX_TIME_SERIES})."
        )));
    }
    remove_stale_figures(&c.dir.join("plots"), &figures);
    doc::write_both(&c.dir, "report", &d, figures, threads)
}

/// Removes figures an earlier report of this folder drew and this one did not (a
/// condition or a plot that is gone); only files with the report's own names are touched.
fn remove_stale_figures(plots: &Path, kept: &[String]) {
    let ours = |n: &str| {
        ["time-", "enhancement-", "bode.", "spread."]
            .iter()
            .any(|p| n.starts_with(p))
            && (n.ends_with(".png") || n.ends_with(".svg"))
    };
    // a `plots` that is a link (to another folder) is not ours to clean
    if !std::fs::symlink_metadata(plots).is_ok_and(|m| m.is_dir()) {
        return;
    }
    let Ok(entries) = std::fs::read_dir(plots) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let stem = name.trim_end_matches(".png").trim_end_matches(".svg");
        let kept_here = kept
            .iter()
            .any(|k| k.trim_start_matches("plots/").trim_end_matches(".png") == stem);
        if ours(&name) && !kept_here {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

impl Doc {
    fn push(&mut self, b: Block) {
        self.blocks.push(b);
    }
}
