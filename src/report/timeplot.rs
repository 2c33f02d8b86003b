//! A condition's time series, every mode overlaid (the paper's Figs. 6, 17, 18): force with
//! the set-point, force error and disturbance position, each row with the evaluation window
//! shaded, a zoom on the window's last periods beside it and its own legend in a column at
//! the right (never over the data). Where an adapting mode played (Gcf2 + Gcf3), two more
//! rows show how they adapted: Gcf3's Kp and Gcf2's K_ad, for those modes only.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::plots::{
    Entry, PlotResult, SETPOINT_COLOUR, Swatch, clip, e, legend_column, legend_split, mode_colour,
    out_of_range, range,
};

/// A log's samples: time, set-point, force, error, disturbance position (mm), Gcf3's Kp
/// (V/V) and Gcf2's K_ad (MPa).
#[derive(Debug, Clone, Default)]
pub struct Samples {
    pub t_s: Vec<f64>,
    pub force_ref_n: Vec<f64>,
    pub force_n: Vec<f64>,
    pub error_n: Vec<f64>,
    pub x_d_mm: Vec<f64>,
    pub kp_gain: Vec<f64>,
    pub k_adapt_mpa: Vec<f64>,
}

/// One row of a log as drawn, in `Samples`' order.
pub type SampleRow = [f64; 7];

impl Samples {
    /// Appends one row.
    pub fn push(&mut self, row: SampleRow) {
        for (col, v) in self.columns_mut().into_iter().zip(row) {
            col.push(v);
        }
    }

    fn columns_mut(&mut self) -> [&mut Vec<f64>; 7] {
        [
            &mut self.t_s,
            &mut self.force_ref_n,
            &mut self.force_n,
            &mut self.error_n,
            &mut self.x_d_mm,
            &mut self.kp_gain,
            &mut self.k_adapt_mpa,
        ]
    }

    fn columns(&self) -> [&Vec<f64>; 7] {
        [
            &self.t_s,
            &self.force_ref_n,
            &self.force_n,
            &self.error_n,
            &self.x_d_mm,
            &self.kp_gain,
            &self.k_adapt_mpa,
        ]
    }
}

/// The modes whose Gcf2 and Gcf3 adapt (their rows are drawn for these only).
const ADAPTING: [&str; 3] = ["gcf2_gcf3", "compound", "own_motion_ff"];

fn adapts(r: &Series) -> bool {
    ADAPTING.contains(&r.mode.as_str())
}

/// One mode's run as drawn: the whole log (decimated), the zoom's rows at full resolution,
/// the evaluation window (s of the log's time) and whether the log was cut.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub mode: String,
    pub all: Samples,
    pub zoom: Samples,
    pub window_s: Option<(f64, f64)>,
    /// The log ended inside a line or a gzip stream (a full disk, a kill): read to its last
    /// whole line.
    pub cut: bool,
}

impl Series {
    /// Values of this log a figure cannot place.
    pub fn out_of_range(&self) -> usize {
        // the adaptation's columns count only where they are drawn
        let drawn = if adapts(self) { 7 } else { 5 };
        [&self.all, &self.zoom]
            .iter()
            .flat_map(|s| s.columns().into_iter().take(drawn))
            .map(|v| out_of_range(v.iter().copied()))
            .sum()
    }
}

/// The window's shade (a light grey-blue under the lines).
const WINDOW_COLOUR: RGBColor = RGBColor(70, 130, 180);

type Pick = fn(&Samples) -> &Vec<f64>;

/// The rows: axis label and the column drawn; the last two only with an adapting mode.
const ROWS: [(&str, Pick); 5] = [
    ("force F (N)", |s| &s.force_n),
    ("force error e (N)", |s| &s.error_n),
    ("disturbance x_D (mm)", |s| &s.x_d_mm),
    ("Gcf3 Kp (V/V)", |s| &s.kp_gain),
    ("Gcf2 K_ad (MPa)", |s| &s.k_adapt_mpa),
];

/// The rows a figure of `runs` has: the adaptation's only where a mode adapts.
fn row_count(runs: &[Series]) -> usize {
    if runs.iter().any(adapts) { 5 } else { 3 }
}

/// The figure's size: the report's, and as much taller as it has rows more than three.
pub fn size(runs: &[Series]) -> (u32, u32) {
    let (w, h) = super::plots::SIZE;
    (w, h * row_count(runs) as u32 / 3)
}

/// The runs drawn in row `row`.
fn in_row(runs: &[Series], row: usize) -> impl Iterator<Item = &Series> {
    runs.iter().filter(move |r| row < 3 || adapts(r))
}

