//! The screen as a pure function of `TuiState`.

use ratatui::Frame;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Clear, Dataset, GraphType, Paragraph, Row, Table,
};

use super::state::TuiState;
use crate::rt::control::Mode;
use crate::rt::cycle::Outcome;
use crate::rt::record::Phase;

/// The key list: key, footer word, meaning (the footer and `?`).
/// What a hold leads to, under the keys in the help box.
const HOLD_NOTE: &str = "A hold past timeouts.max_hold_s ends the run (invalid, never the campaign); the campaign then waits: space continues, n skips the next run, q quits.";

pub const KEYS: &[(&str, &str, &str)] = &[
    (
        "space",
        "start/hold",
        "start / hold (freeze the disturbance, keep the force loop)",
    ),
    ("n", "skip", "skip to the next run (safe stop of this one)"),
    (
        "e",
        "e-stop",
        "E-STOP: valves to fail-safe at once, NMT stop",
    ),
    (
        "q",
        "quit",
        "quit (safe stop first; asks while a run is live)",
    ),
    ("+/-", "window", "widen / narrow the chart window"),
    (
        "c",
        "charts",
        "charts instead of the ratio table (small terminals)",
    ),
    ("?", "help", "this help (Esc or ? closes it)"),
];

/// Draws the whole screen.
pub fn draw(f: &mut Frame, s: &TuiState) {
    let area = f.area();
    let banner = banner(s);
    // a long message (an abort's reason, the question after a held run) wraps onto up to
    // three lines instead of being cut at the screen's edge
    let banner_rows = (banner.width() as u16)
        .div_ceil(area.width.max(1))
        .clamp(1, 3);
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(1),
            Constraint::Length(banner_rows),
            Constraint::Min(6),
            Constraint::Length(panel_rows(s, area)),
            Constraint::Length(1),
        ])
        .split(area);
    f.render_widget(Paragraph::new(header(s, area.width)), rows[0]);
    f.render_widget(
        Paragraph::new(banner).wrap(ratatui::widgets::Wrap { trim: true }),
        rows[1],
    );
    let body = rows[2];
    if area.width >= 120 {
        let cols = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
            .split(body);
        charts(f, s, cols[0]);
        ratios(f, s, cols[1]);
    } else if area.height >= 40 {
        let parts = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
            .split(body);
        charts(f, s, parts[0]);
        ratios(f, s, parts[1]);
    } else if s.charts_on_small {
        charts(f, s, body);
    } else {
        ratios(f, s, body);
    }
    panels(f, s, rows[3]);
    let help: Vec<Span> = keys_now(s)
        .iter()
        .flat_map(|(k, word)| {
            [
                Span::styled(
                    format!(" {k} "),
                    Style::new().add_modifier(Modifier::REVERSED),
                ),
                Span::raw(format!(" {word} ")),
            ]
        })
        .collect();
    f.render_widget(Paragraph::new(Line::from(help)), rows[4]);
    if s.show_help {
        help_overlay(f, area, s.replay.is_some());
    }
}

/// Rows of the bottom panels: 11 (every limit detector on its own line) from 30 rows up, 10
/// below, or none when a short screen shows the charts (`c`), so that the charts get the rows.
fn panel_rows(s: &TuiState, area: Rect) -> u16 {
    let small = area.width < 120 && area.height < 40;
    if small && s.charts_on_small && area.height < 30 {
        0
    } else if area.height >= 30 {
        11
    } else {
        10
    }
}

/// The lines that fit in `rows`: all of them if they fit, else those marked outside their
/// bound (`!`) first, the rest in their order, the last row saying how many are not shown.
/// A tripping limit is never the one cut off a short screen.
pub(crate) fn fit_limit_lines(lines: Vec<String>, rows: usize) -> Vec<String> {
    if lines.len() <= rows || rows == 0 {
        return lines;
    }
    let keep = rows - 1;
    let out: Vec<usize> = (0..lines.len())
        .filter(|&k| lines[k].contains('!'))
        .collect();
    let mut kept: Vec<usize> = out.iter().copied().take(keep).collect();
    for k in 0..lines.len() {
        if kept.len() == keep {
            break;
        }
        if !kept.contains(&k) {
            kept.push(k);
        }
    }
    kept.sort_unstable();
    let hidden = lines.len() - kept.len();
    let mut v: Vec<String> = kept.into_iter().map(|k| lines[k].clone()).collect();
    v.push(format!("+{hidden} more"));
    v
}

