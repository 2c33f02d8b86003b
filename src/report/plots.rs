//! The report's figures, each as SVG and PNG (plotters; text in the embedded DejaVu Sans, so a
//! machine without fonts draws the same): a condition's time series with every mode
//! overlaid (the paper's Figs. 6, 17, 18), the enhancement per cell beside the paper's, the
//! Bode plot of Z_sf measured and modelled, and the spread of repeated or perturbed runs.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

/// Figure size in pixels (PNG) and user units (SVG).
pub const SIZE: (u32, u32) = (1000, 640);

const FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// Registers the embedded font once (plotters keeps a process-wide table).
fn font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A drawing error, in words.
pub type PlotResult<T = ()> = Result<T, String>;

fn e<E: std::fmt::Display>(x: E) -> String {
    x.to_string()
}

/// Each mode's colour, the same in every figure.
pub fn mode_colour(mode: &str) -> RGBColor {
    match mode {
        "none" => RGBColor(60, 60, 60),
        "gcf1" => RGBColor(31, 119, 180),
        "gcf2_gcf3" => RGBColor(44, 160, 44),
        "compound" => RGBColor(214, 39, 40),
        "cross_ff" => RGBColor(148, 103, 189),
        // the two campaigns of a comparison
        "A" => RGBColor(120, 120, 120),
        "B" => RGBColor(23, 190, 207),
        _ => RGBColor(255, 127, 14),
    }
}

/// A figure's drawing as SVG and as PNG.
pub type DrawSvg<'a> = dyn for<'b> Fn(&DrawingArea<SVGBackend<'b>, Shift>) -> PlotResult + 'a;
pub type DrawPng<'a> = dyn for<'b> Fn(&DrawingArea<BitMapBackend<'b>, Shift>) -> PlotResult + 'a;

/// Draws `draw` into `<stem>.svg` and `<stem>.png`; returns both paths. Both are drawn in
/// memory and written atomically (never through a planted link, never half a figure).
pub fn both(stem: &Path, draw: &DrawSvg, draw_png: &DrawPng) -> PlotResult<[PathBuf; 2]> {
    font();
    let svg = stem.with_extension("svg");
    let png = stem.with_extension("png");
    let (svg_text, png_bytes) = draw_in_memory(draw, draw_png)?;
    let write = |p: &Path, b: &[u8]| bench_config::fsio::write_atomic(p, b).map_err(e);
    write(&svg, svg_text.as_bytes())?;
    write(&png, &png_bytes)?;
    Ok([svg, png])
}

fn draw_in_memory(draw: &DrawSvg, draw_png: &DrawPng) -> PlotResult<(String, Vec<u8>)> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        draw(&root)?;
        root.present().map_err(e)?;
    }
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        draw_png(&root)?;
        root.present().map_err(e)?;
    }
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, SIZE.0, SIZE.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(e)?;
        w.write_image_data(&rgb).map_err(e)?;
    }
    Ok((text, png_bytes))
}

/// The series' legend in a white box.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    c: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> PlotResult {
    c.configure_series_labels()
        .position(position)
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()
        .map_err(e)
}

/// One mode's samples of a run: time, set-point, force, error, disturbance position (mm).
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub mode: String,
    pub t_s: Vec<f64>,
    pub force_ref_n: Vec<f64>,
    pub force_n: Vec<f64>,
    pub error_n: Vec<f64>,
    pub x_d_mm: Vec<f64>,
    /// The log ended inside a line or a gzip stream (a full disk, a kill): read to its last
    /// whole line.
    pub cut: bool,
}

/// Beyond this magnitude a value is absurd for any axis of the report: it is left out of
/// the axis range and drawn at the axis' edge (an edited summary with 1e308 once made the
/// padding infinite and the plotting library loop for ever).
const PLOT_LIMIT: f64 = 1e15;

/// How many of `v` a figure cannot place: not finite, or beyond `PLOT_LIMIT`.
pub fn out_of_range(v: impl IntoIterator<Item = f64>) -> usize {
    v.into_iter()
        .filter(|x| !(x.is_finite() && x.abs() <= PLOT_LIMIT))
        .count()
}

impl Series {
    /// Values of this log a figure cannot place.
    pub fn out_of_range(&self) -> usize {
        [
            &self.t_s,
            &self.force_ref_n,
            &self.force_n,
            &self.error_n,
            &self.x_d_mm,
        ]
        .iter()
        .map(|v| out_of_range(v.iter().copied()))
        .sum()
    }
}

/// What the report says under a figure with `n` values it could not place.
pub fn out_of_range_note(n: usize) -> Option<String> {
    (n > 0).then(|| {
        format!(
            "Out of range: {n} value(s) of this figure are not finite or beyond ±{PLOT_LIMIT:e} (an edited or damaged file?); they are drawn at the axis' edge (NaN not at all) and left out of its range."
        )
    })
}

/// An axis range that always has a finite, non-zero width: from the finite, not absurd
/// values, padded by 5 % (and by a millionth of its magnitude, so that one value repeated
/// still spans something).
fn range(v: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && x.abs() <= PLOT_LIMIT)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let pad = ((hi - lo) * 0.05)
        .max(hi.abs().max(lo.abs()) * 1e-6)
        .max(1e-9);
    (lo - pad)..(hi + pad)
}

