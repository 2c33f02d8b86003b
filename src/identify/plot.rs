//! The identification's figures: for a run, the recorded force and rod positions against
//! the twin's predictions, segment by segment (each segment restarts from the recorded state:
//! its first rows are where the drawn prediction begins), over the run's first seconds of
//! usable data.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use vcan_sim::PlantParams;

use super::record::{CHANNELS, Recording};
use super::shoot::{Segment, Shooting, predict, segments};
use crate::report::plots::{self, PlotResult, e, range};

const RECORDED: RGBColor = RGBColor(40, 40, 40);
const PREDICTED: RGBColor = RGBColor(214, 39, 40);

/// Seconds of the run drawn (from its first segment).
pub const DRAWN_S: f64 = 3.0;

/// The channels drawn: (index, label, scale to the axis' unit).
const DRAWN: [(usize, &str, f64); 3] = [
    (0, "force, N", 1.0),
    (1, "tested rod x_T, mm", 1e3),
    (2, "disturbance rod x_D, mm", 1e3),
];

/// One drawn run: the recorded rows and each segment's prediction, as (time, value) per
/// drawn channel.
struct Traces {
    recorded: Vec<Vec<(f64, f64)>>,
    predicted: Vec<Vec<Vec<(f64, f64)>>>,
    /// The force's prediction minus its recording, per segment.
    force_error: Vec<Vec<(f64, f64)>>,
}

fn traces(rec: &Recording, plant: &PlantParams, sh: &Shooting, segment_rows: usize) -> Traces {
    let per = (DRAWN_S / sh.period_s) as usize;
    let segs: Vec<Segment> = segments(std::slice::from_ref(rec), segment_rows);
    let first = segs.first().map_or(0, |s| s.start);
    let shown: Vec<&Segment> = segs.iter().filter(|s| s.start < first + per).collect();
    let last = shown.last().map_or(first, |s| s.start + s.len);
    let t = |k: usize| (k - first) as f64 * sh.period_s;
    let mut out = Traces {
        recorded: DRAWN
            .iter()
            .map(|&(c, _, scale)| {
                (first..=last)
                    .map(|k| (t(k), rec.y[k][c] * scale))
                    .collect()
            })
            .collect(),
        predicted: vec![Vec::new(); DRAWN.len()],
        force_error: Vec::new(),
    };
    for seg in shown {
        let mut buf = vec![0.0; seg.predictions()];
        predict(rec, seg, plant, sh, &mut buf);
        for (d, &(c, _, scale)) in DRAWN.iter().enumerate() {
            let line = seg
                .compared()
                .enumerate()
                .map(|(i, k)| (t(k), buf[i * CHANNELS + c] * scale))
                .filter(|p| p.1.is_finite())
                .collect();
            out.predicted[d].push(line);
        }
        let error = seg
            .compared()
            .enumerate()
            .map(|(i, k)| (t(k), buf[i * CHANNELS] - rec.y[k][0]))
            .filter(|p| p.1.is_finite())
            .collect();
        out.force_error.push(error);
    }
    out
}

/// Draws `<stem>.svg` and `<stem>.png` for run `rec` on the twin `plant`.
pub fn write(
    stem: &Path,
    rec: &Recording,
    plant: &PlantParams,
    sh: &Shooting,
    segment_rows: usize,
    title: &str,
) -> Result<(), String> {
    let tr = traces(rec, plant, sh, segment_rows);
    plots::both_sized(stem, (1000, 1000), &|a| draw(a, title, &tr), &|a| {
        draw(a, title, &tr)
    })
    .map(|_| ())
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str, tr: &Traces) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 18)).map_err(e)?;
    let rows = root.split_evenly((DRAWN.len() + 1, 1));
    error_panel(&rows[1], tr)?;
    for (d, &(_, label, _)) in DRAWN.iter().enumerate() {
        let area = &rows[if d == 0 { 0 } else { d + 1 }];
        let t = range(tr.recorded[d].iter().map(|p| p.0));
        let y = range(
            tr.recorded[d]
                .iter()
                .chain(tr.predicted[d].iter().flatten())
                .map(|p| p.1),
        );
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(70)
            .build_cartesian_2d(t, y)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("time from the first segment, s")
            .y_desc(label)
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(
                tr.recorded[d].iter().copied(),
                RECORDED.stroke_width(1),
            ))
            .map_err(e)?
            .label("recorded")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RECORDED));
        for (i, line) in tr.predicted[d].iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(
                    line.iter().copied(),
                    PREDICTED.stroke_width(1),
                ))
                .map_err(e)?;
            if i == 0 {
                s.label("twin, from each segment's recorded start")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], PREDICTED));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

/// The force's prediction minus its recording, segment by segment.
fn error_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, tr: &Traces) -> PlotResult {
    let t = range(tr.recorded[0].iter().map(|p| p.0));
    let y = range(tr.force_error.iter().flatten().map(|p| p.1));
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(70)
        .build_cartesian_2d(t, y)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("time from the first segment, s")
        .y_desc("force: twin - recorded, N")
        .draw()
        .map_err(e)?;
    for line in &tr.force_error {
        chart
            .draw_series(LineSeries::new(
                line.iter().copied(),
                PREDICTED.stroke_width(1),
            ))
            .map_err(e)?;
    }
    Ok(())
}
