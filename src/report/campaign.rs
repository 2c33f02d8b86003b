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
        s.push(
            v(self.t),
            v(self.force_ref),
            v(self.force),
            v(self.error),
            v(self.x_d) * 1e3,
        );
    }
}

/// The lines of a log's body: (number, text without its end).
fn lines(body: &str) -> impl Iterator<Item = (usize, &str)> {
    let mut start = 0;
    memchr::memchr_iter(b'\n', body.as_bytes())
        .enumerate()
        .map(move |(k, end)| {
            let line = &body[start..end];
            start = end + 1;
            (k, line.trim_end_matches('\r'))
        })
}

/// Field `i` of a CSV line (by byte: no quoting in a run log).
fn field(line: &str, i: usize) -> Option<&str> {
    line.split(',').nth(i)
}

/// A run's log as plot series (a `.csv.gz` is read through gzip): the whole log decimated to
/// `MAX_POINTS`, the evaluation window's times and the zoom's rows at full resolution; none
/// without a log.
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
    let (text, cut) = read_log(&path, name.ends_with(".gz"))?;
    let (head, body) = text.split_once('\n').unwrap_or((&text, ""));
    let header: Vec<&str> = head.trim_end_matches('\r').split(',').collect();
    let Some(cols) = Columns::of(&header) else {
        return Err(ReportError::Parse {
            path,
            what: "run log",
            detail: "missing columns".into(),
        });
    };
    // count the rows (SIMD newline search) and split only those drawn: splitting every row
    // was most of the report's time
    let rows = memchr::memchr_iter(b'\n', body.as_bytes()).count();
    let step = rows.div_ceil(MAX_POINTS).max(1);
    let mut s = Series {
        mode: run["mode"].as_str().unwrap_or("?").into(),
        cut,
        ..Default::default()
    };
    let mut fields = Vec::with_capacity(header.len());
    let mut window: Option<(usize, usize)> = None;
    for (k, line) in lines(body) {
        if let Some(w) = cols.window
            && field(line, w) == Some("true")
        {
            window = Some(window.map_or((k, k), |(a, _)| (a, k)));
        }
        if k % step != 0 {
            continue;
        }
        // the commas by byte: `str::split` with a char pattern cost more than the rest
        fields.clear();
        fields.extend(line.as_bytes().split(|&b| b == b','));
        cols.push(&fields, header.len(), &mut s.all);
    }
    if let Some(w) = window {
        zoom(body, &cols, header.len(), step, w, run, &mut s);
    }
    Ok(Some(s))
}

/// The window's times and the zoom's rows (lines `w.0..=w.1` are the window; every
/// `step`-th line was drawn): a sine's last periods, else the window's start.
fn zoom(
    body: &str,
    cols: &Columns,
    width: usize,
    step: usize,
    w: (usize, usize),
    run: &Value,
    s: &mut Series,
) {
    let t = &s.all.t_s;
    // the time between lines, from the drawn rows (every `step`-th line)
    let per_line = match (t.first(), t.last()) {
        (Some(a), Some(b)) if t.len() > 1 && b > a => (b - a) / ((t.len() - 1) * step) as f64,
        _ => return,
    };
    let line_time = |k: usize| t[0] + k as f64 * per_line;
    s.window_s = Some((line_time(w.0), line_time(w.1)));
    let (from, to) = match run["frequency_hz"].as_f64().filter(|f| *f > 0.0) {
        Some(f) => {
            let n = (ZOOM_PERIODS / f / per_line).round() as usize;
            (w.1.saturating_sub(n).max(w.0), w.1)
        }
        None => {
            let before = (ZOOM_STEP_S.0 / per_line).round() as usize;
            let after = (ZOOM_STEP_S.1 / per_line).round() as usize;
            (w.0.saturating_sub(before), (w.0 + after).min(w.1))
        }
    };
    let every = (to - from + 1).div_ceil(MAX_POINTS).max(1);
    let mut fields = Vec::with_capacity(width);
    for (k, line) in lines(body).skip(from).take(to + 1 - from) {
        if (k - from) % every == 0 {
            fields.clear();
            fields.extend(line.as_bytes().split(|&b| b == b','));
            cols.push(&fields, width, &mut s.zoom);
        }
    }
}

