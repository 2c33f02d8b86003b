//! A report as blocks (headings, paragraphs, tables, images), rendered to Markdown and to a
//! self-contained HTML page (the PNGs embedded as data URIs).

use std::path::{Path, PathBuf};

use base64::Engine;
use serde_json::Value;

use super::campaign::{Campaign, ReportError, condition};

/// The report's files.
#[derive(Debug, Clone)]
pub struct Written {
    pub markdown: PathBuf,
    pub html: PathBuf,
    pub figures: Vec<String>,
}

/// One block of a report.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    Heading(u8, String),
    Para(String),
    /// A header row and the rows.
    Table(Vec<String>, Vec<Vec<String>>),
    /// A PNG relative to the report's folder.
    Image {
        path: String,
        alt: String,
    },
}

/// A report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Doc {
    pub title: String,
    pub blocks: Vec<Block>,
}

fn text(v: &Value) -> String {
    match v {
        Value::Null => "-".into(),
        Value::String(s) => s.clone(),
        // integers (counts, indexes) as they are; every float with one decimal, rounded as
        // the terminal rounds it (`output::decimal`): `78.0`, never `78` beside `78.5`
        Value::Number(n) if n.is_f64() => n
            .as_f64()
            .map_or_else(|| n.to_string(), crate::output::decimal::one),
        Value::Number(n) => n.to_string(),
        v => v.to_string(),
    }
}

/// The head of a campaign's report: what was run, where, with what, and the results table.
pub fn campaign_head(c: &Campaign) -> Doc {
    let m = &c.manifest;
    let mut d = Doc {
        title: format!("hivc-bench campaign `{}`", text(&m["profile"])),
        blocks: Vec::new(),
    };
    let facts = [
        (
            "outcome",
            text(&m["outcome"])
                + &m["reason_text"]
                    .as_str()
                    .map_or(String::new(), |r| format!(" ({r})")),
        ),
        ("profile file", text(&m["profile_file"])),
        (
            "bench / plant",
            format!("{} / {}", text(&m["bench_file"]), text(&m["plant_file"])),
        ),
        (
            "hivc-bench",
            format!("{} (git {})", text(&m["version"]), text(&m["git_commit"])),
        ),
        (
            "host",
            format!(
                "{}, kernel {}, {} CPUs",
                text(&m["host"]),
                text(&m["kernel"]),
                text(&m["cpus"])
            ),
        ),
        (
            "clock / bus",
            format!("{} / {}", text(&m["clock"]), text(&m["bus"])),
        ),
        (
            "started / ended (UTC)",
            format!("{} / {}", text(&m["start_utc"]), text(&m["end_utc"])),
        ),
        ("operator note", text(&m["note"])),
    ];
    d.blocks.push(Block::Table(
        vec!["".into(), "".into()],
        facts
            .iter()
            .map(|(k, v)| vec![k.to_string(), v.clone()])
            .collect(),
    ));
    if let Some(inputs) = m["inputs"].as_array() {
        d.blocks.push(Block::Heading(2, "Inputs".into()));
        d.blocks.push(Block::Table(
            vec![
                "role".into(),
                "source".into(),
                "copy".into(),
                "sha256".into(),
            ],
            inputs
                .iter()
                .map(|i| {
                    ["role", "source", "copy", "sha256"]
                        .iter()
                        .map(|k| text(&i[*k]))
                        .collect()
                })
                .collect(),
        ));
    }
    d.blocks.push(Block::Heading(2, "Results".into()));
    d.blocks.push(Block::Para(
        "Enhancement = (e_none − e_mode) / e_none of the mean and peak |force error| over each run's window; a ratio only for a valid run against a valid baseline.".into(),
    ));
    d.blocks.push(results_table(&c.runs));
    d
}

/// The results table: one row per run.
pub fn results_table(runs: &[Value]) -> Block {
    let head = [
        "condition",
        "mode",
        "mean |e| N",
        "peak |e| N",
        "mean %",
        "paper",
        "peak %",
        "paper",
        "validity",
    ];
    let rows = runs
        .iter()
        .map(|r| {
            let validity = r["validity_text"]
                .as_str()
                .filter(|s| !s.is_empty())
                .map_or_else(
                    || {
                        if r["valid"] == true {
                            "valid".to_string()
                        } else {
                            "INVALID".to_string()
                        }
                    },
                    str::to_string,
                );
            vec![
                condition(r),
                text(&r["mode"]),
                text(&r["mean_abs_error_n"]),
                text(&r["peak_abs_error_n"]),
                text(&r["mean_enhancement_pct"]),
                text(&r["paper_mean_pct"]),
                text(&r["peak_enhancement_pct"]),
                text(&r["paper_peak_pct"]),
                validity,
            ]
        })
        .collect();
    Block::Table(head.iter().map(|s| s.to_string()).collect(), rows)
}