/// The keys that act now, with their word for the footer: before the start, while a run
/// is live, while the campaign waits after a held run, and after its end.
pub fn keys_now(s: &TuiState) -> Vec<(&'static str, &'static str)> {
    if let Some(r) = &s.replay
        && s.done.is_none()
    {
        let space = if r.paused { "play" } else { "pause" };
        return vec![
            ("space", space),
            ("n", "next run"),
            ("q", "quit"),
            ("+/-", "window"),
            ("c", "charts"),
            ("?", "help"),
        ];
    }
    if s.waiting.is_some() {
        return vec![
            ("space", "continue"),
            ("n", "skip next"),
            ("q", "quit"),
            ("e", "e-stop"),
            ("?", "help"),
        ];
    }
    if !s.started {
        return vec![("space", "start"), ("q", "quit"), ("?", "help")];
    }
    if s.done.is_some() {
        return vec![
            ("q", "quit"),
            ("+/-", "window"),
            ("c", "charts"),
            ("?", "help"),
        ];
    }
    // live: space holds (it started the campaign already)
    KEYS.iter()
        .map(|(k, w, _)| (*k, if *k == "space" { "hold" } else { *w }))
        .collect()
}

fn header(s: &TuiState, width: u16) -> Line<'static> {
    let clock = match (&s.replay, s.status) {
        (Some(r), _) => format!(
            "replay ×{}{}",
            r.speed,
            if r.paused { " (paused)" } else { "" }
        ),
        (None, Some(st)) if st.lockstep => "lock-step".into(),
        (None, Some(_)) => "real-time".into(),
        (None, None) => String::new(),
    };
    let current = s
        .current
        .as_ref()
        .and_then(|c| Some((c, s.queued(c.index)?)));
    let run = match current {
        Some((c, q)) => {
            let t = c.last.map_or(0.0, |r| r.time_s);
            format!(
                "run {}/{} {} [{}] {:.1}/{:.1} s",
                c.index,
                s.queue.len(),
                q.label,
                q.mode.name(),
                t,
                c.expected_s + 0.1
            )
        }
        None if s.done.is_some() => s.end_state().map_or("", |e| e.words()).into(),
        None if s.started => "starting".into(),
        None => format!("{} runs ready", s.queue.len()),
    };
    fit_header(&s.profile, &run, &clock, &progress_text(s), width)
}

/// The header in `width` columns: what is least needed goes first (the badge, then the
/// profile's name, then the clock), so that the run and the ETA always show (80×24 once lost
/// the ETA).
fn fit_header(profile: &str, run: &str, clock: &str, progress: &str, width: u16) -> Line<'static> {
    const BADGE: &str = " hivc-bench ";
    let (mut badge, mut profile, mut clock) = (true, profile, clock);
    let text = |profile: &str, clock: &str| {
        let mut t = String::new();
        for part in [profile, run, clock] {
            if !part.is_empty() {
                t += &format!(" {part} ");
            }
        }
        t + progress
    };
    let fits = |badge: bool, p: &str, c: &str| {
        let w = if badge { BADGE.chars().count() } else { 0 } + text(p, c).chars().count();
        w <= width as usize
    };
    if !fits(badge, profile, clock) {
        badge = false;
    }
    if !fits(badge, profile, clock) {
        profile = "";
    }
    if !fits(badge, profile, clock) {
        clock = "";
    }
    let mut spans = Vec::new();
    if badge {
        spans.push(Span::styled(
            BADGE,
            Style::new().fg(Color::Black).bg(Color::Cyan),
        ));
    }
    spans.push(Span::raw(text(profile, clock)));
    Line::from(spans)
}

/// "  bench 12.0/60.0 s  ETA 0:48" once the campaign runs.
fn progress_text(s: &TuiState) -> String {
    if !s.started {
        return String::new();
    }
    let p = s.progress();
    if s.done.is_some() {
        // no ETA once nothing is left to run
        return format!("  bench {:.0}/{:.0} s", p.bench_done_s, p.bench_total_s);
    }
    let eta = p.eta_s.map_or("-".into(), |e| {
        let e = e.round() as u64;
        format!("{}:{:02}", e / 60, e % 60)
    });
    format!(
        "  bench {:.0}/{:.0} s  ETA {eta}",
        p.bench_done_s, p.bench_total_s
    )
}

