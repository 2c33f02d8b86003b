//! A campaign folder as the report reads it: its manifest, summary, frequency response and
//! run logs (plot series), and the errors that can stop a report.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::plots::Series;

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

/// A run's log as plot series (a `.csv.gz` is read through gzip); none without a log.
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
    let col = |n: &str| header.iter().position(|h| *h == n);
    let (Some(t), Some(fr), Some(f), Some(er), Some(xd)) = (
        col("time_s"),
        col("force_ref_n"),
        col("force_n"),
        col("force_error_n"),
        col("x_d_m"),
    ) else {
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
    let mut line_start = 0;
    for (k, end) in memchr::memchr_iter(b'\n', body.as_bytes()).enumerate() {
        let line = &body[line_start..end];
        line_start = end + 1;
        if k % step != 0 {
            continue;
        }
        // the commas by byte: `str::split` with a char pattern cost more than the rest
        let bytes = line.trim_end_matches('\r').as_bytes();
        fields.clear();
        fields.extend(bytes.split(|&b| b == b','));
        if fields.len() != header.len() {
            continue;
        }
        let r = &fields;
        let v = |i: usize| {
            std::str::from_utf8(r[i])
                .ok()
                .and_then(|x| x.parse::<f64>().ok())
                .unwrap_or(f64::NAN)
        };
        s.t_s.push(v(t));
        s.force_ref_n.push(v(fr));
        s.force_n.push(v(f));
        s.error_n.push(v(er));
        s.x_d_mm.push(v(xd) * 1e3);
    }
    Ok(Some(s))
}

/// A run log's whole lines, and whether it was cut: a gzip stream that ends before its end
/// (what a full disk or a kill leaves after the last flush) or a last line without its end
/// keeps every line before the cut, as a plain CSV does.
fn read_log(path: &Path, gz: bool) -> Result<(String, bool), ReportError> {
    use bench_config::fsio::{Kind, open_inside};
    let file = open_inside(path, Kind::RunLog)?;
    let mut bytes = Vec::new();
    let res = if gz {
        flate2::read::MultiGzDecoder::new(file).read_to_end(&mut bytes)
    } else {
        std::io::BufReader::new(file).read_to_end(&mut bytes)
    };
    let mut cut = match res {
        Ok(_) => false,
        Err(_) if gz => true,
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
    if let Some(r) = run["repetition"].as_u64().filter(|r| *r > 0) {
        c += &format!(" rep {r}");
    }
    if let Some(o) = run["plant_overrides"].as_object().filter(|o| !o.is_empty()) {
        for (k, v) in o {
            c += &format!(" {k}×{v}");
        }
    }
    c
}