/// `v` as drawn on an axis `r`: inside it (a value beyond is drawn at the edge), NaN as NaN.
fn clip(v: f64, r: &std::ops::Range<f64>) -> f64 {
    if v.is_nan() {
        v
    } else {
        v.clamp(r.start, r.end)
    }
}

/// A condition's time series: force (set-point dashed), force error, disturbance position,
/// one colour per mode.
pub fn time_series<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    runs: &[Series],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 22)).map_err(e)?;
    let panels = root.split_evenly((3, 1));
    let t = range(runs.iter().flat_map(|r| r.t_s.iter().copied()));
    type Pick = fn(&Series) -> &Vec<f64>;
    let rows: [(&str, Pick); 3] = [
        ("force F (N)", |r| &r.force_n),
        ("force error e (N)", |r| &r.error_n),
        ("disturbance x_D (mm)", |r| &r.x_d_mm),
    ];
    for (i, (panel, (label, pick))) in panels.iter().zip(rows).enumerate() {
        let y = range(runs.iter().flat_map(|r| {
            let mut v = pick(r).clone();
            if i == 0 {
                v.extend(&r.force_ref_n);
            }
            v
        }));
        let mut c = ChartBuilder::on(panel)
            .margin(6)
            .x_label_area_size(if i == 2 { 34 } else { 16 })
            .y_label_area_size(64)
            .build_cartesian_2d(t.clone(), y.clone())
            .map_err(e)?;
        let mut mesh = c.configure_mesh();
        mesh.y_desc(label).light_line_style(WHITE.mix(0.0));
        if i == 2 {
            mesh.x_desc("time (s)");
        }
        mesh.draw().map_err(e)?;
        for r in runs {
            let colour = mode_colour(&r.mode);
            let pts = r
                .t_s
                .iter()
                .zip(pick(r))
                .map(|(&x, &v)| (clip(x, &t), clip(v, &y)));
            let s = c
                .draw_series(LineSeries::new(pts, colour.stroke_width(1)))
                .map_err(e)?;
            if i == 1 {
                s.label(r.mode.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
            }
        }
        if i == 0
            && let Some(r) = runs.first()
        {
            let pts: Vec<(f64, f64)> = r
                .t_s
                .iter()
                .copied()
                .zip(r.force_ref_n.iter().copied())
                .map(|(x, v)| (clip(x, &t), clip(v, &y)))
                .collect();
            c.draw_series(DashedLineSeries::new(pts, 6, 4, BLACK.stroke_width(1)))
                .map_err(e)?
                .label("set-point")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK));
        }
        if i < 2 {
            legend(&mut c, SeriesLabelPosition::UpperRight)?;
        }
    }
    Ok(())
}

/// One bar of the enhancement chart: a cell, a mode, the measured and the paper's value.
#[derive(Debug, Clone)]
pub struct Bar {
    pub cell: String,
    pub mode: String,
    pub measured_pct: Option<f64>,
    pub paper_pct: Option<f64>,
}

/// A chart whose x axis holds `n` categories centred on 0, 1, …, and `y` upwards.
fn category_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    title: &str,
    n: usize,
    y: std::ops::Range<f64>,
) -> PlotResult<
    ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
> {
    let n = n.max(1) as f64;
    ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5..n - 0.5, y)
        .map_err(e)
}

/// A category axis's label: the name at an integer position, nothing between.
fn centre_label(names: &[String], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() > 1e-6 || i < 0.0 {
        return String::new();
    }
    names.get(i as usize).cloned().unwrap_or_default()
}

/// The distinct values in their first order.
fn distinct<'a>(v: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for x in v {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// Enhancement per cell and mode as bars, the paper's value as a black tick on each.
pub fn enhancement_bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    bars: &[Bar],
) -> PlotResult {
    let cells = distinct(bars.iter().map(|b| b.cell.as_str()));
    let modes = distinct(bars.iter().map(|b| b.mode.as_str()));
    let values = bars
        .iter()
        .flat_map(|b| [b.measured_pct, b.paper_pct])
        .flatten();
    let y = range(values.chain([0.0, 100.0]));
    let mut c = category_chart(root, title, cells.len(), y.clone())?;
    let labels: Vec<String> = cells.iter().map(|c| c.to_string()).collect();
    c.configure_mesh()
        .y_desc("enhancement (%)")
        .x_labels(2 * cells.len() + 1)
        .x_label_formatter(&move |x| centre_label(&labels, *x))
        .x_label_style(("sans-serif", 11))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(e)?;
    let w = 0.8 / modes.len().max(1) as f64;
    for (mi, mode) in modes.iter().enumerate() {
        let colour = mode_colour(mode);
        let mine: Vec<(f64, &Bar)> = bars
            .iter()
            .filter(|b| b.mode == *mode)
            .filter_map(|b| {
                cells
                    .iter()
                    .position(|c| *c == b.cell)
                    .map(|ci| (ci as f64 - 0.4 + w * mi as f64, b))
            })
            .collect();
        c.draw_series(mine.iter().filter_map(|(x, b)| {
            b.measured_pct
                .map(|v| Rectangle::new([(*x, 0.0), (x + w * 0.9, clip(v, &y))], colour.filled()))
        }))
        .map_err(e)?
        .label(mode.to_string())
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
        c.draw_series(mine.iter().filter_map(|(x, b)| {
            b.paper_pct.map(|v| {
                let v = clip(v, &y);
                PathElement::new(vec![(*x, v), (x + w * 0.9, v)], BLACK.stroke_width(3))
            })
        }))
        .map_err(e)?;
    }
    legend(&mut c, SeriesLabelPosition::UpperRight)
}

