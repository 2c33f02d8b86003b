//! The report's figures, each as SVG and PNG (plotters; text in the embedded DejaVu Sans, so a
//! machine without fonts draws the same), and what they share: colours, the legend column
//! beside the data, markers, axis ranges. Here: the enhancement per cell beside the paper's
//! and the spread of repeated or perturbed runs; the time series (`timeplot`) and the Bode
//! plot (`bode`) have their own modules.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

/// Figure size in pixels (PNG) and user units (SVG).
pub const SIZE: (u32, u32) = (1000, 640);

const FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

/// Registers the embedded font once (plotters keeps a process-wide table).
pub(super) fn font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A drawing error, in words.
pub type PlotResult<T = ()> = Result<T, String>;

pub fn e<E: std::fmt::Display>(x: E) -> String {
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
        "own_motion_ff" => RGBColor(140, 86, 75),
        _ => RGBColor(188, 189, 34),
    }
}

/// The force set-point's colour: no mode's (it was once drawn in `none`'s near-black).
pub const SETPOINT_COLOUR: RGBColor = RGBColor(255, 127, 14);

/// Width of the legend column at a figure's right (pixels): legends never cover data.
pub const LEGEND_PX: u32 = 170;

/// A marker's shape: one per amplitude in the Bode plot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Circle,
    Triangle,
    Square,
    Diamond,
    TriangleDown,
    Cross,
    Plus,
    /// Past the seven shapes, the marker's number (`8`, `9`, …): never a repeated shape.
    Number(usize),
}

/// The distinct shapes before markers become numbers.
pub const SHAPES: usize = 7;

impl Shape {
    /// The shape of the `i`-th of several: seven shapes, then numbers from 8.
    pub fn nth(i: usize) -> Self {
        match i {
            0 => Shape::Circle,
            1 => Shape::Triangle,
            2 => Shape::Square,
            3 => Shape::Diamond,
            4 => Shape::TriangleDown,
            5 => Shape::Cross,
            6 => Shape::Plus,
            n => Shape::Number(n + 1),
        }
    }
}

/// What a legend entry shows beside its words.
#[derive(Debug, Clone, Copy)]
pub enum Swatch {
    Line(RGBColor),
    Dashed(RGBColor),
    Bar(RGBColor),
    /// A marker, filled or hollow.
    Marker(Shape, RGBColor, bool),
    /// A shaded span (the evaluation window).
    Shade(RGBColor),
    /// Words only (a note).
    Note,
}

/// One line of a legend.
#[derive(Debug, Clone)]
pub struct Entry {
    pub label: String,
    pub swatch: Swatch,
}

impl Entry {
    pub fn new(label: impl Into<String>, swatch: Swatch) -> Self {
        Self {
            label: label.into(),
            swatch,
        }
    }
}

/// Draws `shape` at `at` (in the area's coordinates).
pub fn mark<DB: DrawingBackend, CT: plotters::coord::CoordTranslate>(
    area: &DrawingArea<DB, CT>,
    shape: Shape,
    at: CT::From,
    colour: RGBColor,
    filled: bool,
) -> PlotResult
where
    CT::From: Clone,
{
    let style = if filled {
        colour.filled()
    } else {
        colour.stroke_width(2)
    };
    match shape {
        Shape::Circle => area.draw(&Circle::new(at, 4, style)),
        Shape::Triangle if filled => area.draw(&TriangleMarker::new(at, 6, style)),
        // plotters fills its triangle whatever the style: a hollow one is drawn as a path
        Shape::Triangle => area.draw(
            &(EmptyElement::at(at)
                + PathElement::new(vec![(0, -6), (6, 4), (-6, 4), (0, -6)], style)),
        ),
        Shape::Square => {
            area.draw(&(EmptyElement::at(at) + Rectangle::new([(-4, -4), (4, 4)], style)))
        }
        Shape::Diamond if filled => area.draw(
            &(EmptyElement::at(at) + Polygon::new(vec![(0, -6), (6, 0), (0, 6), (-6, 0)], style)),
        ),
        Shape::Diamond => area.draw(
            &(EmptyElement::at(at)
                + PathElement::new(vec![(0, -6), (6, 0), (0, 6), (-6, 0), (0, -6)], style)),
        ),
        Shape::TriangleDown if filled => area
            .draw(&(EmptyElement::at(at) + Polygon::new(vec![(0, 6), (6, -4), (-6, -4)], style))),
        Shape::TriangleDown => area.draw(
            &(EmptyElement::at(at)
                + PathElement::new(vec![(0, 6), (6, -4), (-6, -4), (0, 6)], style)),
        ),
        // strokes have no inside: a weak point's cross or plus is drawn thin
        Shape::Cross | Shape::Plus => {
            let width = if filled { 3 } else { 1 };
            let arms = if shape == Shape::Cross {
                [[(-5, -5), (5, 5)], [(-5, 5), (5, -5)]]
            } else {
                [[(-6, 0), (6, 0)], [(0, -6), (0, 6)]]
            };
            arms.iter().try_for_each(|arm| {
                area.draw(
                    &(EmptyElement::at(at.clone())
                        + PathElement::new(arm.to_vec(), colour.stroke_width(width))),
                )
            })
        }
        // a weak point's number is in parentheses
        Shape::Number(n) => {
            let label = if filled {
                n.to_string()
            } else {
                format!("({n})")
            };
            let font = ("sans-serif", 13).into_font().color(&colour);
            let half = 4 * label.len() as i32;
            area.draw(&(EmptyElement::at(at) + Text::new(label, (-half, -7), font)))
        }
    }
    .map_err(e)
}

