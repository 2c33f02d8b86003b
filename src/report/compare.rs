//! `hivc-bench compare A B --out DIR`: two campaigns cell by cell (the same condition and
//! mode), the differences in a table and in a figure, as `compare.md` and `compare.html`.

use std::path::Path;

use serde_json::Value;

use super::campaign::{Campaign, ReportError, condition, load};
use super::doc::Written;
use super::doc::{Block, Doc};
use super::plots::{self, Bar};

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), crate::output::decimal::one)
}

/// The runs of `a` and `b` with the same condition and mode, in `a`'s order.
fn pairs<'a>(a: &'a Campaign, b: &'a Campaign) -> Vec<(&'a Value, &'a Value)> {
    a.runs
        .iter()
        .filter_map(|ra| {
            b.runs
                .iter()
                .find(|rb| condition(rb) == condition(ra) && rb["mode"] == ra["mode"])
                .map(|rb| (ra, rb))
        })
        .collect()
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
            ]
        })
        .collect();
    Block::Table(head.iter().map(|s| s.to_string()).collect(), rows)
}

/// Compares campaign folders `a` and `b` into the new folder `out` (an existing non-empty
/// folder is refused: nothing in it is overwritten).
pub fn write(a: &Path, b: &Path, out: &Path) -> Result<Written, ReportError> {
    let (ca, cb) = (load(a)?, load(b)?);
    if out.exists()
        && std::fs::read_dir(out)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(ReportError::Write {
            path: out.into(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the folder is not empty; choose a new one",
            ),
        });
    }
    bench_config::fsio::create_dirs(out)?;
    let p = pairs(&ca, &cb);
    let mut d = Doc {
        title: format!("comparison: {} (A) and {} (B)", a.display(), b.display()),
        blocks: vec![Block::Para(format!(
            "A: profile `{}`, git {}; B: profile `{}`, git {}. {} cells in both; A has {} runs, B {}.",
            ca.manifest["profile"].as_str().unwrap_or("?"),
            ca.manifest["git_commit"].as_str().unwrap_or("?"),
            cb.manifest["profile"].as_str().unwrap_or("?"),
            cb.manifest["git_commit"].as_str().unwrap_or("?"),
            p.len(),
            ca.runs.len(),
            cb.runs.len()
        ))],
    };
    d.blocks.push(table(&p));
    let bars: Vec<Bar> = p
        .iter()
        .filter(|(ra, _)| ra["mode"] != "none")
        .flat_map(|(ra, rb)| {
            let cell = format!("{} {}", condition(ra), ra["mode"].as_str().unwrap_or("?"));
            [("A", *ra), ("B", *rb)].map(|(who, r)| Bar {
                cell: cell.clone(),
                mode: who.into(),
                measured_pct: num(&r["mean_enhancement_pct"]),
                paper_pct: num(&r["paper_mean_pct"]),
            })
        })
        .collect();
    let mut figures = Vec::new();
    if !bars.is_empty() {
        let title = "mean enhancement, A and B (black ticks: the paper)";
        let dir = bench_config::fsio::subdir(out, "plots")?;
        plots::both(
            &dir.join("compare-mean"),
            &|x| plots::enhancement_bars(x, title, &bars),
            &|x| plots::enhancement_bars(x, title, &bars),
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
