//! The campaign report: report.md and a self-contained report.html with the figures (SVG and
//! PNG) after a run; `report DIR` makes the same again from the files; `compare A B` reports
//! two campaigns cell by cell; headless Chromium opens the HTML and its screenshot is not
//! blank. Content is checked, not only existence: image sizes, a plot area that is drawn, the
//! tables' rows.

use crate::common::*;

use std::path::Path;

const PROFILE: &str = r#"name = "rep"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [0.5, 2.0]
cycles = 2
mode = ["none", "gcf1", "compound"]
[[paper]]
disturbance = "sine"
amplitude_mm = 1.0
frequency_hz = 0.5
mode = "compound"
mean_pct = 74.4
peak_pct = 78.3
"#;

/// A PNG's size and the share of its pixels that are not white, inside the central 80 %.
fn png_stats(p: &Path) -> ((u32, u32), f64, usize) {
    let dec = png::Decoder::new(std::fs::File::open(p).unwrap());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let (w, h) = (info.width as usize, info.height as usize);
    let ch = info.line_size / w;
    let (mut drawn, mut total) = (0usize, 0usize);
    let mut colours = std::collections::BTreeSet::new();
    for y in h / 10..h * 9 / 10 {
        for x in w / 10..w * 9 / 10 {
            let px = &buf[y * info.line_size + x * ch..][..3];
            total += 1;
            if px != [255, 255, 255] {
                drawn += 1;
                colours.insert((px[0] / 32, px[1] / 32, px[2] / 32));
            }
        }
    }
    (
        (w as u32, h as u32),
        drawn as f64 / total as f64,
        colours.len(),
    )
}

fn assert_figure(p: &Path) {
    let (size, drawn, colours) = png_stats(p);
    // a condition's time series with an adapting mode (compound) has two rows more, each as
    // high as the others: 640 × 5 / 3
    let time = p
        .file_name()
        .unwrap()
        .to_string_lossy()
        .starts_with("time-");
    let height = if time { 1066 } else { 640 };
    assert_eq!(size, (1000, height), "{}", p.display());
    assert!(
        drawn > 0.02,
        "{}: only {drawn} of the plot area drawn",
        p.display()
    );
    assert!(colours >= 3, "{}: {colours} colours", p.display());
    let svg = std::fs::read_to_string(p.with_extension("svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("width=\"1000\"") && svg.len() > 2000);
}