/// `text` in lines of at most `width` characters, broken between words (a longer word is
/// a line of its own).
pub fn wrap_words(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// Splits `area` into the data (left) and a legend column of `LEGEND_PX` (right).
pub fn legend_split<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let w = area.dim_in_pixel().0;
    area.split_horizontally(w.saturating_sub(LEGEND_PX) as i32)
}

/// Draws `entries` top-down in `area`, a column beside the data; words that do not fit on
/// one line wrap.
pub fn legend_column<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
) -> PlotResult {
    let font = ("sans-serif", 13).into_font();
    let chars = (LEGEND_PX as usize).saturating_sub(34) / 7;
    let mut y = 14;
    for en in entries {
        let (x0, x1) = (6, 26);
        let line = |pts: Vec<(i32, i32)>, c: RGBColor| {
            area.draw(&PathElement::new(pts, c.stroke_width(2)))
                .map_err(e)
        };
        match en.swatch {
            Swatch::Line(c) => line(vec![(x0, y), (x1, y)], c)?,
            Swatch::Dashed(c) => {
                line(vec![(x0, y), (x0 + 6, y)], c)?;
                line(vec![(x0 + 10, y), (x0 + 16, y)], c)?;
            }
            Swatch::Bar(c) => area
                .draw(&Rectangle::new(
                    [(x0 + 4, y - 5), (x1 - 4, y + 5)],
                    c.filled(),
                ))
                .map_err(e)?,
            Swatch::Marker(shape, c, filled) => mark(area, shape, ((x0 + x1) / 2, y), c, filled)?,
            Swatch::Shade(c) => area
                .draw(&Rectangle::new(
                    [(x0, y - 6), (x1, y + 6)],
                    c.mix(0.15).filled(),
                ))
                .map_err(e)?,
            Swatch::Note => {}
        }
        let x = if matches!(en.swatch, Swatch::Note) {
            x0
        } else {
            x1 + 6
        };
        for line in wrap_words(&en.label, chars.max(8)) {
            area.draw(&Text::new(line, (x, y - 7), font.clone()))
                .map_err(e)?;
            y += 16;
        }
        y += 2;
    }
    Ok(())
}

