//! The Bode plot of Z_sf = e / X_L: |Z| (dB re 1 N/mm) and phase against log frequency, every
//! measured frequency labelled on the axis with the decades, a colour per mode and a marker
//! per method and amplitude, points that are mostly noise hollow (and out of the axes'
//! range), the linearised model dashed, and a mode's missing model said.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::plots::{
    Entry, PlotResult, Shape, Swatch, clip, e, legend_column, legend_split, mark, mode_colour,
    range,
};

/// A stepped sine's point is mostly noise below this share of the error's power at the
/// disturbance's frequency (cross_ff's points, where the compensation leaves ~4e-5).
pub const HARMONIC_FRACTION_MIN: f64 = 0.1;

/// A broadband point is mostly noise below this coherence.
pub const COHERENCE_MIN: f64 = 0.5;

/// One point of a curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub f_hz: f64,
    pub z_n_per_mm: f64,
    pub phase_deg: f64,
    /// Above the harmonic-fraction or coherence threshold (a model point always is).
    pub trusted: bool,
}

/// One curve: a mode's measured points of one method and amplitude, or its model line.
#[derive(Debug, Clone)]
pub struct Curve {
    pub mode: String,
    /// `stepped_sine`, `chirp`, `multisine` or `model`.
    pub method: String,
    pub amplitude_mm: Option<f64>,
    pub points: Vec<Point>,
}

impl Curve {
    fn is_model(&self) -> bool {
        self.method == "model"
    }

    /// The legend's words for its marker: method and amplitude.
    fn marker_label(&self) -> String {
        let method = self.method.replace('_', " ");
        match self.amplitude_mm {
            Some(a) => format!("{method} {} mm", crate::plan::disturbance::short(a)),
            None => method,
        }
    }
}

/// Whether a measured point is trusted: its harmonic fraction or coherence (when given) at or
/// above the threshold.
pub fn trusted(harmonic_fraction: Option<f64>, coherence: Option<f64>) -> bool {
    harmonic_fraction.is_none_or(|h| h >= HARMONIC_FRACTION_MIN)
        && coherence.is_none_or(|c| c >= COHERENCE_MIN)
}

/// The modes measured without a model line, and why (the model is linearised at rest and
/// covers the paper's compensators only).
pub fn missing_models(curves: &[Curve]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for c in curves.iter().filter(|c| !c.is_model()) {
        let modelled = curves.iter().any(|m| m.is_model() && m.mode == c.mode);
        let said = out.iter().any(|o| o.starts_with(&format!("{}:", c.mode)));
        if modelled || said {
            continue;
        }
        let why = if ["none", "gcf1", "gcf2_gcf3", "compound"].contains(&c.mode.as_str()) {
            "no model (loaded: a set-point or preload other than 0 N; the model is linearised at rest)"
        } else {
            "no model (not a mode the model covers)"
        };
        out.push(format!("{}: {why}", c.mode));
    }
    out
}

/// The caption's sentence on hollow points.
pub const HOLLOW_NOTE: &str = "hollow: mostly noise (harmonic fraction < 0.1 or coherence < 0.5), left out of the axes' range";

/// A frequency as an axis label in at most three significant digits: `0.5`, `1`, `2`,
/// `12.5`, `100`, `6.41`.
pub fn hz_label(f: f64) -> String {
    if !(f.is_finite() && f > 0.0) {
        return crate::plan::disturbance::short(f);
    }
    let decimals = (2 - f.log10().floor() as i32).clamp(0, 6) as usize;
    let t = format!("{f:.decimals$}");
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    }
}

/// Most stepped-sine frequencies labelled one by one; with more, the decades and their 2×
/// and 5× are.
const MAX_LABELLED: usize = 12;

/// The labelled frequencies: every stepped sine's (a chirp's or multisine's many points would
/// print over each other) and the decades in `lo..hi`, with their 2× and 5× when no single
/// frequency is labelled.
fn key_frequencies(curves: &[Curve], lo: f64, hi: f64) -> Vec<f64> {
    let mut v: Vec<f64> = curves
        .iter()
        .filter(|c| c.method == "stepped_sine")
        .flat_map(|c| c.points.iter().map(|p| p.f_hz))
        .filter(|f| *f >= lo && *f <= hi)
        .collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    if v.len() > MAX_LABELLED {
        v.clear();
    }
    let steps: &[f64] = if v.is_empty() {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0]
    };
    let mut d = 10f64.powf(lo.log10().floor());
    while d <= hi && v.len() < 64 {
        for k in steps {
            if d * k >= lo && d * k <= hi {
                v.push(d * k);
            }
        }
        d *= 10.0;
    }
    v.sort_by(f64::total_cmp);
    // points closer than 8 % in frequency would print over each other
    v.dedup_by(|a, b| *a / *b < 1.08);
    v
}