/// The end's banner: how the campaign ended (a replay: as its manifest says), and where
/// its outputs are.
fn done_banner(s: &TuiState) -> Option<Line<'static>> {
    let (ok, reason, out) = s.done.as_ref()?;
    let why = reason.as_ref().map(|r| r.to_string()).unwrap_or_default();
    let text = match (&s.replay, s.end_state()) {
        (Some(r), _) if r.outcome == "running" => format!(
            " REPLAY ended: the campaign did not end (its manifest still says running: killed, or still running). Folder: {} ",
            r.dir
        ),
        (Some(r), _) => format!(
            " REPLAY ended: the campaign {}{}.{} Folder: {} ",
            r.outcome,
            r.reason_text
                .as_ref()
                .map_or(String::new(), |t| format!(": {t}")),
            if r.unplayable.is_empty() {
                String::new()
            } else {
                format!(
                    " Not played ({}): {}.",
                    r.unplayable.len(),
                    r.unplayable
                        .iter()
                        .map(|(i, why)| format!("run {i}: {why}"))
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            },
            r.dir
        ),
        (None, Some(crate::tui::state::EndState::Completed) | None) if *ok => {
            let skipped = s
                .queue
                .iter()
                .filter(|q| q.outcome == Some(Outcome::Skipped))
                .count();
            if skipped == 0 {
                format!(" DONE: every run completed. Outputs: {out} ")
            } else {
                format!(
                    " DONE: {} of {} runs completed, {skipped} skipped by the operator (invalid). Outputs: {out} ",
                    s.queue.len() - skipped,
                    s.queue.len()
                )
            }
        }
        (None, Some(crate::tui::state::EndState::Quit)) => {
            format!(" QUIT by the operator: {why}. Outputs: {out} ")
        }
        _ => format!(" ABORTED: {why} Outputs: {out} "),
    };
    Some(Line::from(Span::styled(
        text,
        Style::new()
            .fg(Color::Black)
            .bg(if *ok { Color::Green } else { Color::Yellow }),
    )))
}

fn banner(s: &TuiState) -> Line<'static> {
    if s.estop {
        return Line::from(Span::styled(
            " E-STOP: valves fail-safe, NMT stop. Reason in the manifest. ",
            Style::new()
                .fg(Color::White)
                .bg(Color::Red)
                .add_modifier(Modifier::BOLD),
        ));
    }
    if s.confirm_quit {
        return Line::from(Span::styled(
            " A run is live: safe stop and quit? y / n ",
            Style::new().fg(Color::Black).bg(Color::Yellow),
        ));
    }
    if let Some(l) = done_banner(s) {
        return l;
    }
    if let Some(w) = &s.waiting {
        return Line::from(Span::styled(
            format!(
                " HELD: run {} ({}) ended after {:.1} s of hold by the operator (timeouts.max_hold_s), invalid. space: continue with run {} ({}) · n: skip it · q: quit ",
                w.held_index, w.held_name, w.held_s, w.next_index, w.next_name
            ),
            Style::new().fg(Color::Black).bg(Color::Yellow),
        ));
    }
    if !s.started {
        return Line::from(Span::styled(
            " Press space to start the campaign. ",
            Style::new().add_modifier(Modifier::BOLD),
        ));
    }
    let held = s.status.is_some_and(|st| st.holding);
    // a replay has no status: the phase is the record's
    let recorded = s.current.as_ref().and_then(|c| c.last).map(|r| r.phase);
    let phase = s
        .status
        .map(|st| st.phase)
        .or(recorded)
        .unwrap_or(Phase::Startup);
    let mut spans = vec![Span::styled(
        format!(" {phase:?} "),
        Style::new().add_modifier(Modifier::REVERSED),
    )];
    if held {
        spans.push(Span::styled(
            format!(
                " HOLD {:.1} of {:.0} s: then the run ends (invalid) and the campaign waits ",
                s.held_s, s.max_hold_s
            ),
            Style::new().fg(Color::Black).bg(Color::Yellow),
        ));
    }
    if let Some(c) = &s.current {
        // nothing measured before the window: "|e| 0.0" read as a perfect run
        spans.push(Span::raw(if c.running.samples == 0 {
            " |e| from the window on".to_string()
        } else {
            format!(
                " running |e| mean {:.1} N peak {:.1} N",
                c.running.mean_abs_error_n, c.running.peak_abs_error_n
            )
        }));
        if let Some((m, p)) = s.running_ratio() {
            spans.push(Span::raw(format!("  vs none {m:.1} % / {p:.1} %")));
        }
    }
    Line::from(spans)
}

