//! A run's log as the identification reads it: the commands the controller sent and what the
//! sensors read, per cycle, checked once here (finite, the columns there, the rows in order).
//! Pure: the lines come in, a `Recording` or a reason comes out.

use thiserror::Error;

/// The sensor channels the fit compares: force, both rods' positions, four chamber pressures.
pub const CHANNELS: usize = 7;

/// The channels' names, in the order of `Sample`, with their units.
pub const CHANNEL_NAMES: [&str; CHANNELS] = [
    "force_n", "x_t_m", "x_d_m", "p_a_t_pa", "p_b_t_pa", "p_a_d_pa", "p_b_d_pa",
];

/// One cycle's readings, in `CHANNEL_NAMES`' order.
pub type Sample = [f64; CHANNELS];

/// The phases in which the valves are active and the controller's command is what the spool
/// sees (before them the valves are not enabled; after `taper` they are disabled).
const ACTIVE_PHASES: [&str; 4] = ["ramp", "settle", "disturbance", "taper"];

/// The columns the identification needs.
const NEEDED: [&str; 14] = [
    "time_s",
    "phase",
    "force_n",
    "x_t_m",
    "x_d_m",
    "p_a_t_pa",
    "p_b_t_pa",
    "p_a_d_pa",
    "p_b_d_pa",
    "p_s_pa",
    "u_t_v",
    "u_d_v",
    "limit_tripped",
    "missing_frames",
];

/// Why a log cannot be used.
#[derive(Debug, Error, PartialEq)]
pub enum RecordError {
    #[error("the log has no header line")]
    Empty,
    #[error("the log has no `{0}` column (a run log of hivc-bench has it)")]
    MissingColumn(&'static str),
    #[error("line {line}: time {t_s} s does not follow {prev_s} s by one period")]
    Time { line: usize, t_s: f64, prev_s: f64 },
}

/// A run's rows, and the spans of them the fit can use.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Where it came from (campaign folder and log), for the report.
    pub name: String,
    /// Per row: the commands computed in that cycle (tested, disturbance), V.
    pub u_v: Vec<[f64; 2]>,
    /// Per row: the readings at that cycle's SYNC.
    pub y: Vec<Sample>,
    /// Per row: the supply pressure read.
    pub p_s_pa: Vec<f64>,
    /// Row ranges `[from, to)` where every reading is finite and fresh and the valves act:
    /// the fit's segments lie inside them.
    pub spans: Vec<(usize, usize)>,
    /// Lines that were not whole rows (a cut log's last) or had unreadable numbers.
    pub bad_lines: usize,
    /// Rows with a reading that is not finite or a command beyond the valves' full scale
    /// (no controller sends one): left out of the spans.
    pub bad_values: usize,
    /// Breaks in the time base (rows further apart than a period): a thinned log has one
    /// at every row.
    pub gaps: usize,
}

impl Recording {
    /// The rows the fit can use.
    pub fn usable_rows(&self) -> usize {
        self.spans.iter().map(|(a, b)| b - a).sum()
    }
}

/// Reads a run log's header and lines into a recording, checking the time base against
/// `period_s` (a gap in time ends a span; the rows are not made up).
pub fn parse<'a>(
    name: &str,
    mut lines: impl Iterator<Item = &'a str>,
    period_s: f64,
    max_command_v: f64,
) -> Result<Recording, RecordError> {
    let header = lines.next().ok_or(RecordError::Empty)?;
    let names: Vec<&str> = header.split(',').collect();
    let mut at = [0usize; NEEDED.len()];
    for (slot, want) in at.iter_mut().zip(NEEDED) {
        *slot = names
            .iter()
            .position(|n| *n == want)
            .ok_or(RecordError::MissingColumn(want))?;
    }
    let mut rec = Recording {
        name: name.to_string(),
        u_v: Vec::new(),
        y: Vec::new(),
        p_s_pa: Vec::new(),
        spans: Vec::new(),
        bad_lines: 0,
        bad_values: 0,
        gaps: 0,
    };
    let mut usable = Vec::new();
    let mut prev_t = f64::NAN;
    for (i, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let Some(row) = Row::of(&fields, &at, names.len()) else {
            rec.bad_lines += 1;
            continue;
        };
        if prev_t.is_finite() && ((row.t_s - prev_t) - period_s).abs() > 0.25 * period_s {
            if row.t_s <= prev_t {
                return Err(RecordError::Time {
                    line: i + 2,
                    t_s: row.t_s,
                    prev_s: prev_t,
                });
            }
            usable.push(false); // a gap: the row after it starts a new span
            rec.push_hole();
            rec.gaps += 1;
        }
        prev_t = row.t_s;
        let sane = row.finite && row.u_v.iter().all(|u| u.abs() <= max_command_v);
        rec.bad_values += usize::from(!sane);
        usable.push(row.usable && sane);
        rec.u_v.push(row.u_v);
        rec.y.push(row.y);
        rec.p_s_pa.push(row.p_s_pa);
    }
    rec.spans = spans(&usable);
    Ok(rec)
}

