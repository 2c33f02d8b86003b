//! The replay's figure: each valve's command as recorded and as computed now, and their
//! difference, over the run. Long runs are drawn from buckets of cycles: the commands from
//! each bucket's first cycle, the difference as the bucket's largest magnitude (so that a
//! one-cycle difference is never decimated away).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::compare::Comparison;
use crate::report::plots::{self, PlotResult, e, range};

/// Points per series at most (two per pixel column).
const MAX_POINTS: usize = 2000;
const RECORDED: RGBColor = RGBColor(40, 40, 40);
const REPLAYED: RGBColor = RGBColor(214, 39, 40);

/// One series: time, recorded, replayed, difference (per valve).
struct Drawn {
    t_s: Vec<f64>,
    recorded: [Vec<f64>; 2],
    replayed: [Vec<f64>; 2],
    diff: [Vec<f64>; 2],
}

fn decimate(c: &Comparison, period_s: f64) -> Drawn {
    let n = c.per_cycle.len();
    let step = n.div_ceil(MAX_POINTS).max(1);
    let mut d = Drawn {
        t_s: Vec::new(),
        recorded: Default::default(),
        replayed: Default::default(),
        diff: Default::default(),
    };
    for chunk in c.per_cycle.chunks(step) {
        let first = chunk[0];
        d.t_s.push(first.cycle as f64 * period_s);
        for v in 0..2 {
            d.recorded[v].push(first.recorded[v].map_or(f64::NAN, |x| x.spool_v));
            d.replayed[v].push(first.replayed[v].map_or(f64::NAN, |x| x.spool_v));
            let worst = chunk
                .iter()
                .filter_map(|c| c.du_v(v))
                .fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
            d.diff[v].push(worst);
        }
    }
    d
}

/// Draws `<stem>.svg` and `<stem>.png`.
pub fn write(stem: &Path, c: &Comparison, period_s: f64) -> Result<(), String> {
    let d = decimate(c, period_s);
    let title = if c.bit_identical {
        "replay: the commands computed now are the recorded ones, bit for bit".to_string()
    } else {
        format!(
            "replay: {} of {} cycles differ from the recording",
            c.cycles_recorded - c.cycles_identical,
            c.cycles_recorded
        )
    };
    plots::both_sized(stem, (1000, 900), &|a| draw(a, &title, &d), &|a| {
        draw(a, &title, &d)
    })
    .map(|_| ())
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str, d: &Drawn) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 20)).map_err(e)?;
    let rows = root.split_evenly((4, 1));
    let names = ["tested", "disturbance"];
    for v in 0..2 {
        let label = format!("{}: command, V", names[v]);
        let series = [
            (&d.recorded[v], RECORDED, "recorded"),
            (&d.replayed[v], REPLAYED, "replayed"),
        ];
        panel(&rows[2 * v], &d.t_s, &label, &series)?;
        let label = format!("{}: difference, V", names[v]);
        panel(
            &rows[2 * v + 1],
            &d.t_s,
            &label,
            &[(&d.diff[v], REPLAYED, "difference")],
        )?;
    }
    Ok(())
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    t_s: &[f64],
    label: &str,
    series: &[(&Vec<f64>, RGBColor, &str)],
) -> PlotResult {
    let t = range(t_s.iter().copied());
    let mut y = range(series.iter().flat_map(|s| s.0.iter().copied()));
    // flat (no difference): a millivolt each way, well below one increment of the set-point
    if y.end - y.start < 1e-5 {
        y = (y.start - 1e-3)..(y.end + 1e-3);
    }
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(70)
        .build_cartesian_2d(t, y.clone())
        .map_err(e)?;
    let span = y.end - y.start;
    let decimals = (-span.log10()).ceil().clamp(0.0, 6.0) as usize + 1;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_desc(label)
        .y_label_formatter(&|v| format!("{:.*}", decimals, v + 0.0))
        .draw()
        .map_err(e)?;
    for (values, colour, name) in series {
        let points = t_s
            .iter()
            .zip(values.iter())
            .filter(|(_, v)| v.is_finite())
            .map(|(t, v)| (*t, *v));
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(1)))
            .map_err(e)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], *colour));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)?;
    Ok(())
}