/// A mode's name for a column `width` wide: whole when it fits, else its short form
/// (`own_motion_ff` → `own_ff`), never cut mid-word.
pub(super) fn mode_label(m: Mode, width: usize) -> String {
    let name = m.name();
    if name.len() <= width {
        return name.to_string();
    }
    match m {
        Mode::Gcf2Gcf3 => "gcf2+3",
        Mode::Compound => "compnd",
        Mode::CrossFf => "cross",
        Mode::OwnMotionFf => "own_ff",
        _ => name,
    }
    .to_string()
}

fn pct(v: f64, wide: bool) -> String {
    crate::output::decimal::fixed(v, if wide { 1 } else { 0 })
}

fn ratios(f: &mut Frame, s: &TuiState, area: Rect) {
    let wide = area.width >= 100;
    let modes: Vec<Mode> = s
        .modes
        .iter()
        .copied()
        .filter(|m| *m != Mode::None)
        .collect();
    let cond_w0 = s
        .conditions
        .iter()
        .map(|c| c.1.len())
        .max()
        .unwrap_or(9)
        .clamp(9, 20);
    let tight = (area.width as usize).saturating_sub(cond_w0 + 3) / modes.len().max(1) < 14;
    let mut header = vec!["condition".to_string()];
    let column = (area.width as usize).saturating_sub(cond_w0 + 3) / modes.len().max(1);
    header.extend(
        modes
            .iter()
            .map(|m| mode_label(*m, column.saturating_sub(1))),
    );
    let (first, shown) = ratio_rows(s, area.height.saturating_sub(3) as usize);
    let rows: Vec<Row> = s.conditions[first..first + shown]
        .iter()
        .map(|(cond, label)| {
            let mut cells = vec![fit_label(label, cond_w0)];
            for &m in &modes {
                let ours = s
                    .ratio(cond, m)
                    .map(|(a, b)| format!("{}/{}", pct(a, wide), pct(b, wide)));
                let paper = s.paper(cond, m).map(|p| {
                    let show = |v: Option<f64>| v.map_or("-".into(), |v| pct(v, wide));
                    // narrow columns: `ours|paper`; otherwise `ours (paper)`
                    if tight {
                        format!("|{}/{}", show(p.mean_pct), show(p.peak_pct))
                    } else {
                        format!(" ({}/{})", show(p.mean_pct), show(p.peak_pct))
                    }
                });
                cells.push(format!(
                    "{}{}",
                    ours.unwrap_or_else(|| "·".into()),
                    paper.unwrap_or_default()
                ));
            }
            Row::new(cells)
        })
        .collect();
    let cond_w = s
        .conditions
        .iter()
        .map(|c| c.1.len())
        .max()
        .unwrap_or(9)
        .clamp(9, 20) as u16;
    let mut widths = vec![Constraint::Length(cond_w)];
    widths.extend(modes.iter().map(|_| Constraint::Fill(1)));
    let t = Table::new(rows, widths)
        .header(Row::new(header).style(Style::new().add_modifier(Modifier::BOLD)))
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(if shown < s.conditions.len() {
                    format!(
                        " enhancement % mean/peak (paper), conditions {}–{} of {} ",
                        first + 1,
                        first + shown,
                        s.conditions.len()
                    )
                } else {
                    " enhancement % mean/peak (paper) ".to_string()
                }),
        );
    f.render_widget(t, area);
}