/// Markdown (images linked).
pub fn markdown(d: &Doc) -> String {
    let cell = |s: &str| s.replace('|', "\\|").replace('\n', " ");
    let mut out = format!("# {}\n\n", d.title);
    for b in &d.blocks {
        match b {
            Block::Heading(l, t) => out += &format!("{} {t}\n\n", "#".repeat(*l as usize)),
            Block::Para(t) => out += &format!("{t}\n\n"),
            Block::Table(h, rows) => {
                out += &format!(
                    "| {} |\n",
                    h.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
                );
                out += &format!("|{}\n", "---|".repeat(h.len()));
                for r in rows {
                    out += &format!(
                        "| {} |\n",
                        r.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
                    );
                }
                out += "\n";
            }
            Block::Image { path, alt } => out += &format!("![{}]({path})\n\n", cell(alt)),
        }
    }
    out
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A self-contained HTML page: every image read from `dir` and embedded.
pub fn html(d: &Doc, dir: &Path, threads: usize) -> Result<String, ReportError> {
    // the figures read and encoded on `threads` threads (a campaign's are megabytes)
    let images: Vec<&String> = d
        .blocks
        .iter()
        .filter_map(|b| match b {
            Block::Image { path, .. } => Some(path),
            _ => None,
        })
        .collect();
    let encoded = parallel_map(&images, threads, |_, path| {
        let bytes = bench_config::fsio::read(&dir.join(path), bench_config::fsio::Kind::Summary)?;
        Ok::<_, ReportError>(base64::engine::general_purpose::STANDARD.encode(bytes))
    });
    let mut embedded = encoded.into_iter();
    let mut out = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>\n<style>body{{font-family:sans-serif;margin:2em;max-width:1100px}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #bbb;padding:2px 8px;font-size:90%}}th{{background:#eee}}img{{max-width:100%;border:1px solid #ddd;margin:0.5em 0}}</style></head><body>\n<h1>{}</h1>\n",
        esc(&d.title),
        esc(&d.title)
    );
    for b in &d.blocks {
        match b {
            Block::Heading(l, t) => out += &format!("<h{l}>{}</h{l}>\n", esc(t)),
            Block::Para(t) => out += &format!("<p>{}</p>\n", esc(t)),
            Block::Table(h, rows) => {
                out += "<table>";
                if h.iter().any(|c| !c.is_empty()) {
                    out += &format!(
                        "<tr>{}</tr>",
                        h.iter()
                            .map(|c| format!("<th>{}</th>", esc(c)))
                            .collect::<String>()
                    );
                }
                for r in rows {
                    out += &format!(
                        "<tr>{}</tr>",
                        r.iter()
                            .map(|c| format!("<td>{}</td>", esc(c)))
                            .collect::<String>()
                    );
                }
                out += "</table>\n";
            }
            Block::Image { alt, .. } => {
                let b64 = embedded.next().transpose()?.unwrap_or_default();
                out += &format!(
                    "<figure><img alt=\"{}\" src=\"data:image/png;base64,",
                    esc(alt)
                );
                out += &b64;
                out += &format!("\"><figcaption>{}</figcaption></figure>\n", esc(alt));
            }
        }
    }
    out += "</body></html>\n";
    Ok(out)
}

/// Writes `<stem>.md` and `<stem>.html` into `dir`, each through a temp file and a rename
/// (a reader never sees half a report; a full disk leaves the old one).
pub fn write_both(
    dir: &Path,
    stem: &str,
    d: &Doc,
    figures: Vec<String>,
    threads: usize,
) -> Result<Written, ReportError> {
    let md = dir.join(format!("{stem}.md"));
    let page = dir.join(format!("{stem}.html"));
    atomic(&md, markdown(d).as_bytes())?;
    atomic(&page, html(d, dir, threads)?.as_bytes())?;
    Ok(Written {
        markdown: md,
        html: page,
        figures,
    })
}

fn atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    Ok(bench_config::fsio::write_atomic(path, bytes)?)
}

/// `f` over `items` on up to `threads` threads, results in the items' order.
pub fn parallel_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(usize, &T) -> R + Sync,
) -> Vec<R> {
    let threads = threads.min(items.len());
    if threads <= 1 {
        return items.iter().enumerate().map(|(i, t)| f(i, t)).collect();
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<(usize, R)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(t) = items.get(i) else { break };
                        done.push((i, f(i, t)));
                    }
                    done
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}
