//! The figures read at a glance (issue #23, point 4), checked in their SVG: the Bode plot
//! labels every measured frequency, gives each amplitude its own marker, draws noise hollow
//! and out of the axes' range and says a missing model; the time series shades the window,
//! has a legend per row and a zoom; every legend sits in the column beside the data; many
//! categories are written turned; a comparison frames its changed cells.

use plotters::prelude::*;

use super::bode::{self, Curve, Point};
use super::plots::{self, Bar, Entry, LEGEND_PX, SIZE, Side, Swatch};
use super::timeplot::{self, Samples, Series};

/// One `<text>` of an SVG: x, y and its words.
#[derive(Debug)]
struct SvgText {
    x: f64,
    y: f64,
    text: String,
    turned: bool,
}

fn attr(tag: &str, name: &str) -> Option<f64> {
    let tag = format!(" {tag}");
    let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    tag[at..].split('"').next()?.parse().ok()
}

fn texts(svg: &str) -> Vec<SvgText> {
    svg.split("<text ")
        .skip(1)
        .filter_map(|t| {
            let (tag, rest) = t.split_once('>')?;
            let text = rest.split("</text>").next()?.trim().to_string();
            Some(SvgText {
                x: attr(tag, "x")?,
                y: attr(tag, "y")?,
                text,
                turned: tag.contains("rotate(90"),
            })
        })
        .collect()
}

/// Every `<circle>`: centre x, y and whether it is filled.
fn circles(svg: &str) -> Vec<(f64, f64, bool)> {
    svg.split("<circle ")
        .skip(1)
        .filter_map(|t| {
            let tag = t.split("/>").next()?;
            Some((
                attr(tag, "cx")?,
                attr(tag, "cy")?,
                !tag.contains("fill=\"none\""),
            ))
        })
        .collect()
}

fn draw(
    f: impl Fn(&DrawingArea<SVGBackend, plotters::coord::Shift>) -> plots::PlotResult,
) -> String {
    plots::font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).unwrap();
        f(&root).unwrap();
        root.present().unwrap();
    }
    svg
}

/// Where the legend column starts (pixels from the left).
fn legend_x() -> f64 {
    f64::from(SIZE.0 - LEGEND_PX)
}

fn curve(mode: &str, method: &str, a: Option<f64>, pts: &[(f64, f64, f64, bool)]) -> Curve {
    Curve {
        mode: mode.into(),
        method: method.into(),
        amplitude_mm: a,
        points: pts
            .iter()
            .map(|&(f_hz, z_n_per_mm, phase_deg, trusted)| Point {
                f_hz,
                z_n_per_mm,
                phase_deg,
                trusted,
            })
            .collect(),
    }
}

/// A Table 2-like response: two amplitudes of `none`, its model, a noisy cross_ff and a
/// loaded gcf1 without a model; the frequencies include one between the decades (12.5 Hz).
fn response() -> Vec<Curve> {
    let f = [0.5, 1.0, 2.0, 12.5];
    let pts = |z: f64, trusted: bool| -> Vec<(f64, f64, f64, bool)> {
        f.iter()
            .map(|&f| (f, z * f, 90.0 + 10.0 * f, trusted))
            .collect()
    };
    vec![
        curve("none", "stepped_sine", Some(1.0), &pts(40.0, true)),
        curve("none", "stepped_sine", Some(4.0), &pts(42.0, true)),
        curve("none", "model", None, &pts(41.0, true)),
        // noise: 1e-4 N/mm is −80 dB; it must not stretch the axis
        curve("cross_ff", "stepped_sine", Some(1.0), &pts(1e-4, false)),
        curve("gcf1", "stepped_sine", Some(1.0), &pts(20.0, true)),
    ]
}