/// Which conditions the ratio table shows in `room` rows: all when they fit, else a run of
/// them around the running (or next) run's condition, so that what is measured now is on
/// the screen (the title says which rows).
fn ratio_rows(s: &TuiState, room: usize) -> (usize, usize) {
    let n = s.conditions.len();
    if n <= room {
        return (0, n);
    }
    let now = s
        .current
        .as_ref()
        .and_then(|c| s.queued(c.index))
        .or_else(|| s.queue.iter().find(|q| q.outcome.is_none()))
        .and_then(|q| s.conditions.iter().position(|c| c.0 == q.condition))
        .unwrap_or(n - 1);
    let first = now.saturating_sub(room / 2).min(n - room);
    (first, room)
}

/// A condition's label in `w` characters: when longer, its start and its end with `…`
/// between, so that labels that differ only at the end (plant factors: `…k_n_per_mx2`,
/// `…k_n_per_mx0.5`) still read apart.
pub(super) fn fit_label(label: &str, w: usize) -> String {
    let n = label.chars().count();
    if n <= w || w < 5 {
        return label.to_string();
    }
    let head = (w - 1) * 2 / 5;
    let tail = w - 1 - head;
    let start: String = label.chars().take(head).collect();
    let end: String = label.chars().skip(n - tail).collect();
    format!("{start}…{end}")
}

fn series(s: &TuiState, pick: impl Fn(&crate::rt::record::CycleRecord) -> f64) -> Vec<(f64, f64)> {
    let end = s.history.back().map_or(0.0, |r| r.time_s);
    s.history
        .iter()
        .filter(|r| r.time_s >= end - s.window_s)
        .map(|r| (r.time_s, pick(r)))
        .collect()
}

/// One line of a chart: legend, colour, points.
type Series = (&'static str, Color, Vec<(f64, f64)>);

fn chart(f: &mut Frame, area: Rect, title: &str, sets: Vec<Series>, x: [f64; 2]) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, _, d) in &sets {
        for &(_, y) in d {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.1).max(1e-9);
    let datasets: Vec<Dataset> = sets
        .iter()
        .map(|(name, color, d)| {
            Dataset::default()
                .name(*name)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(*color))
                .data(d)
        })
        .collect();
    let c = Chart::new(datasets)
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(format!(" {title} ")),
        )
        .x_axis(
            Axis::default()
                .bounds(x)
                .labels([format!("{:.1} s", x[0].max(0.0)), format!("{:.1} s", x[1])]),
        )
        .legend_position(Some(ratatui::widgets::LegendPosition::TopLeft))
        .hidden_legend_constraints((Constraint::Min(0), Constraint::Min(0)))
        .y_axis(
            Axis::default()
                .bounds([lo - pad, hi + pad])
                .labels([format!("{:.3}", lo), format!("{:.3}", hi)]),
        );
    f.render_widget(c, area);
}

fn charts(f: &mut Frame, s: &TuiState, area: Rect) {
    let end = s.history.back().map_or(0.0, |r| r.time_s);
    let x = [end - s.window_s, end.max(end - s.window_s + 1e-3)];
    // a short area shows the force and its error only, each tall enough to read (four
    // charts of three rows each were one row of dots at 80×24)
    let n = if area.height >= 24 { 4 } else { 2 };
    let parts = Layout::default()
        .direction(Direction::Vertical)
        .constraints(vec![Constraint::Ratio(1, n); n as usize])
        .split(area);
    chart(
        f,
        parts[0],
        &format!("force N ({:.0} s)", s.window_s),
        vec![
            ("set-point", Color::Yellow, series(s, |r| r.force_ref_n)),
            ("measured", Color::Cyan, series(s, |r| r.force_n)),
        ],
        x,
    );
    chart(
        f,
        parts[1],
        "force error N",
        vec![("error", Color::Red, series(s, |r| r.force_error_n))],
        x,
    );
    if n < 4 {
        return;
    }
    chart(
        f,
        parts[2],
        "disturbance x_D mm",
        vec![
            ("set-point", Color::Yellow, series(s, |r| r.x_d_ref_m * 1e3)),
            ("measured", Color::Cyan, series(s, |r| r.x_d_m * 1e3)),
        ],
        x,
    );
    chart(
        f,
        parts[3],
        "valve commands V",
        vec![
            ("tested", Color::Green, series(s, |r| r.u_t_v)),
            ("disturbance", Color::Magenta, series(s, |r| r.u_d_v)),
        ],
        x,
    );
}

