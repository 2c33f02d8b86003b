//! `hivc-bench compare A B --out DIR`: two campaigns cell by cell (the same condition and
//! mode), the differences in a table and in a figure, as `compare.md` and `compare.html`.

use std::path::Path;

use serde_json::Value;

use super::campaign::{Campaign, ReportError, condition, load};
use super::doc::Written;
use super::doc::{Block, Doc};
use super::plots::{self, Bar, Entry, Side, Swatch};

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), crate::output::decimal::one)
}

/// Whether `ra` and `rb` are the same cell: the same mode and the same condition, by the
/// digest of everything that defines it where both campaigns have one (the label alone
/// once paired a 0 N run with a 500 N one), else by the label, repetition and plant factors.
fn same_cell(ra: &Value, rb: &Value) -> bool {
    fn digest(r: &Value) -> Option<&str> {
        r["condition_sha256"].as_str().filter(|d| !d.is_empty())
    }
    let same_condition = match (digest(ra), digest(rb)) {
        (Some(a), Some(b)) => a == b,
        _ => condition(rb) == condition(ra),
    };
    same_condition && rb["mode"] == ra["mode"]
}

/// The runs of `a` and `b` of the same cell, in `a`'s order, each run in one pair at most
/// (two runs of one label once both took B's first); and "condition mode" of every run of
/// A and of B left without a partner.
fn pairs<'a>(a: &'a Campaign, b: &'a Campaign) -> Pairing<'a> {
    let mut used_b = vec![false; b.runs.len()];
    let mut pairs = Vec::new();
    let name = |r: &Value| format!("{} {}", condition(r), r["mode"].as_str().unwrap_or("?"));
    let mut only_a = Vec::new();
    for ra in &a.runs {
        match (0..b.runs.len()).find(|&j| !used_b[j] && same_cell(ra, &b.runs[j])) {
            Some(j) => {
                used_b[j] = true;
                pairs.push((ra, &b.runs[j]));
            }
            None => only_a.push(name(ra)),
        }
    }
    let only_b = b
        .runs
        .iter()
        .zip(used_b)
        .filter(|(_, used)| !used)
        .map(|(r, _)| name(r))
        .collect();
    Pairing {
        pairs,
        only_a,
        only_b,
    }
}

/// How two campaigns' runs pair up.
struct Pairing<'a> {
    pairs: Vec<(&'a Value, &'a Value)>,
    only_a: Vec<String>,
    only_b: Vec<String>,
}

/// A run's evaluation window (start, end s into the disturbance), when it has one.
fn window(r: &Value) -> Option<(f64, f64)> {
    let w = r["window_s"].as_array()?;
    Some((w.first()?.as_f64()?, w.get(1)?.as_f64()?))
}

/// A pair whose windows differ (another duration or lead-in under the same label) compares
/// unlike things: said in the table instead of a change.
fn windows_differ(a: &Value, b: &Value) -> Option<String> {
    let (wa, wb) = (window(a), window(b));
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0);
    match (wa, wb) {
        (Some(x), Some(y)) if close(x.0, y.0) && close(x.1, y.1) => None,
        (None, None) => None,
        _ => {
            let say = |w: Option<(f64, f64)>| {
                w.map_or("none".into(), |(s, e)| {
                    format!(
                        "{}–{} s",
                        crate::output::decimal::fixed(s, 3),
                        crate::output::decimal::fixed(e, 3)
                    )
                })
            };
            Some(format!("**window differs** (A {}, B {})", say(wa), say(wb)))
        }
    }
}

/// The comparison table: mean |e| of both and its change, the enhancement of both.
fn table(p: &[(&Value, &Value)]) -> Block {
    let head = [
        "condition",
        "mode",
        "mean |e| A",
        "mean |e| B",
        "Δ mean |e| %",
        "mean % A",
        "mean % B",
        "peak % A",
        "peak % B",
        "valid A/B",
        "changed",
    ];
    let rows = p
        .iter()
        .map(|(a, b)| {
            let (ea, eb) = (num(&a["mean_abs_error_n"]), num(&b["mean_abs_error_n"]));
            let change = ea
                .zip(eb)
                .filter(|(x, _)| *x > 0.0)
                .map(|(x, y)| 100.0 * (y - x) / x);
            let v = |r: &Value| if r["valid"] == true { "yes" } else { "no" };
            vec![
                condition(a),
                a["mode"].as_str().unwrap_or("?").into(),
                fmt(ea),
                fmt(eb),
                fmt(change),
                fmt(num(&a["mean_enhancement_pct"])),
                fmt(num(&b["mean_enhancement_pct"])),
                fmt(num(&a["peak_enhancement_pct"])),
                fmt(num(&b["peak_enhancement_pct"])),
                format!("{}/{}", v(a), v(b)),
                match windows_differ(a, b) {
                    Some(w) => w,
                    None if changed(a, b) => "**changed**".into(),
                    None => one_sided(a, b),
                },
            ]
        })
        .collect();
    Block::Table(head.iter().map(|s| s.to_string()).collect(), rows)
}