/// A run log's whole lines, and whether it was cut: a gzip stream that ends before its end
/// (what a full disk or a kill leaves after the last flush) or a last line without its end
/// keeps every line before the cut, as a plain CSV does.
fn read_log(path: &Path, gz: bool) -> Result<(String, bool), ReportError> {
    read_log_capped(path, gz, bench_config::fsio::Kind::RunLog.cap_bytes())
}

/// `read_log` with the text capped at `cap` bytes, plain or decompressed (a gzip stream can
/// hold far more than its size); one byte more is read, so that a larger log is refused
/// rather than cut.
fn read_log_capped(path: &Path, gz: bool, cap: u64) -> Result<(String, bool), ReportError> {
    use bench_config::fsio::{Kind, open_inside};
    let mut file = open_inside(path, Kind::RunLog)?;
    let mut bytes = Vec::new();
    file.set_limit(cap + 1);
    let res = if gz {
        flate2::read::MultiGzDecoder::new(file)
            .take(cap + 1)
            .read_to_end(&mut bytes)
    } else {
        std::io::BufReader::new(file).read_to_end(&mut bytes)
    };
    if bytes.len() as u64 > cap {
        return Err(ReportError::Parse {
            path: path.into(),
            what: "run log",
            detail: format!("its text is larger than the {cap} bytes a run log may have"),
        });
    }
    let mut cut = match res {
        Ok(_) => false,
        // a stream that stops early is a cut log (a kill or a full disk); one whose data or
        // checksum is wrong is damaged, not cut: its rows cannot be trusted
        Err(e) if gz && e.kind() == std::io::ErrorKind::UnexpectedEof => true,
        Err(e) if gz => {
            return Err(ReportError::Parse {
                path: path.into(),
                what: "run log",
                detail: format!("a damaged gzip stream ({e}); its rows cannot be trusted"),
            });
        }
        Err(source) => {
            return Err(ReportError::Read {
                path: path.into(),
                source,
            });
        }
    };
    if bytes.last().is_some_and(|&b| b != b'\n') {
        let end = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        bytes.truncate(end);
        cut = true;
    }
    let text = String::from_utf8(bytes).map_err(|e| ReportError::Parse {
        path: path.into(),
        what: "run log",
        detail: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })?;
    Ok((text, cut))
}

/// The condition a run belongs to: its disturbance, repetition and plant factors.
pub fn condition(run: &Value) -> String {
    let mut c = run["disturbance_label"].as_str().unwrap_or("?").to_string();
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
    /// A gzip log whose text is beyond the cap is refused, not read into memory whole; one
    /// within it reads.
    #[test]
    fn a_log_beyond_the_cap_is_refused_plain_or_gzip() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("hivc-logcap-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let text = "cycle,time_s\n".to_string() + &"1,0.001\n".repeat(100_000);
        let gz = dir.join("run.csv.gz");
        let mut enc = flate2::write::GzEncoder::new(
            std::fs::File::create(&gz).unwrap(),
            flate2::Compression::best(),
        );
        enc.write_all(text.as_bytes()).unwrap();
        enc.finish().unwrap();
        assert!(
            std::fs::metadata(&gz).unwrap().len() < 10_000,
            "a small file"
        );
        let plain = dir.join("run.csv");
        std::fs::write(&plain, &text).unwrap();
        for (path, is_gz) in [(&gz, true), (&plain, false)] {
            let e = super::read_log_capped(path, is_gz, 100_000).unwrap_err();
            assert!(
                e.to_string().contains("larger than the 100000 bytes"),
                "{e}"
            );
            let (read, cut) = super::read_log_capped(path, is_gz, text.len() as u64).unwrap();
            assert!(read == text && !cut);
        }
        // cut short: read up to the cut and said; a flipped byte inside: refused as damaged
        let whole = std::fs::read(&gz).unwrap();
        std::fs::write(&gz, &whole[..whole.len() / 2]).unwrap();
        let (read, cut) = super::read_log_capped(&gz, true, 1 << 30).unwrap();
        assert!(cut && text.starts_with(&read) && read.len() < text.len());
        let mut flipped = whole.clone();
        let at = flipped.len() / 2;
        flipped[at] ^= 0x55;
        std::fs::write(&gz, &flipped).unwrap();
        let e = super::read_log_capped(&gz, true, 1 << 30).unwrap_err();
        assert!(e.to_string().contains("damaged gzip stream"), "{e}");
        std::fs::write(&gz, b"not gzip at all\n").unwrap();
        let e = super::read_log_capped(&gz, true, 1 << 30).unwrap_err();
        assert!(e.to_string().contains("damaged gzip stream"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