#[test]
fn the_bode_plot_labels_every_measured_frequency_and_keeps_its_legend_beside_the_data() {
    let svg = draw(|a| bode::bode(a, "Z_sf", &response()));
    let t = texts(&svg);
    // the frequency axis (the bottom panel's labels, below the middle of the figure)
    let axis: Vec<&str> = t
        .iter()
        .filter(|x| x.y > f64::from(SIZE.1) * 0.8 && x.x < legend_x())
        .map(|x| x.text.as_str())
        .collect();
    for label in ["0.5", "1", "2", "12.5", "10"] {
        assert!(axis.contains(&label), "{label} Hz not labelled: {axis:?}");
    }
    // the legend's words all sit in the column at the right, none over the data
    for word in [
        "none",
        "cross_ff",
        "gcf1",
        "stepped sine 1 mm",
        "stepped sine 4 mm",
    ] {
        let at: Vec<&SvgText> = t.iter().filter(|x| x.text == word).collect();
        assert!(!at.is_empty(), "{word} missing from the legend");
        assert!(at.iter().all(|x| x.x >= legend_x()), "{word} at {at:?}");
    }
    // the data's markers are left of the legend column
    let c = circles(&svg);
    assert!(c.iter().filter(|c| c.0 < legend_x()).count() >= 8, "{c:?}");
}

#[test]
fn the_bode_plot_gives_each_amplitude_a_marker_draws_noise_hollow_and_says_a_missing_model() {
    let svg = draw(|a| bode::bode(a, "Z_sf", &response()));
    // 1 mm: circles; 4 mm: triangles (polygons), so the two amplitudes are told apart
    let data_circles: Vec<_> = circles(&svg)
        .into_iter()
        .filter(|c| c.0 < legend_x())
        .collect();
    assert!(svg.matches("<polygon").count() >= 8, "triangles for 4 mm");
    // the noisy points are hollow: drawn, but not filled
    let hollow = data_circles.iter().filter(|c| !c.2).count();
    assert_eq!(
        hollow, 8,
        "cross_ff's 4 points in 2 panels: {data_circles:?}"
    );
    // and out of the range: no magnitude label reaches down to −80 dB
    let t = texts(&svg);
    let lowest = t
        .iter()
        .filter(|x| x.x < 80.0)
        .filter_map(|x| x.text.parse::<f64>().ok())
        .fold(f64::INFINITY, f64::min);
    assert!(lowest > -10.0, "the axis reaches {lowest}");
    // gcf1 is modelled but has no model line here: it is loaded, and the legend says so
    let words: String = t.iter().map(|x| x.text.clone() + " ").collect();
    assert!(words.contains("gcf1: no model (loaded"), "{words}");
    assert!(words.contains("cross_ff: no model (not a mode"), "{words}");
    assert!(!words.contains("none: no model"), "{words}");
    assert!(bode::trusted(Some(0.5), None) && !bode::trusted(Some(4e-5), None));
    // a hollow triangle is hollow too (plotters fills its own whatever the style)
    let mut cv = response();
    cv.push(curve(
        "cross_ff",
        "stepped_sine",
        Some(4.0),
        &[(1.0, 1e-4, 90.0, false)],
    ));
    let svg = draw(|a| bode::bode(a, "Z_sf", &cv));
    let cross = "#9467BD";
    let outlines = svg
        .split("<polyline ")
        .skip(1)
        .filter(|t| {
            t.split("/>")
                .next()
                .unwrap_or("")
                .contains(&format!("stroke=\"{cross}\""))
        })
        .count();
    assert!(
        outlines >= 2,
        "the 4 mm noise point as an outline in both panels"
    );
    // a chirp's many frequencies are not each labelled (they would print over each other)
    let mut broadband = response();
    let f: Vec<(f64, f64, f64, bool)> = (0..60)
        .map(|k| (0.5 * 1.05f64.powi(k), 30.0, 100.0, true))
        .collect();
    broadband.push(curve("none", "chirp", Some(1.0), &f));
    let svg = draw(|a| bode::bode(a, "Z_sf", &broadband));
    let labels = texts(&svg)
        .into_iter()
        .filter(|x| x.y > f64::from(SIZE.1) * 0.8 && x.x < legend_x())
        .filter(|x| x.text.parse::<f64>().is_ok())
        .count();
    assert!(labels <= 14, "{labels} frequency labels");
    assert_eq!(bode::hz_label(6.40656604), "6.41");
    assert_eq!(bode::hz_label(12.5), "12.5");
    assert_eq!(bode::hz_label(0.5), "0.5");
    assert_eq!(bode::hz_label(100.0), "100");
    assert!(!bode::trusted(None, Some(0.2)) && bode::trusted(None, None));
}