/// A figure's drawing as SVG and as PNG.
pub type DrawSvg<'a> = dyn for<'b> Fn(&DrawingArea<SVGBackend<'b>, Shift>) -> PlotResult + 'a;
pub type DrawPng<'a> = dyn for<'b> Fn(&DrawingArea<BitMapBackend<'b>, Shift>) -> PlotResult + 'a;

/// Draws `draw` into `<stem>.svg` and `<stem>.png`; returns both paths. Both are drawn in
/// memory and written atomically (never through a planted link, never half a figure).
pub fn both(stem: &Path, draw: &DrawSvg, draw_png: &DrawPng) -> PlotResult<[PathBuf; 2]> {
    both_sized(stem, SIZE, draw, draw_png)
}

/// As `both`, `size` pixels (a figure with more rows is taller, its rows as high as others').
pub fn both_sized(
    stem: &Path,
    size: (u32, u32),
    draw: &DrawSvg,
    draw_png: &DrawPng,
) -> PlotResult<[PathBuf; 2]> {
    font();
    // appended, not `with_extension`: a stem such as `time-sine-1mm-0.5hz` has a dot
    let with = |ext: &str| {
        let mut name = stem.as_os_str().to_owned();
        name.push(format!(".{ext}"));
        PathBuf::from(name)
    };
    let (svg, png) = (with("svg"), with("png"));
    let (svg_text, png_bytes) = draw_in_memory(size, draw, draw_png)?;
    let write = |p: &Path, b: &[u8]| bench_config::fsio::write_atomic(p, b).map_err(e);
    write(&svg, svg_text.as_bytes())?;
    write(&png, &png_bytes)?;
    Ok([svg, png])
}

fn draw_in_memory(
    size: (u32, u32),
    draw: &DrawSvg,
    draw_png: &DrawPng,
) -> PlotResult<(String, Vec<u8>)> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        draw(&root)?;
        root.present().map_err(e)?;
    }
    let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        draw_png(&root)?;
        root.present().map_err(e)?;
    }
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(e)?;
        w.write_image_data(&rgb).map_err(e)?;
    }
    Ok((text, png_bytes))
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
pub fn range(v: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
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
pub(super) fn clip(v: f64, r: &std::ops::Range<f64>) -> f64 {
    if v.is_nan() {
        v
    } else {
        v.clamp(r.start, r.end)
    }
}

/// Which campaign a bar is of: the only one, or A or B of a comparison (B drawn lighter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Side {
    Only,
    A,
    B,
}

/// One bar of the enhancement chart: a cell, a mode, the measured and the paper's value;
/// `changed` frames it in black (a comparison's cell that moved).
#[derive(Debug, Clone)]
pub struct Bar {
    pub cell: String,
    pub mode: String,
    pub side: Side,
    pub measured_pct: Option<f64>,
    pub paper_pct: Option<f64>,
    pub changed: bool,
}

/// The frame of a changed cell: black, thick (no mode's colour: compound's red once hid it).
pub const CHANGED_COLOUR: RGBColor = RGBColor(0, 0, 0);

/// A chart whose x axis holds `n` categories centred on 0, 1, …, and `y` upwards.
fn category_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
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
        .margin(10)
        .x_label_area_size(if n > UPRIGHT_CATEGORIES as f64 {
            110
        } else {
            36
        })
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5..n - 0.5, y)
        .map_err(e)
}

/// Most categories labelled upright; more are written turned, top to bottom.
const UPRIGHT_CATEGORIES: usize = 10;

