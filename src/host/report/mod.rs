//! The campaign report: `report.md` and a self-contained `report.html` (images embedded) in
//! the out folder, with the figures in `plots/` as SVG and PNG. Made from the folder's own
//! files (manifest, summary, frequency response, run logs) at the end of a campaign and by
//! `hivc-bench report DIR`; `hivc-bench compare A B` reports two campaigns cell by cell.

pub mod compare;
pub mod doc;
pub mod plots;

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde_json::Value;

use doc::{Block, Doc};
use plots::{Bar, Curve, Series};

/// What can stop a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a campaign's {what}: {detail}", path.display())]
    Parse {
        path: PathBuf,
        what: &'static str,
        detail: String,
    },
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("figure {name}: {detail}")]
    Plot { name: String, detail: String },
}

/// A campaign folder as the report reads it.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub dir: PathBuf,
    pub manifest: Value,
    pub runs: Vec<Value>,
    /// `frequency_response.csv` as (header, rows), when there is one.
    pub response: Option<(Vec<String>, Vec<Vec<String>>)>,
}

fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|source| ReportError::Read {
        path: path.into(),
        source,
    })
}

fn read_json(path: &Path, what: &'static str) -> Result<Value, ReportError> {
    serde_json::from_str(&read_text(path)?).map_err(|err| ReportError::Parse {
        path: path.into(),
        what,
        detail: err.to_string(),
    })
}

/// Reads the campaign in `dir` (its manifest and summary must be there).
pub fn load(dir: &Path) -> Result<Campaign, ReportError> {
    let manifest = read_json(&dir.join("manifest.json"), "manifest")?;
    let summary_path = dir.join("summary.json");
    let summary = read_json(&summary_path, "summary")?;
    let runs = summary["runs"]
        .as_array()
        .cloned()
        .ok_or_else(|| ReportError::Parse {
            path: summary_path,
            what: "summary",
            detail: "no `runs` list".into(),
        })?;
    let fr = dir.join("frequency_response.csv");
    let response = fr.exists().then(|| read_text(&fr)).transpose()?.map(|t| {
        let mut lines = t
            .lines()
            .map(|l| l.split(',').map(str::to_string).collect::<Vec<_>>());
        let header = lines.next().unwrap_or_default();
        (header, lines.collect())
    });
    Ok(Campaign {
        dir: dir.into(),
        manifest,
        runs,
        response,
    })
}

/// Most samples of one series in a figure (longer logs are decimated).
const MAX_POINTS: usize = 4000;

/// Most conditions drawn as time series (the others are listed).
pub const MAX_TIME_SERIES: usize = 12;

/// A run's log as plot series (a `.csv.gz` is read through gzip); none without a log.
fn series(dir: &Path, run: &Value) -> Result<Option<Series>, ReportError> {
    let Some(name) = run["csv"].as_str() else {
        return Ok(None);
    };
    let path = dir.join(name);
    if !crate::host::outdir::stays_inside(name) {
        return Err(ReportError::Parse {
            path,
            what: "summary's run log",
            detail: "the file name leaves the campaign's folder".into(),
        });
    }
    let file = std::fs::File::open(&path).map_err(|source| ReportError::Read {
        path: path.clone(),
        source,
    })?;
    let mut text = String::new();
    let res = if name.ends_with(".gz") {
        flate2::read::MultiGzDecoder::new(file).read_to_string(&mut text)
    } else {
        std::io::BufReader::new(file).read_to_string(&mut text)
    };
    res.map_err(|source| ReportError::Read {
        path: path.clone(),
        source,
    })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n);
    let (Some(t), Some(fr), Some(f), Some(er), Some(xd)) = (
        col("time_s"),
        col("force_ref_n"),
        col("force_n"),
        col("force_error_n"),
        col("x_d_m"),
    ) else {
        return Err(ReportError::Parse {
            path,
            what: "run log",
            detail: "missing columns".into(),
        });
    };
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let step = rows.len().div_ceil(MAX_POINTS).max(1);
    let mut s = Series {
        mode: run["mode"].as_str().unwrap_or("?").into(),
        ..Default::default()
    };
    for r in rows
        .iter()
        .step_by(step)
        .filter(|r| r.len() == header.len())
    {
        let v = |i: usize| r[i].parse::<f64>().unwrap_or(f64::NAN);
        s.t_s.push(v(t));
        s.force_ref_n.push(v(fr));
        s.force_n.push(v(f));
        s.error_n.push(v(er));
        s.x_d_mm.push(v(xd) * 1e3);
    }
    Ok(Some(s))
}

/// The condition a run belongs to: its disturbance, repetition and plant factors.
pub fn condition(run: &Value) -> String {
    let mut c = run["disturbance_label"].as_str().unwrap_or("?").to_string();
    if let Some(r) = run["repetition"].as_u64().filter(|r| *r > 0) {
        c += &format!(" rep {r}");
    }
    if let Some(o) = run["plant_overrides"].as_object().filter(|o| !o.is_empty()) {
        for (k, v) in o {
            c += &format!(" {k}×{v}");
        }
    }
    c
}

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
    svg: &dyn Fn(
        &plotters::drawing::DrawingArea<plotters::backend::SVGBackend, plotters::coord::Shift>,
    ) -> plots::PlotResult,
    png: &dyn Fn(
        &plotters::drawing::DrawingArea<plotters::backend::BitMapBackend, plotters::coord::Shift>,
    ) -> plots::PlotResult,
) -> Result<String, ReportError> {
    let dir = c.dir.join("plots");
    std::fs::create_dir_all(&dir).map_err(|source| ReportError::Write {
        path: dir.clone(),
        source,
    })?;
    plots::both(&dir.join(name), svg, png).map_err(plot_err(name))?;
    Ok(format!("plots/{name}.png"))
}