fn series(mode: &str, gain: f64) -> Series {
    let mut all = Samples::default();
    let mut zoom = Samples::default();
    for k in 0..4000 {
        let t = k as f64 * 2e-3;
        let x = (std::f64::consts::TAU * 2.0 * t).sin();
        // an adapting mode's gain follows its error's envelope
        let row = [
            t,
            0.0,
            gain * x,
            -gain * x,
            4.0 * x,
            0.25 + 1e-4 * gain * x * x,
            0.1,
        ];
        all.push(row);
        if (6.0..=7.0).contains(&t) {
            zoom.push(row);
        }
    }
    Series {
        mode: mode.into(),
        all,
        zoom,
        window_s: Some((2.0, 7.0)),
        cut: false,
    }
}

#[test]
fn the_time_series_shades_the_window_zooms_and_has_a_legend_per_row() {
    let runs = [series("none", 600.0), series("compound", 300.0)];
    let svg =
        draw(|a| timeplot::time_series(a, "sine", "zoom: the window's last 2 periods", &runs));
    let t = texts(&svg);
    // a legend per row, in the column beside the data: five rows, since compound adapts;
    // the adaptation's two rows show the adapting mode only
    for (mode, rows) in [("none", 3), ("compound", 5), ("evaluation window", 5)] {
        let at: Vec<&SvgText> = t.iter().filter(|x| x.text == mode).collect();
        assert_eq!(at.len(), rows, "{mode}: {at:?}");
        assert!(at.iter().all(|x| x.x >= legend_x()), "{mode}: {at:?}");
    }
    for label in ["Gcf3 Kp (V/V)", "Gcf2 K_ad (MPa)"] {
        assert_eq!(t.iter().filter(|x| x.text == label).count(), 1, "{label}");
    }
    // without an adapting mode there are three rows and no adaptation's
    let plain = [series("none", 600.0), series("gcf1", 300.0)];
    let t3 = texts(&draw(|a| timeplot::time_series(a, "sine", "zoom", &plain)));
    assert_eq!(t3.iter().filter(|x| x.text == "none").count(), 3);
    assert!(!t3.iter().any(|x| x.text == "Gcf3 Kp (V/V)"));
    assert_eq!(t.iter().filter(|x| x.text == "set-point").count(), 1);
    // the window is shaded: a filled rectangle of its colour in each of the 6 panels
    let shades = svg
        .matches("fill=\"#4682B4\" fill-opacity=\"0.15\"")
        .count()
        + svg.matches("fill=\"#4682B4\"").count();
    assert!(shades >= 6, "{shades} shaded spans");
    // the zoom's axis shows its own times (6 … 7 s), the whole log's reaches 8
    assert!(
        t.iter()
            .any(|x| x.text.starts_with("zoom: the window") && x.text.ends_with("last 2 periods"))
    );
    let times: Vec<f64> = t
        .iter()
        .filter(|x| x.y > f64::from(SIZE.1) * 0.9)
        .filter_map(|x| x.text.parse().ok())
        .collect();
    assert!(
        times.contains(&8.0) && times.iter().any(|t| *t > 6.0 && *t < 7.0),
        "{times:?}"
    );
}

fn bars(cells: usize) -> Vec<Bar> {
    (0..cells)
        .flat_map(|i| {
            [("gcf1", 50.0), ("compound", 70.0)].map(|(mode, v)| Bar {
                cell: format!("sine-{i}mm-0.5hz"),
                mode: mode.into(),
                side: Side::Only,
                measured_pct: Some(v + i as f64),
                paper_pct: Some(v),
                changed: false,
            })
        })
        .collect()
}