/// A cell changed when its mean enhancement moved by at least this many points, or its
/// validity changed.
pub const CHANGED_POINTS: f64 = 5.0;

/// "no ratio in B" when only one side of a valid pair has an enhancement (no baseline).
fn one_sided(a: &Value, b: &Value) -> String {
    let has = |r: &Value| num(&r["mean_enhancement_pct"]).is_some();
    let both_valid = a["valid"] == true && b["valid"] == true;
    match (has(a), has(b)) {
        (true, false) if both_valid => "no ratio in B (no baseline)".into(),
        (false, true) if both_valid && a["mode"] != "none" => "no ratio in A (no baseline)".into(),
        _ => String::new(),
    }
}

/// Whether the cell of `a` and `b` changed.
fn changed(a: &Value, b: &Value) -> bool {
    let (ea, eb) = (
        num(&a["mean_enhancement_pct"]),
        num(&b["mean_enhancement_pct"]),
    );
    // a ratio on one side only (its campaign has no `none` run of the cell) is not a change
    // of the cell: the table says which side lacks it
    let moved = match (ea, eb) {
        (Some(x), Some(y)) => (y - x).abs() >= CHANGED_POINTS,
        _ => false,
    };
    moved || a["valid"] != b["valid"]
}

/// `v` flattened to dotted keys and their JSON text.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        _ => out.push((prefix.to_string(), v.to_string())),
    }
}

/// Most differing keys listed (the rest counted).
const MAX_KEYS: usize = 40;

/// The inputs side by side: the digests of profile, bench and plant, then every bench and
/// plant key whose value differs (dotted), as rows of (what, A, B).
fn input_differences(a: &Campaign, b: &Campaign) -> Vec<Vec<String>> {
    let digest = |c: &Campaign, role: &str| -> String {
        c.manifest["inputs"]
            .as_array()
            .and_then(|v| v.iter().find(|i| i["role"] == role))
            .and_then(|i| i["sha256"].as_str())
            .map_or("?".into(), |d| d.chars().take(12).collect())
    };
    let mut out = Vec::new();
    for role in ["profile", "bench", "plant"] {
        let (da, db) = (digest(a, role), digest(b, role));
        let same = if da == db { "the same" } else { "**differ**" };
        out.push(vec![
            format!("{role} sha256 ({same})"),
            format!("{da}…"),
            format!("{db}…"),
        ]);
    }
    for part in ["bench", "plant"] {
        let (mut ka, mut kb) = (Vec::new(), Vec::new());
        flatten(part, &a.manifest[part], &mut ka);
        flatten(part, &b.manifest[part], &mut kb);
        let mut keys: Vec<&String> = ka.iter().chain(&kb).map(|(k, _)| k).collect();
        keys.sort();
        keys.dedup();
        let value = |v: &[(String, String)], k: &str| {
            v.iter()
                .find(|(x, _)| x == k)
                .map_or("(absent)".to_string(), |(_, v)| v.clone())
        };
        let differing: Vec<Vec<String>> = keys
            .iter()
            .filter(|k| value(&ka, k) != value(&kb, k))
            .map(|k| vec![format!("`{k}`"), value(&ka, k), value(&kb, k)])
            .collect();
        let more = differing.len().saturating_sub(MAX_KEYS);
        out.extend(differing.into_iter().take(MAX_KEYS));
        if more > 0 {
            out.push(vec![
                format!("… and {more} more {part} keys"),
                String::new(),
                String::new(),
            ]);
        }
    }
    out
}

/// The figure's bars: a group per condition, a mode per colour, A solid and B light beside
/// it, a changed cell framed.
fn compare_bars(p: &[(&Value, &Value)]) -> Vec<Bar> {
    p.iter()
        .filter(|(ra, _)| ra["mode"] != "none")
        .flat_map(|(ra, rb)| {
            let moved = windows_differ(ra, rb).is_none() && changed(ra, rb);
            [(Side::A, *ra), (Side::B, *rb)].map(|(side, r)| Bar {
                cell: condition(ra),
                mode: ra["mode"].as_str().unwrap_or("?").into(),
                side,
                measured_pct: num(&r["mean_enhancement_pct"]),
                paper_pct: if side == Side::A {
                    num(&r["paper_mean_pct"])
                } else {
                    None
                },
                changed: moved,
            })
        })
        .collect()
}