/// Category names on the x axis: upright for a few, turned for many (so that 54 of them no
/// longer smear into each other), drawn by hand below the axis (plotters' own turned labels
/// start inside the plot).
fn category_mesh<DB: DrawingBackend>(
    c: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    area: &DrawingArea<DB, Shift>,
    names: &[String],
    y_desc: &str,
) -> PlotResult {
    let n = names.len();
    let upright = n <= UPRIGHT_CATEGORIES;
    c.configure_mesh()
        .y_desc(y_desc)
        .x_labels(2 * n + 1)
        .x_label_formatter(&|x| {
            if upright {
                centre_label(names, *x)
            } else {
                String::new()
            }
        })
        .x_label_style(("sans-serif", 11))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(e)?;
    if upright {
        return Ok(());
    }
    let base = area.get_base_pixel();
    let y0 = c.y_range().start;
    let font = ("sans-serif", 11)
        .into_font()
        .transform(FontTransform::Rotate90);
    for (i, name) in names.iter().enumerate() {
        let (px, py) = c.backend_coord(&(i as f64, y0));
        let at = (px - base.0 + 6, py - base.1 + 6);
        let short: String = name.chars().take(18).collect();
        area.draw(&Text::new(short, at, font.clone())).map_err(e)?;
    }
    Ok(())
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
fn distinct<T: PartialEq + Clone>(v: impl Iterator<Item = T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for x in v {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}

/// Enhancement per cell (a group on the x axis) and mode (a bar in it, coloured), the
/// paper's value as a black tick on a bar, a changed cell framed in black; the legend in the
/// column at the right with `extra` entries after the modes.
pub fn enhancement_bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    bars: &[Bar],
    extra: &[Entry],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 20)).map_err(e)?;
    let (data, legend) = legend_split(&root);
    let cells = distinct(bars.iter().map(|b| b.cell.clone()));
    let slots = distinct(bars.iter().map(|b| (b.mode.clone(), b.side)));
    let values = bars
        .iter()
        .flat_map(|b| [b.measured_pct, b.paper_pct])
        .flatten();
    let y = range(values.chain([0.0, 100.0]));
    let mut c = category_chart(&data, cells.len(), y.clone())?;
    category_mesh(&mut c, &data, &cells, "enhancement (%)")?;
    let w = 0.8 / slots.len().max(1) as f64;
    let area = c.plotting_area();
    for b in bars {
        let (Some(ci), Some(si)) = (
            cells.iter().position(|c| *c == b.cell),
            slots.iter().position(|s| s.0 == b.mode && s.1 == b.side),
        ) else {
            continue;
        };
        let x = ci as f64 - 0.4 + w * si as f64;
        let colour = mode_colour(&b.mode);
        let fill = if b.side == Side::B {
            colour.mix(0.45).filled()
        } else {
            colour.filled()
        };
        if let Some(v) = b.measured_pct {
            let top = clip(v, &y);
            area.draw(&Rectangle::new([(x, 0.0), (x + w * 0.9, top)], fill))
                .map_err(e)?;
            if b.changed {
                let frame = CHANGED_COLOUR.stroke_width(3);
                area.draw(&Rectangle::new([(x, 0.0), (x + w * 0.9, top)], frame))
                    .map_err(e)?;
            }
        }
        if let Some(v) = b.paper_pct {
            let v = clip(v, &y);
            let tick = PathElement::new(vec![(x, v), (x + w * 0.9, v)], BLACK.stroke_width(3));
            area.draw(&tick).map_err(e)?;
        }
    }
    let mut entries: Vec<Entry> = distinct(bars.iter().map(|b| b.mode.clone()))
        .into_iter()
        .map(|m| {
            let colour = mode_colour(&m);
            Entry::new(m, Swatch::Bar(colour))
        })
        .collect();
    if bars.iter().any(|b| b.paper_pct.is_some()) {
        entries.push(Entry::new("the paper (black tick)", Swatch::Line(BLACK)));
    }
    entries.extend_from_slice(extra);
    legend_column(&legend, &entries)
}

/// One group of the spread figure: a disturbance and a mode, the mean enhancement of each of
/// its runs (repetitions, plant variations).
#[derive(Debug, Clone)]
pub struct Group {
    pub label: String,
    pub mode: String,
    pub values: Vec<f64>,
}

/// The spread of the mean enhancement over repeated or perturbed runs: a disturbance per
/// x group, a mode per colour in it, each run a mark and the range a line.
pub fn spread<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    groups: &[Group],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 20)).map_err(e)?;
    let (data, legend) = legend_split(&root);
    let y = range(
        groups
            .iter()
            .flat_map(|g| g.values.iter().copied())
            .chain([0.0]),
    );
    let labels = distinct(groups.iter().map(|g| g.label.clone()));
    let modes = distinct(groups.iter().map(|g| g.mode.clone()));
    let mut c = category_chart(&data, labels.len(), y.clone())?;
    category_mesh(&mut c, &data, &labels, "mean enhancement (%)")?;
    let w = 0.8 / modes.len().max(1) as f64;
    let area = c.plotting_area();
    for g in groups {
        let (Some(li), Some(mi)) = (
            labels.iter().position(|l| *l == g.label),
            modes.iter().position(|m| *m == g.mode),
        ) else {
            continue;
        };
        let (colour, v) = (mode_colour(&g.mode), &g.values);
        let x = li as f64 - 0.4 + w * (mi as f64 + 0.5);
        let k = v.len().max(1) as f64;
        for (j, v) in v.iter().enumerate() {
            let at = (x - 0.3 * w + 0.6 * w * j as f64 / k, clip(*v, &y));
            area.draw(&Circle::new(at, 3, colour.filled())).map_err(e)?;
        }
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(*y), b.max(*y))
            });
        if lo.is_finite() {
            let line = PathElement::new(
                vec![(x, clip(lo, &y)), (x, clip(hi, &y))],
                colour.stroke_width(2),
            );
            area.draw(&line).map_err(e)?;
        }
    }
    let entries: Vec<Entry> = modes
        .iter()
        .map(|m| {
            Entry::new(
                m.clone(),
                Swatch::Marker(Shape::Circle, mode_colour(m), true),
            )
        })
        .collect();
    legend_column(&legend, &entries)
}