/// The time-series figures, one per condition (the first `MAX_TIME_SERIES`).
fn time_series_figures(c: &Campaign) -> Result<(Vec<(String, String)>, usize), ReportError> {
    let mut by_condition: Vec<(String, Vec<&Value>)> = Vec::new();
    for r in &c.runs {
        let k = condition(r);
        match by_condition.iter_mut().find(|(c, _)| *c == k) {
            Some((_, v)) => v.push(r),
            None => by_condition.push((k, vec![r])),
        }
    }
    let mut out = Vec::new();
    for (i, (cond, runs)) in by_condition.iter().take(MAX_TIME_SERIES).enumerate() {
        let mut logs = Vec::new();
        for r in runs {
            logs.extend(series(&c.dir, r)?);
        }
        if logs.is_empty() {
            continue;
        }
        let title = format!("{cond}: force, error and disturbance per mode");
        let name = format!("time-{i:03}");
        let path = figure(c, &name, &|a| plots::time_series(a, &title, &logs), &|a| {
            plots::time_series(a, &title, &logs)
        })?;
        out.push((cond.clone(), path));
    }
    Ok((out, by_condition.len().saturating_sub(MAX_TIME_SERIES)))
}

/// Bars of the mean and peak enhancement per cell, the paper's beside them.
fn bars(c: &Campaign, which: &str) -> Vec<Bar> {
    c.runs
        .iter()
        .filter(|r| r["mode"] != "none")
        .map(|r| Bar {
            cell: condition(r),
            mode: r["mode"].as_str().unwrap_or("?").into(),
            measured_pct: r[format!("{which}_enhancement_pct")].as_f64(),
            paper_pct: r[format!("paper_{which}_pct")].as_f64(),
        })
        .filter(|b| b.measured_pct.is_some() || b.paper_pct.is_some())
        .collect()
}

/// The Bode curves from `frequency_response.csv`: measured per mode and method, the model per
/// mode.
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
    type Points = Vec<(f64, f64, f64)>;
    let mut map: BTreeMap<(String, String), Points> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.len() == h.len()) {
        let num = |i: usize| r[i].parse::<f64>().ok();
        if let (Some(fv), Some(zv), Some(pv)) = (num(f), num(z), num(ph)) {
            map.entry((r[m].clone(), r[me].clone()))
                .or_default()
                .push((fv, zv, pv));
        }
        if let (Some(fv), Some(zv), Some(pv)) = (num(f), num(mz), num(mp)) {
            map.entry((r[m].clone(), "model".into()))
                .or_default()
                .push((fv, zv, pv));
        }
    }
    map.into_iter()
        .map(|((mode, method), mut points)| {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            points.dedup_by(|a, b| a.0 == b.0);
            Curve {
                mode,
                method,
                points,
            }
        })
        .collect()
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

/// The report's files.
#[derive(Debug, Clone)]
pub struct Written {
    pub markdown: PathBuf,
    pub html: PathBuf,
    pub figures: Vec<String>,
}

/// Makes the figures and writes `report.md` and `report.html` into the campaign's folder.
pub fn write(dir: &Path) -> Result<Written, ReportError> {
    let c = load(dir)?;
    let mut d = doc::campaign_head(&c);
    let mut figures = Vec::new();
    for which in ["mean", "peak"] {
        let b = bars(&c, which);
        if b.is_empty() {
            continue;
        }
        let title = format!("{which} |force error| enhancement per cell (black ticks: the paper)");
        let p = figure(
            &c,
            &format!("enhancement-{which}"),
            &|a| plots::enhancement_bars(a, &title, &b),
            &|a| plots::enhancement_bars(a, &title, &b),
        )?;
        d.push(Block::Image {
            path: p.clone(),
            alt: title.clone(),
        });
        figures.push(p);
    }
    if let Some(r) = &c.response {
        let cv = curves(r);
        let title = "Z_sf = e / X_L: measured (marks) and the linearised model (dashed)";
        let p = figure(&c, "bode", &|a| plots::bode(a, title, &cv), &|a| {
            plots::bode(a, title, &cv)
        })?;
        d.push(Block::Heading(2, "Dynamic compliance".into()));
        d.push(Block::Para("Every valid run's Z_sf per frequency (frequency_response.csv); the model is linearised at rest (README, docs/model.md).".into()));
        d.push(Block::Image {
            path: p.clone(),
            alt: title.into(),
        });
        figures.push(p);
    }
    if let Some(s) = spread_of(&c) {
        let title = "spread of the mean enhancement over repeated or perturbed runs";
        let p = figure(&c, "spread", &|a| plots::spread(a, title, &s), &|a| {
            plots::spread(a, title, &s)
        })?;
        d.push(Block::Heading(2, "Robustness".into()));
        d.push(Block::Image {
            path: p.clone(),
            alt: title.into(),
        });
        figures.push(p);
    }
    let (ts, left) = time_series_figures(&c)?;
    if !ts.is_empty() {
        d.push(Block::Heading(2, "Time series".into()));
        for (cond, p) in &ts {
            d.push(Block::Image {
                path: p.clone(),
                alt: cond.clone(),
            });
            figures.push(p.clone());
        }
        if left > 0 {
            d.push(Block::Para(format!(
                "{left} more conditions are not drawn (at most {MAX_TIME_SERIES})."
            )));
        }
    }
    remove_stale_figures(&c.dir.join("plots"), &figures);
    doc::write_both(&c.dir, "report", &d, figures)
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
