//! A campaign folder as the report reads it: its manifest, summary, frequency response and
//! run logs (plot series), and the errors that can stop a report.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::timeplot::{Samples, Series};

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
    #[error(transparent)]
    File(#[from] bench_config::fsio::FileError),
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
    use bench_config::fsio::{FileError, Kind};
    bench_config::fsio::read_text(path, Kind::Summary).map_err(|e| match e {
        FileError::Io { path, source } => ReportError::Read { path, source },
        e => ReportError::File(e),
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
/// Two per pixel column of a 1000-pixel figure: more cannot be seen and cost drawing time.
const MAX_POINTS: usize = 2000;

/// Most conditions drawn as time series (the others are listed).
pub const MAX_TIME_SERIES: usize = 12;

/// Periods of a sine the zoom shows (the window's last).
pub const ZOOM_PERIODS: f64 = 2.0;

/// A run without a frequency (a step, a ramp, a table): the zoom's span from the window's
/// start (the step's answer), and the time before it.
pub const ZOOM_STEP_S: (f64, f64) = (0.1, 0.5);

/// What the zoom of a condition shows, in words for the panel.
pub fn zoom_caption(run: &Value) -> String {
    let window_s = run["window_s"][1].as_f64().zip(run["window_s"][0].as_f64());
    match run["frequency_hz"].as_f64().filter(|f| *f > 0.0) {
        Some(f) => {
            // a window of one period shows that one
            let periods = window_s.map_or(ZOOM_PERIODS, |(b, a)| ((b - a) * f).round());
            let n = periods.clamp(1.0, ZOOM_PERIODS);
            if n < 1.5 {
                "zoom: the window's last period".into()
            } else {
                format!("zoom: the window's last {n} periods")
            }
        }
        None => format!(
            "zoom: from {} s before the window to {} s into it",
            ZOOM_STEP_S.0, ZOOM_STEP_S.1
        ),
    }
}

/// The columns a plot reads, by their place in the log's header.
struct Columns {
    t: usize,
    force_ref: usize,
    force: usize,
    error: usize,
    x_d: usize,
    kp_gain: Option<usize>,
    k_adapt: Option<usize>,
    window: Option<usize>,
}

impl Columns {
    fn of(header: &[&str]) -> Option<Self> {
        let col = |n: &str| header.iter().position(|h| *h == n);
        Some(Self {
            t: col("time_s")?,
            force_ref: col("force_ref_n")?,
            force: col("force_n")?,
            error: col("force_error_n")?,
            x_d: col("x_d_m")?,
            kp_gain: col("kp_gain"),
            k_adapt: col("k_adapt_pa"),
            window: col("window"),
        })
    }

    /// One row's values into `s` (a row of another width is left out).
    fn push(&self, fields: &[&[u8]], width: usize, s: &mut Samples) {
        if fields.len() != width {
            return;
        }
        let v = |i: usize| {
            std::str::from_utf8(fields[i])
                .ok()
                .and_then(|x| x.parse::<f64>().ok())
                .unwrap_or(f64::NAN)
        };
        let opt = |i: Option<usize>| i.map_or(f64::NAN, v);
        s.push([
            v(self.t),
            v(self.force_ref),
            v(self.force),
            v(self.error),
            v(self.x_d) * 1e3,
            opt(self.kp_gain),
            opt(self.k_adapt) * 1e-6,
        ]);
    }
}

/// Field `i` of a CSV line (by byte: no quoting in a run log).
fn field(line: &str, i: usize) -> Option<&str> {
    line.split(',').nth(i)
}

/// A run's log as plot series (a `.csv.gz` is read through gzip): the whole log decimated to
/// `MAX_POINTS`, the evaluation window's times and the zoom's rows at full resolution; none
/// without a log. The log is streamed twice (rows and window, then the drawn rows), never
/// held whole: a day-long run's log is gigabytes.
pub fn series(dir: &Path, run: &Value) -> Result<Option<Series>, ReportError> {
    let Some(name) = run["csv"].as_str() else {
        return Ok(None);
    };
    let path = dir.join(name);
    if !crate::output::outdir::stays_inside(name) {
        return Err(ReportError::Parse {
            path,
            what: "summary's run log",
            detail: "the file name leaves the campaign's folder".into(),
        });
    }
    let gz = name.ends_with(".gz");
    let mut log = LogReader::open(&path, gz, bench_config::fsio::Kind::RunLog.cap_bytes())?;
    let head = log.next_line()?.unwrap_or_default().to_string();
    let header: Vec<&str> = head.split(',').collect();
    let Some(cols) = Columns::of(&header) else {
        return Err(ReportError::Parse {
            path,
            what: "run log",
            detail: "missing columns".into(),
        });
    };
    let scan = scan(&mut log, &cols)?;
    // fewer rows than the run wrote: cut at a line boundary (no torn last line to show it)
    let short = run["csv_rows"]
        .as_u64()
        .is_some_and(|n| (scan.rows as u64) < n);
    let mut s = Series {
        mode: run["mode"].as_str().unwrap_or("?").into(),
        cut: log.cut || short,
        ..Default::default()
    };
    let step = scan.rows.div_ceil(MAX_POINTS).max(1);
    let zoom = scan.window.map(|w| {
        s.window_s = Some((w.t0, w.t1));
        zoom_rows(&scan, w, run)
    });
    // the drawn rows: every `step`-th, and the zoom's at full resolution
    let mut log = LogReader::open(&path, gz, bench_config::fsio::Kind::RunLog.cap_bytes())?;
    log.next_line()?;
    let mut k = 0;
    while let Some(line) = log.next_line()? {
        let in_zoom = zoom
            .is_some_and(|(from, to, every)| (from..=to).contains(&k) && (k - from) % every == 0);
        if k % step == 0 || in_zoom {
            // the commas by byte: `str::split` with a char pattern cost more than the rest
            let fields: Vec<&[u8]> = line.as_bytes().split(|&b| b == b',').collect();
            if k % step == 0 {
                cols.push(&fields, header.len(), &mut s.all);
            }
            if in_zoom {
                cols.push(&fields, header.len(), &mut s.zoom);
            }
        }
        k += 1;
    }
    Ok(Some(s))
}

/// What the first pass over a log found: its rows, its first and last times, its window.
struct Scan {
    rows: usize,
    t_first: f64,
    t_last: f64,
    window: Option<Window>,
}

/// The evaluation window's first and last lines and their times.
#[derive(Clone, Copy)]
struct Window {
    first: usize,
    last: usize,
    t0: f64,
    t1: f64,
}

fn scan(log: &mut LogReader, cols: &Columns) -> Result<Scan, ReportError> {
    let time = |line: &str| field(line, cols.t).and_then(|x| x.parse::<f64>().ok());
    let mut sc = Scan {
        rows: 0,
        t_first: f64::NAN,
        t_last: f64::NAN,
        window: None,
    };
    while let Some(line) = log.next_line()? {
        let t = time(line).unwrap_or(f64::NAN);
        if sc.rows == 0 {
            sc.t_first = t;
        }
        sc.t_last = t;
        if let Some(w) = cols.window
            && field(line, w) == Some("true")
        {
            let k = sc.rows;
            sc.window = Some(match sc.window {
                None => Window {
                    first: k,
                    last: k,
                    t0: t,
                    t1: t,
                },
                Some(x) => Window {
                    last: k,
                    t1: t,
                    ..x
                },
            });
        }
        sc.rows += 1;
    }
    Ok(sc)
}

/// The zoom's lines (first, last, every how many): a sine's last periods of the window,
/// else around its start.
fn zoom_rows(sc: &Scan, w: Window, run: &Value) -> (usize, usize, usize) {
    let per_line = if sc.rows > 1 && sc.t_last > sc.t_first {
        (sc.t_last - sc.t_first) / (sc.rows - 1) as f64
    } else {
        return (w.first, w.last, 1);
    };
    let (from, to) = match run["frequency_hz"].as_f64().filter(|f| *f > 0.0) {
        Some(f) => {
            let n = (ZOOM_PERIODS / f / per_line).round() as usize;
            (w.last.saturating_sub(n).max(w.first), w.last)
        }
        None => {
            let before = (ZOOM_STEP_S.0 / per_line).round() as usize;
            let after = (ZOOM_STEP_S.1 / per_line).round() as usize;
            (
                w.first.saturating_sub(before),
                (w.first + after).min(w.last),
            )
        }
    };
    (from, to, (to - from + 1).div_ceil(MAX_POINTS).max(1))
}

/// A run log read line by line, plain or through gzip, its text capped at `cap` bytes (a
/// gzip stream can hold far more than its size; a larger log is refused, not cut). A last
/// line without its end, or a gzip stream that stops early, is a cut (what a kill or a full
/// disk leaves): the lines before it are read and `cut` says so; a damaged stream is refused.
pub(crate) struct LogReader {
    path: PathBuf,
    reader: std::io::BufReader<Box<dyn Read>>,
    buf: Vec<u8>,
    read: u64,
    cap: u64,
    gz: bool,
    /// The log ended inside a line (or a gzip stream was cut): read to its last whole line.
    pub(crate) cut: bool,
}

impl LogReader {
    pub(crate) fn open(path: &Path, gz: bool, cap: u64) -> Result<Self, ReportError> {
        let mut file = bench_config::fsio::open_inside(path, bench_config::fsio::Kind::RunLog)?;
        file.set_limit(cap.saturating_add(1));
        let raw: Box<dyn Read> = if gz {
            Box::new(flate2::read::MultiGzDecoder::new(file).take(cap.saturating_add(1)))
        } else {
            Box::new(file)
        };
        Ok(Self {
            path: path.into(),
            reader: std::io::BufReader::with_capacity(1 << 16, raw),
            buf: Vec::with_capacity(512),
            read: 0,
            cap,
            gz,
            cut: false,
        })
    }

    fn parse_error(&self, detail: String) -> ReportError {
        ReportError::Parse {
            path: self.path.clone(),
            what: "run log",
            detail,
        }
    }

    /// The next whole line without its end; none at the end or at a cut.
    pub(crate) fn next_line(&mut self) -> Result<Option<&str>, ReportError> {
        use std::io::BufRead;
        if self.cut {
            return Ok(None);
        }
        self.buf.clear();
        match self.reader.read_until(b'\n', &mut self.buf) {
            Ok(0) => return Ok(None),
            Ok(n) => self.read += n as u64,
            Err(e) if self.gz && e.kind() == std::io::ErrorKind::UnexpectedEof => {
                self.cut = true;
                return Ok(None);
            }
            // data or a checksum that is wrong: damaged, not cut; its rows cannot be trusted
            Err(e) if self.gz => {
                return Err(self.parse_error(format!(
                    "a damaged gzip stream ({e}); its rows cannot be trusted"
                )));
            }
            Err(source) => {
                return Err(ReportError::Read {
                    path: self.path.clone(),
                    source,
                });
            }
        }
        if self.read > self.cap {
            let cap = self.cap;
            return Err(self.parse_error(format!(
                "its text is larger than the {cap} bytes a run log may have"
            )));
        }
        if self.buf.last() != Some(&b'\n') {
            self.cut = true;
            return Ok(None);
        }
        let line = std::str::from_utf8(&self.buf).map_err(|e| ReportError::Parse {
            path: self.path.clone(),
            what: "run log",
            detail: format!("not UTF-8 text ({e})"),
        })?;
        Ok(Some(line.trim_end_matches(['\n', '\r'])))
    }
}

/// The condition a run belongs to: its disturbance, set-point (when not 0 N), repetition
/// and plant factors.
pub fn condition(run: &Value) -> String {
    let mut c = run["disturbance_label"].as_str().unwrap_or("?").to_string();
    if let Some(sp) = crate::output::table::setpoint_text(&run["force_setpoint_n"]) {
        c += &format!(" {sp}");
    }
    // repetitions count from 1; the first is the run itself, the others say which they are
    if let Some(r) = run["repetition"].as_u64().filter(|r| *r > 1) {
        c += &format!(" rep {r}");
    }
    if let Some(o) = run["plant_overrides"].as_object().filter(|o| !o.is_empty()) {
        for (k, v) in o {
            c += &format!(" {k}×{v}");
        }
    }
    c
}

#[cfg(test)]
mod log_cap {
    /// A fixture written through the one file module.
    fn put(path: &std::path::Path, bytes: &[u8]) {
        bench_config::fsio::write_atomic(path, bytes).unwrap();
    }

    /// Every line of a log through `LogReader`, and whether it was cut.
    fn read_all(path: &std::path::Path, gz: bool, cap: u64) -> Result<(String, bool), String> {
        let mut log = super::LogReader::open(path, gz, cap).map_err(|e| e.to_string())?;
        let mut text = String::new();
        while let Some(line) = log.next_line().map_err(|e| e.to_string())? {
            text += line;
            text.push('\n');
        }
        Ok((text, log.cut))
    }

    /// A gzip log whose text is beyond the cap is refused after reading at most the cap (a
    /// line at a time, never held whole); a cut one reads up to its cut; a damaged one is
    /// refused.
    #[test]
    fn a_log_beyond_the_cap_is_refused_plain_or_gzip() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("hivc-logcap-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        bench_config::fsio::create_dirs(&dir).unwrap();
        let text = "cycle,time_s\n".to_string() + &"1,0.001\n".repeat(100_000);
        let gz = dir.join("run.csv.gz");
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        enc.write_all(text.as_bytes()).unwrap();
        let whole = enc.finish().unwrap();
        put(&gz, &whole);
        assert!(whole.len() < 10_000, "a small file");
        let plain = dir.join("run.csv");
        put(&plain, text.as_bytes());
        for (path, is_gz) in [(&gz, true), (&plain, false)] {
            let e = read_all(path, is_gz, 100_000).unwrap_err();
            assert!(e.contains("larger than the 100000 bytes"), "{e}");
            let (read, cut) = read_all(path, is_gz, text.len() as u64).unwrap();
            assert!(read == text && !cut);
        }
        // cut short: read up to the cut and said; a flipped byte inside: refused as damaged
        put(&gz, &whole[..whole.len() / 2]);
        let (read, cut) = read_all(&gz, true, 1 << 30).unwrap();
        assert!(cut && text.starts_with(&read) && read.len() < text.len());
        let mut flipped = whole.clone();
        let at = flipped.len() / 2;
        flipped[at] ^= 0x55;
        put(&gz, &flipped);
        let e = read_all(&gz, true, 1 << 30).unwrap_err();
        assert!(e.contains("damaged gzip stream"), "{e}");
        put(&gz, b"not gzip at all\n");
        let e = read_all(&gz, true, 1 << 30).unwrap_err();
        assert!(e.contains("damaged gzip stream"), "{e}");
        // a plain log whose last line has no end is cut there
        put(&plain, b"cycle,time_s\n1,0.001\n2,0.0");
        assert_eq!(
            read_all(&plain, false, 1 << 30).unwrap(),
            ("cycle,time_s\n1,0.001\n".into(), true)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