/// The frequency range drawn: the measured and modelled frequencies, 20 % beyond.
fn frequency_range(curves: &[Curve]) -> (f64, f64) {
    let f = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.f_hz))
        .filter(|f| *f > 0.0 && f.is_finite() && *f <= 1e15);
    let (lo, hi) = f.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if lo.is_finite() && hi > lo {
        (lo / 1.2, hi * 1.2)
    } else if lo.is_finite() {
        (lo / 2.0, lo * 2.0)
    } else {
        (0.1, 20.0)
    }
}

/// The Bode plot of `curves`.
pub fn bode<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    curves: &[Curve],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 20)).map_err(e)?;
    let (data, legend) = legend_split(&root);
    let h = data.dim_in_pixel().1;
    let (top, bottom) = data.split_vertically((h / 2) as i32);
    let (lo, hi) = frequency_range(curves);
    let keys = key_frequencies(curves, lo, hi);
    for (i, panel) in [top, bottom].iter().enumerate() {
        let pick = |p: &Point| {
            if i == 0 {
                20.0 * p.z_n_per_mm.log10()
            } else {
                p.phase_deg
            }
        };
        let y = range(
            curves
                .iter()
                .flat_map(|c| c.points.iter().filter(|p| p.trusted).map(pick)),
        );
        let x = (lo..hi).log_scale().with_key_points(keys.clone());
        let mut c = ChartBuilder::on(panel)
            .margin(8)
            .x_label_area_size(if i == 1 { 34 } else { 18 })
            .y_label_area_size(64)
            .build_cartesian_2d(x, y.clone())
            .map_err(e)?;
        let mut mesh = c.configure_mesh();
        mesh.x_label_formatter(&|f| hz_label(*f))
            .light_line_style(WHITE.mix(0.0))
            .y_desc(if i == 0 {
                "|Z_sf| (dB re 1 N/mm)"
            } else {
                "phase (°)"
            });
        if i == 1 {
            mesh.x_desc("frequency (Hz)");
        }
        mesh.draw().map_err(e)?;
        for (k, cv) in markers(curves) {
            let colour = mode_colour(&cv.mode);
            if cv.is_model() {
                let pts: Vec<(f64, f64)> = cv
                    .points
                    .iter()
                    .map(|p| (p.f_hz.clamp(lo, hi), clip(pick(p), &y)))
                    .collect();
                c.draw_series(DashedLineSeries::new(pts, 8, 4, colour.stroke_width(2)))
                    .map_err(e)?;
                continue;
            }
            for p in &cv.points {
                let at = (p.f_hz.clamp(lo, hi), clip(pick(p), &y));
                mark(c.plotting_area(), Shape::nth(k), at, colour, p.trusted)?;
            }
        }
    }
    legend_column(&legend, &legend_entries(curves))
}

/// Each curve with its marker's number: one per distinct method and amplitude.
fn markers(curves: &[Curve]) -> Vec<(usize, &Curve)> {
    let keys = marker_keys(curves);
    curves
        .iter()
        .map(|c| {
            let k = keys
                .iter()
                .position(|k| *k == c.marker_label())
                .unwrap_or(0);
            (k, c)
        })
        .collect()
}

fn marker_keys(curves: &[Curve]) -> Vec<String> {
    let mut keys: Vec<String> = Vec::new();
    for c in curves.iter().filter(|c| !c.is_model()) {
        if !keys.contains(&c.marker_label()) {
            keys.push(c.marker_label());
        }
    }
    keys
}

/// The legend: modes (colour), markers (method and amplitude), hollow points, the model and
/// the modes without one.
fn legend_entries(curves: &[Curve]) -> Vec<Entry> {
    let mut v: Vec<Entry> = Vec::new();
    for c in curves {
        if !v.iter().any(|x| x.label == c.mode) {
            v.push(Entry::new(
                c.mode.clone(),
                Swatch::Line(mode_colour(&c.mode)),
            ));
        }
    }
    for (k, label) in marker_keys(curves).into_iter().enumerate() {
        v.push(Entry::new(
            label,
            Swatch::Marker(Shape::nth(k), BLACK, true),
        ));
    }
    if curves.iter().any(|c| c.points.iter().any(|p| !p.trusted)) {
        v.push(Entry::new(
            "hollow: mostly noise, not in the range",
            Swatch::Marker(Shape::Circle, BLACK, false),
        ));
    }
    if curves.iter().any(Curve::is_model) {
        v.push(Entry::new(
            "model (linearised at rest)",
            Swatch::Dashed(BLACK),
        ));
    }
    for m in missing_models(curves) {
        v.push(Entry::new(m, Swatch::Note));
    }
    v
}