/// A condition's time series: a row per signal, each with the window shaded, a zoom on the
/// window's last periods (`zoom_caption` says which) and a legend of its own.
pub fn time_series<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    zoom_caption: &str,
    runs: &[Series],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 20)).map_err(e)?;
    let t = range(runs.iter().flat_map(|r| r.all.t_s.iter().copied()));
    let tz = range(runs.iter().flat_map(|r| r.zoom.t_s.iter().copied()));
    let has_zoom = runs.iter().any(|r| !r.zoom.t_s.is_empty());
    let rows = row_count(runs);
    for (i, row) in root.split_evenly((rows, 1)).iter().enumerate() {
        let (data, legend) = legend_split(row);
        let w = data.dim_in_pixel().0;
        let (main, zoom) = data.split_horizontally((w * 70 / 100) as i32);
        let last = i == rows - 1;
        panel(&main, runs, i, &t, false, last, None)?;
        if has_zoom {
            let caption = (i == 0).then_some(zoom_caption);
            panel(&zoom, runs, i, &tz, true, last, caption)?;
        }
        legend_column(&legend, &row_legend(runs, i))?;
    }
    Ok(())
}

/// Row `i`'s legend: the modes, the set-point (force row) and the window.
fn row_legend(runs: &[Series], i: usize) -> Vec<Entry> {
    let mut v: Vec<Entry> = Vec::new();
    for r in in_row(runs, i) {
        if !v.iter().any(|x| x.label == r.mode) {
            v.push(Entry::new(
                r.mode.clone(),
                Swatch::Line(mode_colour(&r.mode)),
            ));
        }
    }
    if i == 0 {
        v.push(Entry::new("set-point", Swatch::Dashed(SETPOINT_COLOUR)));
    }
    if runs.iter().any(|r| r.window_s.is_some()) {
        v.push(Entry::new(
            "evaluation window",
            Swatch::Shade(WINDOW_COLOUR),
        ));
    }
    v
}

/// A run's zoom's rows, or its whole log's.
fn picked(r: &Series, zoomed: bool) -> &Samples {
    if zoomed { &r.zoom } else { &r.all }
}

/// One panel: signal `row` of every run (its zoom's rows, `zoomed`) over time range `t`.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    runs: &[Series],
    row: usize,
    t: &std::ops::Range<f64>,
    zoomed: bool,
    last: bool,
    caption: Option<&str>,
) -> PlotResult {
    let (label, pick) = ROWS[row];
    let samples = |r| picked(r, zoomed);
    let y = range(in_row(runs, row).flat_map(|r| {
        let s = samples(r);
        let extra = if row == 0 { &s.force_ref_n[..] } else { &[] };
        pick(s).iter().chain(extra).copied().collect::<Vec<_>>()
    }));
    let mut b = ChartBuilder::on(area);
    b.margin(4)
        .x_label_area_size(if last { 30 } else { 14 })
        .y_label_area_size(if zoomed { 44 } else { 60 });
    if let Some(c) = caption {
        b.caption(c, ("sans-serif", 12));
    }
    let mut c = b.build_cartesian_2d(t.clone(), y.clone()).map_err(e)?;
    let mut mesh = c.configure_mesh();
    mesh.light_line_style(WHITE.mix(0.0))
        .x_labels(6)
        .y_labels(5);
    if !zoomed {
        mesh.y_desc(label);
    }
    if last {
        mesh.x_desc("time (s)");
    }
    mesh.draw().map_err(e)?;
    if let Some((w0, w1)) = runs.iter().find_map(|r| r.window_s) {
        let (a, b) = (w0.clamp(t.start, t.end), w1.clamp(t.start, t.end));
        c.draw_series([Rectangle::new(
            [(a, y.start), (b, y.end)],
            WINDOW_COLOUR.mix(0.15).filled(),
        )])
        .map_err(e)?;
    }
    for r in in_row(runs, row) {
        let s = samples(r);
        let pts = s
            .t_s
            .iter()
            .zip(pick(s))
            .map(|(&x, &v)| (clip(x, t), clip(v, &y)));
        c.draw_series(LineSeries::new(pts, mode_colour(&r.mode).stroke_width(1)))
            .map_err(e)?;
    }
    if row == 0
        && let Some(r) = runs.first()
    {
        let s = samples(r);
        let pts: Vec<(f64, f64)> = s
            .t_s
            .iter()
            .zip(&s.force_ref_n)
            .map(|(&x, &v)| (clip(x, t), clip(v, &y)))
            .collect();
        c.draw_series(DashedLineSeries::new(
            pts,
            6,
            4,
            SETPOINT_COLOUR.stroke_width(2),
        ))
        .map_err(e)?;
    }
    Ok(())
}
