//! Hostile files (issue #21's cases, one test per class): planted links are replaced, never
//! written through; a folder the bench writes into its outputs that is a link is refused and
//! nothing in its target is touched; FIFOs and devices are refused without hanging; a shard's
//! log that is a link is refused by merge; a gzip log cut after its last flush reads to its
//! last whole line and the report says so; tare --write keeps the bench file's mode.

use crate::common::*;
use std::os::unix::fs::{PermissionsExt, symlink};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const SHORT: &str = "name = \"files\"\n[[runs]]\ndisturbance = { type = \"sine\", amplitude_mm = 1.0, frequency_hz = 2.0, cycles = 2 }\nmode = \"none\"\n";

fn campaign(name: &str, extra: &[&str]) -> PathBuf {
    let (o, dir) = run_profile(name, SHORT, extra);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir
}

/// `report DIR` succeeds and its time series say a log was cut.
fn report_says_a_log_was_cut(dir: &Path) {
    let o = hivc(&["report", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        md.contains("a log was cut; drawn to its last whole line"),
        "{md}"
    );
}

fn victim(name: &str) -> PathBuf {
    let v = tmp(&format!("{name}-victim"));
    std::fs::write(&v, "precious").unwrap();
    v
}

fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
}

/// `hivc ARGS`, which must end (not hang on a FIFO or in a figure) within a minute: killed
/// and failed after that.
fn bounded(args: &[&str]) -> std::process::Output {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{args:?} did not end within 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn planted_links_in_a_campaign_folder_are_replaced_not_written_through() {
    let dir = campaign("files-links", &[]);
    let v = victim("files-links");
    for planted in [
        "report.md",
        "report.tmp",
        ".report.md.tmp",
        "plots/time-sine-1mm-2hz.svg",
    ] {
        let p = dir.join(planted);
        let _ = std::fs::remove_file(&p);
        symlink(&v, &p).unwrap();
    }
    let o = hivc(&["report", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&v).unwrap(), "precious");
    for written in ["report.md", "plots/time-sine-1mm-2hz.svg"] {
        let m = std::fs::symlink_metadata(dir.join(written)).unwrap();
        assert!(m.is_file(), "{written} is a file of its own now");
    }
}

#[test]
fn a_plots_folder_that_is_a_link_is_refused_and_its_target_left_alone() {
    let dir = campaign("files-plots", &[]);
    let elsewhere = tmp("files-plots-elsewhere");
    let _ = std::fs::remove_dir_all(&elsewhere);
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::fs::write(elsewhere.join("time-009.png"), "unrelated").unwrap();
    std::fs::remove_dir_all(dir.join("plots")).unwrap();
    symlink(&elsewhere, dir.join("plots")).unwrap();
    let o = hivc(&["report", dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("plots: a symbolic link, refused here"),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(&elsewhere).unwrap().flatten().collect();
    assert_eq!(left.len(), 1, "nothing written into the link's target");
    assert_eq!(
        std::fs::read_to_string(elsewhere.join("time-009.png")).unwrap(),
        "unrelated"
    );
}

#[test]
fn fifos_and_devices_are_refused_without_hanging() {
    // an EDS that is a FIFO, or /dev/zero: check refuses it at once
    let fifo = tmp("files-eds.fifo");
    let _ = std::fs::remove_file(&fifo);
    mkfifo(&fifo);
    for eds in [fifo.to_str().unwrap(), "/dev/zero"] {
        let bench = bench_with(
            "files-eds",
            &[(
                "[pdo]",
                &format!("[devices]\neds = {{ force = \"{eds}\" }}\n\n[pdo]"),
            )],
        );
        let prof = tmp("files-eds-profile.toml");
        std::fs::write(&prof, SHORT).unwrap();
        let o = bounded(&[
            "check",
            prof.to_str().unwrap(),
            "--bench",
            bench.to_str().unwrap(),
        ]);
        let err =
            String::from_utf8_lossy(&o.stderr).to_string() + &String::from_utf8_lossy(&o.stdout);
        assert!(!o.status.success(), "{eds}: {err}");
        assert!(err.contains("not a regular file"), "{eds}: {err}");
    }
    // a summary.json that is a FIFO: report and compare refuse it
    let dir = campaign("files-fifo-summary", &[]);
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    mkfifo(&dir.join("summary.json"));
    let o = bounded(&["report", dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("a FIFO, not a regular file"),
        "{err}"
    );
    let out = tmp("files-fifo-compare");
    let _ = std::fs::remove_dir_all(&out);
    let d = dir.to_str().unwrap();
    let o = bounded(&["compare", d, d, "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
}

#[test]
fn merge_refuses_a_shard_log_that_is_a_link() {
    let profile = format!(
        "{SHORT}\n[[runs]]\ndisturbance = {{ type = \"step\", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.2 }}\nmode = \"none\"\n"
    );
    let mut shards = Vec::new();
    for i in 1..=2 {
        let (o, d) = run_profile(
            &format!("files-shard-{i}"),
            &profile,
            &["--shard", &format!("{i}/2")],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        shards.push(d);
    }
    let csv = file_names(&shards[1], ".csv").remove(0);
    let v = victim("files-shard");
    std::fs::remove_file(shards[1].join(&csv)).unwrap();
    symlink(&v, shards[1].join(&csv)).unwrap();
    let out = tmp("files-merged");
    let _ = std::fs::remove_dir_all(&out);
    let o = hivc(&[
        "merge",
        "--out",
        out.to_str().unwrap(),
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("a symbolic link, refused here"), "{err}");
}

#[test]
fn a_gzip_log_cut_after_its_last_flush_is_read_to_its_last_whole_line() {
    let dir = campaign("files-gz", &["--gzip"]);
    let gz = file_names(&dir, ".csv.gz").remove(0);
    let bytes = std::fs::read(dir.join(&gz)).unwrap();
    // what a full disk leaves: the stream without its end (the last 200 bytes gone)
    std::fs::write(dir.join(&gz), &bytes[..bytes.len() - 200]).unwrap();
    report_says_a_log_was_cut(&dir);
}

/// A plain log cut exactly at a line boundary has no torn line to show it: the summary's
/// `csv_rows` (the rows the run wrote) does, and the report says so. Mutation: without the
/// count the whole-looking log is drawn as whole.
#[test]
fn a_plain_log_cut_at_a_line_boundary_is_said_by_its_row_count() {
    let dir = campaign("files-rows", &[]);
    let csv = file_names(&dir, ".csv")
        .into_iter()
        .find(|n| n.starts_with("run-"))
        .unwrap();
    let summary = json(&dir.join("summary.json"));
    let run = summary["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["csv"] == csv.as_str())
        .unwrap()
        .clone();
    let text = std::fs::read_to_string(dir.join(&csv)).unwrap();
    let lines = text.lines().count() as u64;
    assert_eq!(
        run["csv_rows"].as_u64(),
        Some(lines - 1),
        "the header is not a row"
    );
    // the last third of the rows gone, every line whole
    let keep: Vec<&str> = text.lines().take((lines * 2 / 3) as usize).collect();
    std::fs::write(dir.join(&csv), keep.join("\n") + "\n").unwrap();
    report_says_a_log_was_cut(&dir);
}

#[test]
fn tare_write_keeps_the_bench_files_mode() {
    let bench = bench_with("files-tare", &[]);
    std::fs::set_permissions(&bench, std::fs::Permissions::from_mode(0o600)).unwrap();
    let planted = bench.with_extension("toml.tare-tmp");
    let v = victim("files-tare");
    let _ = std::fs::remove_file(&planted);
    symlink(&v, &planted).unwrap();
    let o = hivc(&["tare", "--bench", bench.to_str().unwrap(), "--write"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mode = std::fs::metadata(&bench).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    assert_eq!(std::fs::read_to_string(&v).unwrap(), "precious");
    assert!(std::fs::read_to_string(&bench).unwrap().contains("[tare]"));
}

/// Figures from absurd numbers end: ±1e308, 1e-308, inf and NaN in an edited summary and
/// frequency response are left out of the axes and drawn at their edges, within seconds.
#[test]
fn figures_from_absurd_numbers_never_hang() {
    let profile = "name = \"absurd\"\n[[matrix]]\ndisturbance = \"sine\"\namplitude_mm = [1.0]\nfrequency_hz = [0.5, 2.0]\ncycles = 2\nmode = [\"none\", \"gcf1\"]\n";
    let (o, dir) = run_profile("files-absurd", profile, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let absurd = ["1e308", "-1e308", "1e-308", "-1e-308"];
    let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut k = 0;
    let edited: String = summary
        .lines()
        .map(|l| {
            let key = ["\"mean_enhancement_pct\": ", "\"peak_enhancement_pct\": "]
                .into_iter()
                .find(|key| l.contains(key));
            match key {
                Some(key) => {
                    k += 1;
                    let at = l.find(key).unwrap() + key.len();
                    let comma = if l.trim_end().ends_with(',') { "," } else { "" };
                    format!("{}{}{comma}", &l[..at], absurd[k % absurd.len()])
                }
                None => l.to_string(),
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(k >= 4, "{k} values edited");
    std::fs::write(dir.join("summary.json"), edited).unwrap();
    let fr = dir.join("frequency_response.csv");
    let text = std::fs::read_to_string(&fr).unwrap();
    let wild = ["1e308", "-inf", "NaN", "1e-308", "inf", "-1e308"];
    let mut n = 0;
    let edited: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                return l.to_string();
            }
            l.split(',')
                .map(|f| {
                    if f.parse::<f64>().is_ok() {
                        n += 1;
                        wild[n % wild.len()].to_string()
                    } else {
                        f.to_string()
                    }
                })
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    assert!(n > 4, "{n} values edited");
    // the untouched campaign's report says nothing is out of range
    let before = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(!before.contains("Out of range"), "{before}");
    std::fs::write(&fr, edited.join("\n") + "\n").unwrap();
    let o = bounded(&["report", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("plots/enhancement-mean.png").exists());
    // each figure with values it cannot place says how many, under it
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    let notes: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("Out of range: "))
        .collect();
    // the Bode figure and at least one of the bars (which edited values land on the
    // modes' bars depends on the order of the runs)
    assert!(notes.len() >= 2, "{md}");
    assert!(md.contains("## Dynamic compliance"));
    let bode_note = md.split("## Dynamic compliance").nth(1).unwrap();
    assert!(
        bode_note.contains("Out of range: 20 value(s)"),
        "{bode_note}"
    );
    assert!(
        std::fs::read_to_string(dir.join("report.html"))
            .unwrap()
            .contains("Out of range: ")
    );
}