/// One curve of the Bode plot: a mode's measured points (one method) or its model line.
#[derive(Debug, Clone)]
pub struct Curve {
    pub mode: String,
    /// `stepped_sine`, `chirp`, `multisine` or `model`.
    pub method: String,
    pub points: Vec<(f64, f64, f64)>,
}

/// |Z_sf| (dB re 1 N/mm) and phase against log frequency; measurements as marks, the model
/// as lines.
pub fn bode<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    curves: &[Curve],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 22)).map_err(e)?;
    let (top, bottom) = root.split_vertically(SIZE.1 as i32 / 2);
    let f = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .filter(|f| *f > 0.0 && *f <= PLOT_LIMIT);
    let (lo, hi) = f.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo / 1.2, hi * 1.2)
    } else {
        (0.1, 20.0)
    };
    for (i, panel) in [top, bottom].iter().enumerate() {
        let pick = |p: &(f64, f64, f64)| if i == 0 { 20.0 * p.1.log10() } else { p.2 };
        let y = range(curves.iter().flat_map(|c| c.points.iter().map(pick)));
        let mut c = ChartBuilder::on(panel)
            .margin(8)
            .x_label_area_size(if i == 1 { 34 } else { 16 })
            .y_label_area_size(64)
            .build_cartesian_2d((lo..hi).log_scale(), y.clone())
            .map_err(e)?;
        let mut mesh = c.configure_mesh();
        mesh.y_desc(if i == 0 {
            "|Z_sf| (dB re 1 N/mm)"
        } else {
            "phase (°)"
        });
        if i == 1 {
            mesh.x_desc("frequency (Hz)");
        }
        mesh.draw().map_err(e)?;
        for cv in curves {
            let colour = mode_colour(&cv.mode);
            let pts: Vec<(f64, f64)> = cv
                .points
                .iter()
                .map(|p| (p.0.clamp(lo, hi), clip(pick(p), &y)))
                .collect();
            let name = format!("{} {}", cv.mode, cv.method);
            if cv.method == "model" {
                let s = c
                    .draw_series(DashedLineSeries::new(pts, 8, 4, colour.stroke_width(2)))
                    .map_err(e)?;
                if i == 0 {
                    s.label(name).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                }
            } else {
                let s = c
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 4, colour.filled())))
                    .map_err(e)?;
                if i == 0 {
                    s.label(name)
                        .legend(move |(x, y)| Circle::new((x + 9, y), 4, colour.filled()));
                }
            }
        }
        if i == 0 {
            legend(&mut c, SeriesLabelPosition::UpperLeft)?;
        }
    }
    Ok(())
}

/// One group of the spread figure: a disturbance and a mode, the mean enhancement of each of
/// its runs (repetitions, plant variations).
#[derive(Debug, Clone)]
pub struct Group {
    pub label: String,
    pub mode: String,
    pub values: Vec<f64>,
}

/// The spread of the mean enhancement over repeated or perturbed runs: each run a mark, the
/// range a line, per disturbance and mode.
pub fn spread<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    groups: &[Group],
) -> PlotResult {
    let y = range(
        groups
            .iter()
            .flat_map(|g| g.values.iter().copied())
            .chain([0.0]),
    );
    let mut c = category_chart(root, title, groups.len(), y.clone())?;
    let names: Vec<String> = groups
        .iter()
        .map(|g| format!("{} {}", g.label, g.mode))
        .collect();
    c.configure_mesh()
        .y_desc("mean enhancement (%)")
        .x_labels(2 * groups.len() + 1)
        .x_label_formatter(&move |x| centre_label(&names, *x))
        .x_label_style(("sans-serif", 11))
        .draw()
        .map_err(e)?;
    for (i, g) in groups.iter().enumerate() {
        let (colour, x, v) = (mode_colour(&g.mode), i as f64, &g.values);
        let k = v.len().max(1) as f64;
        c.draw_series(v.iter().enumerate().map(|(j, v)| {
            Circle::new(
                (x - 0.2 + 0.4 * j as f64 / k, clip(*v, &y)),
                3,
                colour.filled(),
            )
        }))
        .map_err(e)?;
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(*y), b.max(*y))
            });
        if lo.is_finite() {
            c.draw_series([PathElement::new(
                vec![(x, clip(lo, &y)), (x, clip(hi, &y))],
                colour.stroke_width(2),
            )])
            .map_err(e)?;
        }
    }
    Ok(())
}