fn panels(f: &mut Frame, s: &TuiState, area: Rect) {
    let box_ = |t: &str| {
        Block::default()
            .borders(Borders::ALL)
            .title(format!(" {t} "))
    };
    let text = |v: Option<Vec<String>>| v.unwrap_or_else(|| vec!["-".into()]).join("\n");
    // narrow screens: loop and bus share a panel, so that names and values stay whole
    let (cols, first) = if area.width >= 120 {
        let c = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Ratio(1, 5); 5])
            .split(area);
        f.render_widget(
            Paragraph::new(text(loop_lines(s))).block(box_("loop")),
            c[0],
        );
        f.render_widget(Paragraph::new(text(bus_lines(s))).block(box_("bus")), c[1]);
        (c, 2)
    } else {
        let c = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([
                Constraint::Length(17),
                Constraint::Length(22),
                Constraint::Length(17),
                Constraint::Min(10),
            ])
            .split(area);
        let both = loop_lines(s).map(|mut l| {
            l.truncate(2);
            l.extend(bus_lines(s).unwrap_or_default());
            l
        });
        f.render_widget(Paragraph::new(text(both)).block(box_("loop / bus")), c[0]);
        (c, 1)
    };
    f.render_widget(
        Paragraph::new(text(device_lines(s))).block(box_("devices")),
        cols[first],
    );
    let limit_rows = cols[first + 1].height.saturating_sub(2) as usize;
    let limits = limit_lines(s).map(|l| fit_limit_lines(l, limit_rows));
    f.render_widget(
        Paragraph::new(text(limits)).block(box_("limits")),
        cols[first + 1],
    );
    let width = cols[first + 2].width.saturating_sub(2) as usize;
    f.render_widget(
        Paragraph::new(queue_lines(s, width)).block(box_("runs")),
        cols[first + 2],
    );
}

fn loop_lines(s: &TuiState) -> Option<Vec<String>> {
    let st = s.status?;
    Some(vec![
        format!(
            "{:.0}Hz {}",
            st.rate_hz,
            if st.lockstep { "lockstep" } else { "realtime" }
        ),
        format!("late p99 {}us", si(st.lateness.p99_us)),
        format!(
            "p50 {:.0} max {}",
            st.lateness.p50_us,
            si(st.lateness.max_us)
        ),
        format!("compute p99 {:.1}us", st.compute.p99_us),
        format!("overruns {}", st.overruns),
    ])
}

fn bus_lines(s: &TuiState) -> Option<Vec<String>> {
    let st = s.status?;
    let mut v: Vec<String> = (0..st.buses as usize)
        .map(|b| format!("b{b} {}f/s {:.0}%", si(s.bus_fps[b]), s.bus_load_pct[b]))
        .collect();
    for b in 0..st.buses as usize {
        if st.bus_state[b] != drivers::BusState::ErrorActive {
            v.push(format!("b{b} {}", bus_state_word(st.bus_state[b])));
        }
    }
    let err: u64 = st.bus.iter().map(|b| b.error_frames).sum();
    v.push(format!("err {err} rej {}", st.rejected.total()));
    v.push(format!(
        "stale {} unk {}",
        st.rejected.get(drivers::router::RejectReason::StaleSync),
        st.rejected.get(drivers::router::RejectReason::UnknownId)
    ));
    Some(v)
}

fn device_lines(s: &TuiState) -> Option<Vec<String>> {
    let st = s.status?;
    // after an e-stop or the campaign's end the controller has sent NMT stop to every node
    let stopped = s.estop || s.done.is_some();
    let mut v = Vec::new();
    for (i, d) in drivers::nodes::Device::ALL.iter().enumerate() {
        let state = match i {
            _ if stopped => "stopped".to_string(),
            0 | 1 => st.valve_state[i].map_or("?".into(), |v| format!("{v:?}").to_lowercase()),
            _ => st.nmt[i].map_or("?".into(), |n| nmt_word(n).into()),
        };
        let age = match st.heartbeat_age_cycles[i] {
            u64::MAX => "-".into(),
            a => format!("{:.1}s", a as f64 / st.rate_hz),
        };
        v.push(format!("{:<7}{:<9}{age}", short(*d), state));
    }
    if let Some(l) = st.limit_tripped {
        v.push(format!("LIMIT {}", l.name()));
    }
    Some(v)
}