#[test]
fn a_campaign_writes_its_report_and_report_makes_it_again() {
    let (o, out) = run_profile("rep", PROFILE, &["--note", "report test"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.starts_with("# hivc-bench campaign `rep`"), "{md}");
    assert!(
        md.contains("report test") && md.contains("| sha256 |"),
        "{md}"
    );
    // the results table: a row per run, the paper's value in its cell
    let rows = md.lines().filter(|l| l.starts_with("| sine-")).count();
    assert_eq!(rows, 6, "{md}");
    assert!(md.contains("| 74.4 |"), "{md}");
    let figures: Vec<&str> = md
        .lines()
        .filter_map(|l| l.strip_prefix("![").and_then(|l| l.split("](").nth(1)))
        .map(|l| l.trim_end_matches(')'))
        .collect();
    for name in [
        "plots/enhancement-mean.png",
        "plots/bode.png",
        // named by condition
        "plots/time-sine-1mm-0.5hz.png",
        "plots/time-sine-1mm-2hz.png",
    ] {
        assert!(figures.contains(&name), "{name}: {figures:?}");
    }
    for f in &figures {
        assert_figure(&out.join(f));
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert_eq!(
        html.matches("src=\"data:image/png;base64,").count(),
        figures.len()
    );
    assert!(
        !html.contains("src=\"plots/"),
        "self-contained: no linked image"
    );
    // drawn on one thread or on four (each figure its own task, the largest first), the
    // report is the same bytes, its figures in the same order
    let drawn_in_campaign = std::fs::read(out.join("report.html")).unwrap();
    for threads in [1, 4] {
        hivc_bench::report::make::write_with(&out, threads).unwrap();
        assert!(
            std::fs::read(out.join("report.html")).unwrap() == drawn_in_campaign,
            "{threads} threads"
        );
    }
    // `report DIR` makes the same report from the folder's files, and removes a figure of
    // its own naming that the report no longer draws (a stale one), nothing else
    std::fs::copy(out.join("plots/bode.png"), out.join("plots/time-099.png")).unwrap();
    std::fs::write(out.join("plots/mine.png"), b"not the report's").unwrap();
    let o = hivc(&["report", out.to_str().unwrap()]);
    assert!(o.status.success());
    assert!(!out.join("plots/time-099.png").exists());
    assert!(out.join("plots/mine.png").exists());
    std::fs::remove_dir_all(out.join("plots")).unwrap();
    std::fs::remove_file(out.join("report.md")).unwrap();
    let o = hivc(&["report", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(out.join("report.md")).unwrap(), md);
    assert_figure(&out.join("plots/bode.png"));
    // not a campaign: a clear error, nothing written
    let empty = tmp("rep-empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = hivc(&["report", empty.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("manifest.json: cannot read"), "{err}");
    assert_eq!(std::fs::read_dir(&empty).unwrap().count(), 0);
    // a summary edited to point a run's log outside the folder is refused, not read
    let summary = out.join("summary.json");
    let text = std::fs::read_to_string(&summary).unwrap();
    let first = json(&summary)["runs"][0]["csv"]
        .as_str()
        .unwrap()
        .to_string();
    std::fs::write(&summary, text.replace(&first, "../../../../etc/passwd")).unwrap();
    let o = hivc(&["report", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("leaves the campaign's folder"), "{err}");
}

#[test]
fn compare_reports_two_campaigns_cell_by_cell() {
    let (o, a) = run_profile("cmp-a", PROFILE, &[]);
    assert!(o.status.success());
    let softer = bench_with("cmp", &[("kp = 0.25", "kp = 0.2")]);
    let (o, b) = run_profile("cmp-b", PROFILE, &["--bench", softer.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = tmp("cmp-out");
    let _ = std::fs::remove_dir_all(&out);
    let compare = || {
        let args = [
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        hivc(&[&["compare"], &args[..]].concat())
    };
    let o = compare();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| sine-")).collect();
    assert_eq!(rows.len(), 6, "{md}");
    // a softer force loop has more error without compensation: a positive change
    let none = rows.iter().find(|r| r.contains("| none |")).unwrap();
    let change: f64 = none.split('|').nth(5).unwrap().trim().parse().unwrap();
    assert!(change > 1.0, "{none}");
    assert_figure(&out.join("plots/compare-mean.png"));
    // the inputs that differ are listed: the bench's digest and its one changed key
    assert!(md.contains("| bench sha256 (**differ**) |"), "{md}");
    assert!(md.contains("| plant sha256 (the same) |"), "{md}");
    assert!(
        md.contains("| `bench.force_loop.kp` | 0.25 | 0.2 |"),
        "{md}"
    );
    assert_eq!(md.matches("| `").count(), 1, "only the changed key: {md}");
    // cells that moved are marked, in the table and counted above it
    let marked = rows.iter().filter(|r| r.contains("**changed**")).count();
    assert!(md.contains(&format!("{marked} of 6 cells changed")), "{md}");
    // the figure groups by condition: its two conditions are its only category labels
    let svg = std::fs::read_to_string(out.join("plots/compare-mean.svg")).unwrap();
    assert_eq!(svg.matches(">\nsine-1mm-0.5hz\n<").count(), 1, "{svg}");
    assert!(
        !svg.contains(">\nA\n<"),
        "the legend names the campaigns, not A/B alone"
    );
    // an existing comparison is not overwritten
    let before = std::fs::read(out.join("compare.md")).unwrap();
    let o = compare();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not empty"));
    assert_eq!(std::fs::read(out.join("compare.md")).unwrap(), before);
    // --out naming a file: said as such, the file untouched
    let file = tmp("cmp-out-file");
    std::fs::write(&file, b"mine").unwrap();
    let o = hivc(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("a file, not a folder"));
    assert_eq!(std::fs::read(&file).unwrap(), b"mine");
}

/// `compare A B` into a new folder named after `name`; its compare.md.
fn compare_md(a: &std::path::Path, b: &std::path::Path, name: &str) -> String {
    let out = tmp(name);
    let _ = std::fs::remove_dir_all(&out);
    let o = hivc(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(out.join("compare.md")).unwrap()
}

/// A campaign that lost a log, or has an empty or damaged one, still gets its report: that
/// run's curve is left out and the figure's caption says why (the whole report once failed).
#[test]
fn a_lost_or_damaged_log_costs_its_curve_not_the_report() {
    let (o, out) = run_profile("rep-lost", PROFILE, &[]);
    assert!(o.status.success());
    let summary = json(&out.join("summary.json"));
    let log = |i: usize| out.join(summary["runs"][i]["csv"].as_str().unwrap());
    std::fs::remove_file(log(1)).unwrap();
    std::fs::write(log(5), b"").unwrap();
    std::fs::remove_file(out.join("report.md")).unwrap();
    let o = hivc(&["report", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("run 2's log not drawn") && md.contains("run 6's log not drawn"),
        "{md}"
    );
    assert!(md.contains("No such file"), "{md}");
}

/// Cells without a partner are listed, not dropped in silence; a pair of campaigns written
/// before condition digests (paired by label) whose windows differ (the same label, another
/// duration) is said as such, not marked as a change.
#[test]
fn compare_says_what_it_could_not_pair() {
    let (o, a) = run_profile("cmp2-a", PROFILE, &[]);
    assert!(o.status.success());
    let fewer = PROFILE
        .replace("frequency_hz = [0.5, 2.0]", "frequency_hz = [0.5]")
        .replace("\"compound\"]", "\"compound\", \"cross_ff\"]");
    let (o, b) = run_profile("cmp2-b", &fewer, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let compare = |b: &std::path::Path, name: &str| compare_md(&a, b, name);
    let md = compare(&b, "cmp2-out");
    assert!(
        md.contains("Only in A (3 run(s), no partner: not compared): sine-1mm-2hz none, sine-1mm-2hz gcf1, sine-1mm-2hz compound."),
        "{md}"
    );
    assert!(
        md.contains("Only in B (1 run(s), no partner: not compared): sine-1mm-0.5hz cross_ff."),
        "{md}"
    );
    assert_eq!(
        md.lines().filter(|l| l.starts_with("| sine-")).count(),
        3,
        "{md}"
    );
    // three periods instead of two: another condition, not paired at all
    let (o, longer) = run_profile("cmp2-c", &fewer.replace("cycles = 2", "cycles = 3"), &[]);
    assert!(o.status.success());
    let md = compare(&longer, "cmp2-out2");
    assert!(md.contains("0 cells in both"), "{md}");
    // a folder from before the digests pairs by label: the windows of 4 and 6 s are said
    let summary = longer.join("summary.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    for r in v["runs"].as_array_mut().unwrap() {
        r.as_object_mut().unwrap().remove("condition_sha256");
    }
    std::fs::write(&summary, v.to_string()).unwrap();
    let md = compare(&longer, "cmp2-out3");
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| sine-")).collect();
    assert_eq!(rows.len(), 3, "{md}");
    assert!(
        rows.iter()
            .all(|r| r.contains("**window differs** (A ") && !r.contains("**changed**")),
        "{md}"
    );
    assert!(
        md.contains("0 of 3 cells changed") && md.contains("3 evaluated over different windows"),
        "{md}"
    );
}

/// Runs are paired by everything that defines their condition, one to one: two runs of one
/// label at 0 and 500 N, in the other order in B, pair with their own set-points (the label
/// once paired both with B's first and left B's second out unsaid).
#[test]
fn compare_pairs_by_the_whole_condition_one_to_one() {
    let run = |sp: f64| {
        format!(
            "[[runs]]\ndisturbance = {{ type = \"sine\", amplitude_mm = 2.0, frequency_hz = 1.0, cycles = 2 }}\nmode = \"none\"\nforce_setpoint_n = {sp}\n"
        )
    };
    let (o, a) = run_profile(
        "cmp3-a",
        &format!("name = \"sp\"\n{}{}", run(0.0), run(500.0)),
        &[],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (o, b) = run_profile(
        "cmp3-b",
        &format!("name = \"sp\"\n{}{}", run(500.0), run(0.0)),
        &[],
    );
    assert!(o.status.success());
    let md = compare_md(&a, &b, "cmp3-out");
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with("| sine-")).collect();
    assert_eq!(rows.len(), 2, "{md}");
    // the same inputs: each pair's mean |e| is the same number on both sides
    for r in &rows {
        let cells: Vec<&str> = r.split('|').map(str::trim).collect();
        assert_eq!(cells[3], cells[4], "{r}");
    }
    assert_ne!(rows[0].split('|').nth(3), rows[1].split('|').nth(3), "{md}");
    assert!(!md.contains("Only in"), "{md}");
    // how each campaign ended is said (an aborted one's unplayed cells are among "Only in")
    assert_eq!(md.matches(", completed").count(), 2, "{md}");
}

/// Headless Chromium renders the self-contained report: a screenshot of the size asked for
/// with a drawn page (text and figures). CI sets HIVC_REQUIRE_CHROMIUM=1 (and installs
/// Debian's chromium), so there a missing browser fails the test instead of skipping it.
#[test]
fn the_html_report_opens_in_headless_chromium() {
    let chromium = ["chromium", "chromium-browser"].into_iter().find(|c| {
        std::process::Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    let Some(chromium) = chromium else {
        assert!(
            std::env::var_os("HIVC_REQUIRE_CHROMIUM").is_none(),
            "HIVC_REQUIRE_CHROMIUM is set but no chromium is installed"
        );
        eprintln!("skipped: no chromium (CI installs it and requires it)");
        return;
    };
    let (o, out) = run_profile("rep-chromium", PROFILE, &[]);
    assert!(o.status.success());
    let shot = out.join("screenshot.png");
    let profile_dir = tmp("chromium-profile");
    let o = std::process::Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            &format!("--user-data-dir={}", profile_dir.display()),
            "--window-size=1200,1600",
            &format!("--screenshot={}", shot.display()),
            &format!("file://{}", out.join("report.html").display()),
        ])
        .output()
        .unwrap();
    assert!(
        shot.exists(),
        "no screenshot: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (size, drawn, colours) = png_stats(&shot);
    assert_eq!(size, (1200, 1600));
    // the page's text and tables and the first figures are drawn, in colour
    assert!(drawn > 0.05, "only {drawn} of the page drawn");
    assert!(colours >= 4, "{colours} colours");
}