impl Recording {
    /// A row that stands for a gap in time: never inside a span, its command zero.
    fn push_hole(&mut self) {
        self.u_v.push([0.0; 2]);
        self.y.push([f64::NAN; CHANNELS]);
        self.p_s_pa.push(f64::NAN);
    }
}

/// One parsed line.
struct Row {
    t_s: f64,
    u_v: [f64; 2],
    y: Sample,
    p_s_pa: f64,
    usable: bool,
    finite: bool,
}

impl Row {
    fn of(fields: &[&str], at: &[usize; NEEDED.len()], width: usize) -> Option<Self> {
        if fields.len() != width {
            return None;
        }
        let num = |k: usize| fields[at[k]].parse::<f64>().ok();
        let t_s = num(0).filter(|t| t.is_finite())?;
        let mut y = [0.0; CHANNELS];
        for (c, v) in y.iter_mut().enumerate() {
            *v = num(2 + c)?;
        }
        let p_s_pa = num(9)?;
        let u_v = [num(10)?, num(11)?];
        let active = ACTIVE_PHASES.contains(&fields[at[1]]);
        let tripped = !fields[at[12]].is_empty();
        let fresh = fields[at[13]] == "0";
        let finite = y.iter().chain(&u_v).all(|v| v.is_finite()) && p_s_pa.is_finite();
        Some(Self {
            t_s,
            u_v: if u_v.iter().all(|u| u.is_finite()) {
                u_v
            } else {
                [0.0; 2]
            },
            y,
            p_s_pa,
            usable: active && !tripped && fresh,
            finite,
        })
    }
}

/// The runs of `true` as `[from, to)`, each starting at row 1 or later (the command of the
/// row before its first is the one acting at its start).
fn spans(usable: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut from = None;
    for (i, &u) in usable.iter().enumerate().chain([(usable.len(), &false)]) {
        match (u && i >= 1, from) {
            (true, None) => from = Some(i),
            (false, Some(a)) => {
                out.push((a, i));
                from = None;
            }
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "cycle,time_s,phase,window,force_ref_n,force_n,force_error_n,x_d_ref_m,x_d_m,x_t_m,p_a_t_pa,p_b_t_pa,p_a_d_pa,p_b_d_pa,p_s_pa,u_t_v,u_d_v,u_pid_v,u_cf1_v,u_cf2_v,u_ff_v,kp_gain,k_adapt_pa,lateness_us,limit_tripped,missing_frames,missed_periods";

    fn line(k: usize, phase: &str, force: &str, missing: u32) -> String {
        format!(
            "{k},{:.6},{phase},false,0,{force},0,0,0.001,-0.001,5e6,5e6,5e6,5e6,1e7,0.01,-0.02,0,0,0,0,0.25,0,0,,{missing},0",
            k as f64 * 1e-3
        )
    }

    #[test]
    fn rows_outside_the_active_phases_or_with_a_stale_or_bad_reading_end_a_span() {
        let mut lines = vec![HEADER.to_string(), line(0, "enable", "1", 0)];
        for k in 1..10 {
            let force = if k == 5 { "NaN" } else { "1.5" };
            lines.push(line(k, "ramp", force, u32::from(k == 7)));
        }
        lines.push(line(10, "disable", "1", 0));
        let rec = parse("t", lines.iter().map(String::as_str), 1e-3, 10.0).unwrap();
        assert_eq!(rec.spans, vec![(1, 5), (6, 7), (8, 10)]);
        assert_eq!(rec.bad_values, 1, "the NaN force");
        assert_eq!(rec.u_v[3], [0.01, -0.02]);
        assert_eq!(rec.y[3][1], -0.001, "x_t_m is the second channel");
        assert_eq!(rec.y[3][2], 0.001);
    }

    #[test]
    fn a_cut_line_is_counted_and_a_gap_in_time_splits_a_span() {
        let mut lines = vec![HEADER.to_string()];
        for k in (0..5).chain(7..9) {
            lines.push(line(k, "settle", "2", 0));
        }
        lines.push("9,0.009,sett".into());
        let rec = parse("t", lines.iter().map(String::as_str), 1e-3, 10.0).unwrap();
        assert_eq!(rec.bad_lines, 1);
        assert_eq!(rec.spans, vec![(1, 5), (6, 8)]);
        assert!(rec.y[5][0].is_nan(), "the gap's row is a hole");
        assert_eq!(rec.gaps, 1);
    }

    #[test]
    fn a_log_without_a_needed_column_or_going_back_in_time_is_refused() {
        let lines = ["cycle,time_s,phase", "0,0,ramp"];
        assert_eq!(
            parse("t", lines.into_iter(), 1e-3, 10.0),
            Err(RecordError::MissingColumn("force_n"))
        );
        let back = [
            HEADER.to_string(),
            line(3, "ramp", "1", 0),
            line(1, "ramp", "1", 0),
        ];
        assert!(matches!(
            parse("t", back.iter().map(String::as_str), 1e-3, 10.0),
            Err(RecordError::Time { line: 3, .. })
        ));
        assert_eq!(
            parse("t", std::iter::empty(), 1e-3, 10.0),
            Err(RecordError::Empty)
        );
    }
}