/// A controller state that is not error-active, in one word.
fn bus_state_word(b: drivers::BusState) -> &'static str {
    match b {
        drivers::BusState::ErrorActive => "active",
        drivers::BusState::ErrorWarning => "WARNING",
        drivers::BusState::ErrorPassive => "passive",
        drivers::BusState::BusOff => "BUS-OFF",
    }
}

/// An NMT state in one short word.
fn nmt_word(n: drivers::canopen::NmtState) -> &'static str {
    use drivers::canopen::NmtState::*;
    match n {
        BootUp => "boot-up",
        Stopped => "stopped",
        Operational => "oper",
        PreOperational => "pre-op",
    }
}

/// A value with an SI prefix and at most two decimals, trailing zeros dropped: 0.02, 14,
/// 8k, 10.5M.
fn si(v: f64) -> String {
    let a = v.abs();
    let (x, p) = if a >= 1e6 {
        (v / 1e6, "M")
    } else if a >= 1e3 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let digits = if x.abs() >= 100.0 {
        0
    } else if x.abs() >= 10.0 {
        1
    } else {
        2
    };
    let t = format!("{x:.digits$}");
    let t = if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        t
    };
    format!("{t}{p}")
}

/// Each limit detector's value now against its bound (`<` marks a lower bound), from the
/// last cycle record; `!` where it is outside.
fn limit_lines(s: &TuiState) -> Option<Vec<String>> {
    use bench_config::{Direction as Bound, LimitId};
    let r = s.history.back()?;
    let prev = s.history.iter().rev().nth(1);
    let rate = prev.map_or(0.0, |p| {
        let dt = r.time_s - p.time_s;
        if dt > 0.0 {
            (r.force_n - p.force_n) / dt
        } else {
            0.0
        }
    });
    let plain = |id: LimitId| match id {
        LimitId::ForceAbsN => r.force_n.abs(),
        LimitId::ForceErrorAbsN => r.force_error_n.abs(),
        LimitId::PositionTAbsM => r.x_t_m.abs() * 1e3,
        LimitId::PositionDAbsM => r.x_d_m.abs() * 1e3,
        LimitId::ChamberPressureMaxPa => [r.p_a_t_pa, r.p_b_t_pa, r.p_a_d_pa, r.p_b_d_pa]
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max),
        LimitId::SupplyPressureMinPa => r.p_s_pa,
        LimitId::ValveCommandAbsV => r.u_t_v.abs().max(r.u_d_v.abs()),
        LimitId::ForceRateAbsNS => rate.abs(),
        LimitId::OscillationRmsN => 0.0,
    };
    let running = s.current.as_ref().map(|c| c.running);
    let value = |id: LimitId| match id {
        LimitId::OscillationRmsN => running.and_then(|m| m.oscillation_rms_n),
        _ => Some(plain(id)),
    };
    let label = |id: LimitId| match id {
        LimitId::ForceAbsN => "F",
        LimitId::ForceErrorAbsN => "e",
        LimitId::PositionTAbsM => "xTmm",
        LimitId::PositionDAbsM => "xDmm",
        LimitId::ChamberPressureMaxPa => "pCh",
        LimitId::SupplyPressureMinPa => "pS",
        LimitId::ValveCommandAbsV => "u V",
        LimitId::ForceRateAbsNS => "Fdot",
        LimitId::OscillationRmsN => "osc",
    };
    Some(
        LimitId::ALL
            .iter()
            .map(|&id| {
                let d = s.limits.get(id);
                let scale = if label(id).ends_with("mm") { 1e3 } else { 1.0 };
                let v = value(id);
                let lower = id.direction() == Bound::Lower;
                let out = v.is_some_and(|v| d.violated(id.direction(), v / scale));
                format!(
                    "{:<5}{}{}/{}{}",
                    label(id),
                    if out { "!" } else { "" },
                    v.map_or("-".to_string(), si),
                    if lower { "<" } else { "" },
                    si(d.bound * scale)
                )
            })
            .collect(),
    )
}