/// A folder's last name, for the legend.
fn short_name(p: &Path) -> String {
    p.file_name().map_or(p.display().to_string(), |n| {
        n.to_string_lossy().into_owned()
    })
}

/// The cells section: how many changed, the table, and the runs either side could not pair.
fn cell_blocks(pairing: &Pairing) -> Vec<Block> {
    let p = &pairing.pairs;
    let mut blocks = vec![Block::Heading(2, "Cells".into())];
    let unlike = p
        .iter()
        .filter(|(ra, rb)| windows_differ(ra, rb).is_some())
        .count();
    let moved = p
        .iter()
        .filter(|(ra, rb)| windows_differ(ra, rb).is_none() && changed(ra, rb))
        .count();
    blocks.push(Block::Para(format!(
        "{moved} of {} cells changed (mean enhancement by ≥ {CHANGED_POINTS} points, or validity){}.",
        p.len(),
        if unlike > 0 {
            format!("; {unlike} evaluated over different windows (not compared: their numbers are shown, not marked)")
        } else {
            String::new()
        }
    )));
    blocks.push(table(p));
    for (side, only) in [("A", &pairing.only_a), ("B", &pairing.only_b)] {
        if !only.is_empty() {
            blocks.push(Block::Para(format!(
                "Only in {side} ({} run(s), no partner: not compared): {}.",
                only.len(),
                only.join(", ")
            )));
        }
    }
    blocks
}

/// How a campaign ended, in its manifest's words (an aborted one has fewer runs: the cells
/// it never played are among "Only in").
fn outcome(c: &Campaign) -> String {
    let word = c.manifest["outcome"].as_str().unwrap_or("?");
    match c.manifest["reason_text"].as_str() {
        Some(why) if word != "completed" => format!("{word} ({why})"),
        _ => word.to_string(),
    }
}

/// Compares campaign folders `a` and `b` into the new folder `out` (an existing non-empty
/// folder is refused: nothing in it is overwritten).
pub fn write(a: &Path, b: &Path, out: &Path) -> Result<Written, ReportError> {
    let (ca, cb) = (load(a)?, load(b)?);
    crate::output::outdir::new_or_empty(out).map_err(|source| ReportError::Write {
        path: out.into(),
        source,
    })?;
    bench_config::fsio::create_dirs(out)?;
    let pairing = pairs(&ca, &cb);
    let p = &pairing.pairs;
    let mut d = Doc {
        title: format!("comparison: {} (A) and {} (B)", a.display(), b.display()),
        blocks: vec![Block::Para(format!(
            "A: profile `{}`, git {}, {}; B: profile `{}`, git {}, {}. {} cells in both; A has {} runs, B {}.",
            ca.manifest["profile"].as_str().unwrap_or("?"),
            ca.manifest["git_commit"].as_str().unwrap_or("?"),
            outcome(&ca),
            cb.manifest["profile"].as_str().unwrap_or("?"),
            cb.manifest["git_commit"].as_str().unwrap_or("?"),
            outcome(&cb),
            p.len(),
            ca.runs.len(),
            cb.runs.len()
        ))],
    };
    d.blocks.push(Block::Heading(2, "Inputs".into()));
    d.blocks.push(Block::Table(
        ["input", "A", "B"].map(String::from).to_vec(),
        input_differences(&ca, &cb),
    ));
    d.blocks.extend(cell_blocks(&pairing));
    let bars = compare_bars(p);
    let mut figures = Vec::new();
    if !bars.is_empty() {
        let title = "mean enhancement per condition, A and B (black ticks: the paper)";
        let extra = [
            Entry::new(format!("solid: A, {}", short_name(a)), Swatch::Note),
            Entry::new(format!("light: B, {}", short_name(b)), Swatch::Note),
            Entry::new(
                format!("changed by ≥ {CHANGED_POINTS} points or validity"),
                Swatch::Line(plots::CHANGED_COLOUR),
            ),
        ];
        let dir = bench_config::fsio::subdir(out, "plots")?;
        plots::both(
            &dir.join("compare-mean"),
            &|x| plots::enhancement_bars(x, title, &bars, &extra),
            &|x| plots::enhancement_bars(x, title, &bars, &extra),
        )
        .map_err(|detail| ReportError::Plot {
            name: "compare-mean".into(),
            detail,
        })?;
        d.blocks.push(Block::Image {
            path: "plots/compare-mean.png".into(),
            alt: title.into(),
        });
        figures.push("plots/compare-mean.png".to_string());
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    super::doc::write_both(out, "compare", &d, figures, cores)
}