#[test]
fn bars_keep_their_legend_beside_the_last_group_and_turn_many_names() {
    let svg = draw(|a| plots::enhancement_bars(a, "mean", &bars(3), &[]));
    let t = texts(&svg);
    for word in ["gcf1", "compound"] {
        let at: Vec<&SvgText> = t.iter().filter(|x| x.text == word).collect();
        assert!(
            !at.is_empty() && at.iter().all(|x| x.x >= legend_x()),
            "{word}: {at:?}"
        );
    }
    assert!(
        t.iter()
            .filter(|x| x.text.starts_with("sine-"))
            .all(|x| !x.turned)
    );
    // 54 cells: every name written, turned, below the axis (none inside the plot)
    let svg = draw(|a| plots::enhancement_bars(a, "mean", &bars(54), &[]));
    let names: Vec<SvgText> = texts(&svg)
        .into_iter()
        .filter(|x| x.text.starts_with("sine-"))
        .collect();
    assert_eq!(names.len(), 54);
    assert!(names.iter().all(|x| x.turned), "turned");
    let lowest_bar_edge = f64::from(SIZE.1) - 120.0;
    assert!(names.iter().all(|x| x.y >= lowest_bar_edge), "{names:?}");
}

#[test]
fn a_comparison_frames_its_changed_cells() {
    let mut b = bars(2);
    b[0].changed = true;
    let extra = [Entry::new("changed", Swatch::Line(plots::CHANGED_COLOUR))];
    let svg = draw(|a| plots::enhancement_bars(a, "cmp", &b, &extra));
    // the framed bar: a black outline, which no mode's bar has
    let frames = |svg: &str| {
        svg.split("<rect ")
            .skip(1)
            .filter(|t| {
                let tag = t.split("/>").next().unwrap_or("");
                tag.contains("stroke=\"#000000\"") && tag.contains("fill=\"none\"")
            })
            .count()
    };
    assert_eq!(frames(&svg), 1, "one changed cell");
    let plain = draw(|a| plots::enhancement_bars(a, "cmp", &bars(2), &[]));
    assert_eq!(frames(&plain), 0);
}

/// Ten amplitudes: seven shapes, then the markers' numbers; no two keys share a marker (the
/// fifth once repeated the first).
#[test]
fn many_amplitudes_never_share_a_marker() {
    let distinct: Vec<plots::Shape> = (0..20).map(plots::Shape::nth).collect();
    for (i, a) in distinct.iter().enumerate() {
        assert!(!distinct[..i].contains(a), "{i}: {a:?} repeats");
    }
    let curves: Vec<Curve> = (1..=10)
        .map(|a| {
            let z = 40.0 + f64::from(a);
            curve(
                "none",
                "stepped_sine",
                Some(f64::from(a)),
                &[(1.0, z, 95.0, true), (2.0, z, 100.0, a != 9)],
            )
        })
        .collect();
    let svg = draw(|a| bode::bode(a, "Z_sf", &curves));
    let t = texts(&svg);
    let in_data = |s: &str| t.iter().filter(|x| x.text == s && x.x < legend_x()).count();
    let in_legend = |s: &str| {
        t.iter()
            .filter(|x| x.text == s && x.x >= legend_x())
            .count()
    };
    // 8, 9 and 10 mm are numbered markers: in the legend and at their points in both panels
    for n in ["8", "10"] {
        assert_eq!(in_legend(n), 1, "{n} in the legend");
        assert_eq!(in_data(n), 4, "{n}: two points in two panels");
    }
    // the 9 mm curve's weak point is its number in parentheses
    assert_eq!(in_data("9"), 2, "{svg}");
    assert_eq!(in_data("(9)"), 2);
    assert!(in_legend("stepped sine 10 mm") == 1);
}