/// The run queue around the run in progress: ▶ live, ✓ valid, ~ completed but not valid
/// (held), » skipped, ✗ aborted.
fn queue_lines(s: &TuiState, width: usize) -> Vec<Line<'static>> {
    let cur = s
        .current
        .as_ref()
        .and_then(|c| s.queue.iter().position(|q| q.index == c.index));
    let first = cur
        .unwrap_or(
            s.queue
                .iter()
                .position(|q| q.outcome.is_none())
                .unwrap_or(0),
        )
        .saturating_sub(1);
    s.queue
        .iter()
        .enumerate()
        .skip(first)
        .take(6)
        .map(|(i, q)| {
            let unplayed = s
                .replay
                .as_ref()
                .is_some_and(|r| r.unplayable.iter().any(|(k, _)| *k == q.index));
            let mark = match (q.outcome, cur == Some(i)) {
                (_, true) => "▶",
                // a replayed run whose log could not be played is not shown as done
                (Some(_), _) if unplayed => "?",
                (Some(Outcome::Completed), _) if q.valid => "✓",
                (Some(Outcome::Completed), _) => "~",
                (Some(Outcome::Skipped), _) => "»",
                (Some(Outcome::Aborted), _) => "✗",
                _ => " ",
            };
            Line::from(format!(
                "{mark}{:>3} {}",
                q.index,
                fit_name(&q.name, width.saturating_sub(5))
            ))
        })
        .collect()
}

/// A run name in `w` characters: when it is longer its end (the mode) is kept, so that the
/// runs of one condition still read apart: `sine-2…compound`.
fn fit_name(name: &str, w: usize) -> String {
    if name.chars().count() <= w || w < 4 {
        return name.to_string();
    }
    // first drop the words without a number (`sine`, `step`), keeping the mode at the end
    let parts: Vec<&str> = name.split('-').collect();
    let (mode, cond) = parts.split_last().unwrap_or((&name, &[]));
    let numbered: Vec<&str> = cond
        .iter()
        .copied()
        .filter(|p| p.chars().any(|c| c.is_ascii_digit()))
        .chain(std::iter::once(*mode))
        .collect();
    let short = numbered.join("-");
    if short.chars().count() <= w {
        return short;
    }
    let m = mode.chars().count();
    if m + 2 > w {
        return short.chars().take(w - 1).collect::<String>() + "…";
    }
    let head: String = short.chars().take(w - m - 1).collect();
    format!("{head}…{mode}")
}

fn short(d: drivers::nodes::Device) -> &'static str {
    use drivers::nodes::Device::*;
    match d {
        ValveT => "valvT",
        ValveD => "valvD",
        Force => "force",
        PositionT => "posT",
        PositionD => "posD",
        Supply => "supply",
    }
}

/// The keys of a replay (nothing reaches a bench: there is none).
const REPLAY_KEYS: &[(&str, &str)] = &[
    ("space", "pause / play the replay"),
    ("n", "the next run (the rest of this one is left out)"),
    ("+ / -", "widen / narrow the chart window"),
    ("c", "charts instead of the table (small screens)"),
    ("q", "quit the replay (nothing was written)"),
    ("?", "this help (Esc or ? closes it)"),
];

fn help_overlay(f: &mut Frame, area: Rect, replay: bool) {
    let w = 76.min(area.width);
    let mut text: Vec<Line> = if replay {
        REPLAY_KEYS
            .iter()
            .map(|(k, v)| Line::from(format!("{k:>6}  {v}")))
            .collect()
    } else {
        KEYS.iter()
            .map(|(k, _, v)| Line::from(format!("{k:>6}  {v}")))
            .collect()
    };
    if !replay {
        text.push(Line::from(HOLD_NOTE));
    }
    // the box is as tall as its wrapped lines (word wrapping leaves up to a word's width
    // of each row empty: counted with a shorter row, a spare row at worst)
    let inner = (w.saturating_sub(2) as usize).saturating_sub(12).max(1);
    let rows: usize = text.iter().map(|l| l.width().div_ceil(inner).max(1)).sum();
    let h = (rows as u16 + 2).min(area.height);
    let r = Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    };
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(text)
            .wrap(ratatui::widgets::Wrap { trim: false })
            .block(
                Block::default()
                    .borders(Borders::ALL)
                    .title(" keys (Esc closes) "),
            ),
        r,
    );
}
