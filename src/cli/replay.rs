//! `replay LOG`: a run's recorded CAN log fed back to the controller cycle by cycle (the
//! recorded SYNCs set the cycles; open loop), the commands it computes now beside the ones it
//! sent then. The run's profile, bench and plant come from the campaign folder's copies of its
//! inputs; `--bench` and `--mode` change the controller, so a change can be judged on a
//! recording before it drives the rig.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use serde_json::{Value, json};

use super::args::ReplayArgs;
use super::error::CliError;
use crate::output::terminal::{say, say_err};
use crate::plan::inputs::{Prepared, Request, Source};
use crate::plan::profile::RunSpec;
use crate::replay::compare::{Comparison, compare};
use crate::replay::script::{Script, bus_of_iface, script};
use crate::replay::transport::ReplayTransport;
use crate::rt::cycle::{self, Flags, RunContext, RunResult, Sinks};

/// `replay`: exit 0 when it replayed (1 with `--identical` and a difference, or when its
/// results could not be written; 2 on bad input, nothing written).
pub fn replay(a: &ReplayArgs) -> Result<(), CliError> {
    crate::output::outdir::new_or_empty(&a.out)
        .map_err(|e| CliError::Input(format!("--out {}: {e}", a.out.display())))?;
    let dir = a
        .campaign
        .clone()
        .or_else(|| a.log.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."));
    let manifest = read_manifest(&dir)?;
    let (index, mut notes) = run_of_log(&manifest, &a.log, a.run, &dir)?;
    notes.extend(inputs_edited(&manifest, &dir));
    let p = prepare(&manifest, &dir, a.bench.as_ref(), a.bus.as_deref())?;
    let (spec, recorded_mode) = run_spec(&p, index, a.mode.as_deref())?;
    let bytes = bench_config::fsio::read(&a.log, bench_config::fsio::Kind::CanLog)
        .map_err(CliError::input)?;
    let mut log = drivers::candump::parse(&bytes);
    drop(bytes);
    if let Some(n) = recorded_frames(&manifest, index).filter(|n| *n != log.lines) {
        notes.push(format!(
            "the log has {} lines where the manifest recorded {n} frames for run {index}: it was edited or cut since",
            log.lines
        ));
    }
    let bus_of = bus_of_iface(&log, &crate::buses::open::log_interfaces(&p.cfg))
        .map_err(|e| bad_log(&a.log, e))?;
    let sc = script(&log, &bus_of, &p.cfg.nodes()).map_err(|e| bad_log(&a.log, e))?;
    let frames = log.frames.len();
    log.frames = Vec::new(); // the script holds them now
    for n in &notes {
        say_err(&format!("warning: {n}"));
    }
    let played = play(&p, &spec, sc)?;
    let found = compare(
        played.tr.script(),
        &played.tr.sent,
        &p.cfg.nodes(),
        &played.spool,
    );
    let about = About {
        log: &log,
        frames,
        index,
        name: &spec.name,
        recorded_mode: recorded_mode.name(),
        mode: spec.mode.name(),
        bench: a.bench.as_ref(),
        period_s: p.cfg.period_s(),
        notes: &notes,
    };
    let summary = summary(&about, &played, &found, &a.log, &dir);
    write_out(&a.out, &summary, &found, p.cfg.period_s())?;
    say(&words(&about, &played, &found, &a.out));
    if a.identical && !found.bit_identical {
        return Err(CliError::Aborted(
            "--identical: the controller's frames differ from the recording's".into(),
        ));
    }
    Ok(())
}

/// The run's spec, in `mode` where one is given; and the mode it was recorded in.
fn run_spec(
    p: &Prepared,
    index: usize,
    mode: Option<&str>,
) -> Result<(RunSpec, crate::rt::control::Mode), CliError> {
    let mut spec = p
        .plan
        .runs
        .iter()
        .find(|r| r.index == index)
        .cloned()
        .ok_or_else(|| CliError::Input(format!("the campaign's profile has no run {index}")))?;
    let recorded = spec.mode;
    if let Some(m) = mode {
        spec.mode = crate::rt::control::Mode::parse(m).map_err(CliError::input)?;
        crate::rt::control::Controller::new(&p.cfg.control(), spec.mode)
            .map_err(CliError::input)?;
    }
    Ok((spec, recorded))
}

/// The frames the manifest recorded for run `index`'s CAN log.
fn recorded_frames(manifest: &Value, index: usize) -> Option<u64> {
    manifest["runs"]
        .as_array()?
        .iter()
        .find(|r| r["index"].as_u64() == Some(index as u64))?["candump"]["frames"]
        .as_u64()
}

/// The campaign's copies of its inputs that differ from what the manifest recorded.
pub(crate) fn inputs_edited(manifest: &Value, dir: &Path) -> Vec<String> {
    use sha2::Digest;
    let mut notes = Vec::new();
    for i in manifest["inputs"].as_array().into_iter().flatten() {
        let (Some(copy), Some(sha)) = (i["copy"].as_str(), i["sha256"].as_str()) else {
            continue;
        };
        if !crate::output::outdir::stays_inside(copy) {
            continue;
        }
        let Ok(bytes) = bench_config::fsio::read(&dir.join(copy), bench_config::fsio::Kind::Config)
        else {
            continue; // said when it is read
        };
        let now: String = sha2::Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        if now != sha {
            notes.push(format!(
                "{copy} is not what the campaign recorded (its SHA-256 differs from the manifest's): edited since; the replay uses it as it is now"
            ));
        }
    }
    notes
}

fn bad_log(log: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::Input(format!("{}: {e}", log.display()))
}

fn read_manifest(dir: &Path) -> Result<Value, CliError> {
    let path = dir.join("manifest.json");
    let text = bench_config::fsio::read_text(&path, bench_config::fsio::Kind::Summary).map_err(
        |e| {
            CliError::Input(format!(
                "{e} (replay reads the campaign folder the log was recorded in; give it with --campaign DIR)"
            ))
        },
    )?;
    serde_json::from_str(&text)
        .map_err(|e| CliError::Input(format!("{}: not a manifest: {e}", path.display())))
}

/// The run the log belongs to: `--run`, else the manifest's run whose CAN log it is.
fn run_of_log(
    manifest: &Value,
    log: &Path,
    run: Option<usize>,
    dir: &Path,
) -> Result<(usize, Vec<String>), CliError> {
    let name = log.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let here = |p: &Path| std::fs::canonicalize(p).ok();
    let in_folder = log
        .parent()
        .and_then(here)
        .is_some_and(|p| Some(p) == here(dir));
    let named = manifest["runs"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|_| in_folder)
        .find(|r| r["candump"]["file"].as_str() == Some(name))
        .and_then(|r| r["index"].as_u64())
        .map(|i| i as usize);
    match (run, named) {
        (Some(i), Some(j)) if i != j => Err(CliError::Input(format!(
            "{}: the manifest says this is run {j}'s CAN log, not run {i}'s (leave --run out, or give run {i}'s log)",
            log.display()
        ))),
        (_, Some(j)) => Ok((j, Vec::new())),
        (Some(i), None) => Ok((
            i,
            vec![format!(
                "{} is not one of the CAN logs the manifest of {} names: it is replayed as run {i}, as --run says",
                log.display(),
                dir.display()
            )],
        )),
        (None, None) => Err(CliError::Input(format!(
            "{}: not a CAN log the manifest of {} names (run --candump writes them); give the run with --run N",
            log.display(),
            dir.display()
        ))),
    }
}

/// The campaign's inputs from its folder's copies; `bench` in place of its bench.
fn prepare(
    manifest: &Value,
    dir: &Path,
    bench: Option<&PathBuf>,
    bus: Option<&str>,
) -> Result<Prepared, CliError> {
    let copy = |role: &str| -> Result<PathBuf, CliError> {
        crate::output::inputs::kept_copy(manifest, dir, role).ok_or_else(|| {
            CliError::Input(format!(
                "{}: the manifest names no copy of its {role}",
                dir.display()
            ))
        })
    };
    let request = Request {
        profile: copy("profile")?,
        bench: Source::File(match bench {
            Some(b) => b.clone(),
            None => copy("bench")?,
        }),
        plant: Source::File(copy("plant")?),
        bus: bus.map(str::to_string),
        shard: None,
        seed: None,
        lockstep: Some(true),
    };
    crate::plan::inputs::prepare(&request).map_err(CliError::input)
}

/// The replayed run.
struct Played {
    tr: ReplayTransport,
    result: RunResult,
    spool: [drivers::devices::SpoolScale; 2],
    booted: bool,
}

/// Boots the controller on the log (where the log has its boot) and runs the loop on it.
fn play(p: &Prepared, spec: &RunSpec, sc: Script) -> Result<Played, CliError> {
    let mut tr = ReplayTransport::new(sc, p.cfg.bus_count());
    let booted = tr.script().has_boot;
    let report = if booted {
        let mut quiet = |_: &str| {};
        crate::buses::boot::boot(&p.cfg, &mut tr, &mut quiet, &|| None).map_err(|e| {
            CliError::Input(format!(
                "the boot in the log does not answer this controller's boot (a log of another bench, or a bench file with other devices or node IDs): {e}"
            ))
        })?
    } else {
        say_err(
            "warning: the log has no boot (no NMT reset before its first SYNC): the boot is not compared, and the valves' spool scaling is taken as CiA 408's default",
        );
        Default::default()
    };
    let mut spec_rt = crate::plan::spec::loop_spec(&p.cfg, spec, &p.plan.limits, true);
    spec_rt.io.spool = report.spool;
    let (mut records, drained) = rtrb::RingBuffer::new(1 << 12);
    tr.drain(drained);
    let flags = std::sync::Arc::new(Flags::default());
    tr.stop_at_end(flags.clone());
    let (writer_failed, panicked) = (AtomicBool::new(false), AtomicBool::new(false));
    let ctx = RunContext {
        spec: &spec_rt,
        flags: &flags,
        writer_failed: &writer_failed,
        panicked: &panicked,
    };
    let sinks = Sinks {
        records: &mut records,
        status: None,
    };
    let result = cycle::run(&ctx, &mut tr, sinks);
    Ok(Played {
        tr,
        result,
        spool: report.spool,
        booted,
    })
}

/// What the summary and the words say of the run.
struct About<'a> {
    log: &'a drivers::candump::Log,
    frames: usize,
    index: usize,
    name: &'a str,
    recorded_mode: &'a str,
    mode: &'a str,
    bench: Option<&'a PathBuf>,
    period_s: f64,
    notes: &'a [String],
}

/// The replayed run's own trip: one after the log's end is the end of the recording (the
/// replay asked it to stop there), not the controller's.
fn own_trip(p: &Played) -> Option<crate::rt::trip::Trip> {
    let t = p.result.ending.trip?;
    match p.tr.log_ended_at_cycle {
        Some(end) if t.cycle >= end => None,
        _ => Some(t),
    }
}

fn summary(a: &About, p: &Played, c: &Comparison, log: &Path, dir: &Path) -> Value {
    let skipped: Vec<Value> = a
        .log
        .skipped
        .iter()
        .map(|s| json!({"reason": s.reason.to_string(), "lines": s.count, "first_line": s.first_line}))
        .collect();
    let trip = own_trip(p).map(
        |t| json!({"cycle": t.cycle, "time_s": t.cycle as f64 * a.period_s, "what": t.to_string()}),
    );
    json!({
        "log": log.display().to_string(),
        "campaign": dir.display().to_string(),
        "run": {"index": a.index, "name": a.name},
        "mode_recorded": a.recorded_mode,
        "mode_replayed": a.mode,
        "bench": a.bench.map_or("the campaign's (inputs/bench.toml)".to_string(), |b| b.display().to_string()),
        "notes": a.notes,
        "log_read": {
            "lines": a.log.lines,
            "frames": a.frames,
            "skipped": skipped,
            "cut_line": a.log.cut_line,
        },
        "boot_replayed": p.booted,
        "unusable": p.tr.script().unusable,
        "received_frames_unread": p.tr.unread,
        "log_ended_at_cycle": p.tr.log_ended_at_cycle,
        "frames_sent_past_the_log": p.tr.sent_past_end,
        "replayed_outcome": if trip.is_none() && p.tr.log_ended_at_cycle.is_some() { json!("log_ended") } else { json!(p.result.outcome) },
        "replayed_trip": trip,
        "replayed_cycles": p.result.cycles,
        "comparison": c,
    })
}

/// The lines on the terminal.
fn words(a: &About, p: &Played, c: &Comparison, out: &Path) -> String {
    let mut s = format!(
        "replay of run {} ({}), mode {}{}: {} frames in {} lines",
        a.index,
        a.name,
        a.mode,
        if a.mode != a.recorded_mode {
            format!(" (recorded: {})", a.recorded_mode)
        } else {
            String::new()
        },
        a.frames,
        a.log.lines
    );
    if a.log.skipped_lines() > 0 {
        let why: Vec<String> = a
            .log
            .skipped
            .iter()
            .map(|k| format!("{} {} (first: line {})", k.count, k.reason, k.first_line))
            .collect();
        s += &format!("; lines not frames: {}", why.join(", "));
    }
    if let Some(l) = a.log.cut_line {
        s += &format!("; the log is cut in line {l} (read up to the last whole line)");
    }
    s + &log_words(p) + &outcome_words(p, c) + &format!("\n{}\n", out.display())
}

/// What of the log could not be used as recorded.
fn log_words(p: &Played) -> String {
    let u = p.tr.script().unusable;
    let mut s = String::new();
    if let Some(b) = u.sync_break {
        s += &format!(
            "; the SYNC counter breaks after cycle {} (log line {}: {} follows {}; frames missing, repeated or out of order): replayed up to there, the {} lines after it are not",
            b.after_cycle, b.line, b.counter_at, b.counter_before, u.lines_after_break
        );
    }
    if u.cut_cycle_left_out {
        s += "; its last cycle, cut, is left out";
    }
    for (n, what) in [
        (u.unknown_ids, "frames with IDs of no device of this bench"),
        (
            u.second_master,
            "frames of a second master (SYNC or valve command)",
        ),
        (
            u.other_interfaces,
            "frames on interfaces the bench does not have (not used)",
        ),
        (
            p.tr.unread,
            "received frames the controller never asked for",
        ),
    ] {
        if n > 0 {
            s += &format!("; {n} {what}");
        }
    }
    s
}

/// What the comparison found, and how the replayed run ended.
fn outcome_words(p: &Played, c: &Comparison) -> String {
    let boot = if p.booted {
        format!(
            "{} of {} boot frames the same",
            c.boot.recorded - c.boot.differing.min(c.boot.recorded),
            c.boot.recorded
        )
    } else {
        "no boot in the log".to_string()
    };
    let mut s = format!(
        "\n{} of {} cycles identical ({boot}); ",
        c.cycles_identical, c.cycles_recorded
    );
    s += &if c.bit_identical {
        "every frame the controller sent is the recorded bytes".to_string()
    } else {
        let first = match c.first_difference {
            Some((cycle, line)) => format!("first difference in cycle {cycle} (log line {line})"),
            None => "the cycles are the same, the boot differs".to_string(),
        };
        format!(
            "{first}; command difference max {:.4} / {:.4} V, rms {:.4} / {:.4} V (tested / disturbance valve)",
            c.max_abs_du_v[0], c.max_abs_du_v[1], c.rms_du_v[0], c.rms_du_v[1]
        )
    };
    if let Some(t) = own_trip(p) {
        s += &format!(
            "\nthe replayed controller stopped at cycle {}: {t}",
            t.cycle
        );
    }
    if let Some(end) = p.tr.log_ended_at_cycle {
        s += &format!(
            "\nthe log ends before the run does: the controller was stopped at cycle {end} ({} frames sent after the log's last cycle, not compared)",
            p.tr.sent_past_end
        );
    }
    s
}

/// replay.csv (per cycle), the figure, then replay.json (the result: last, so that a replay
/// cut short leaves no summary that looks whole); what was written is taken back on a
/// failure.
fn write_out(out: &Path, summary: &Value, c: &Comparison, period_s: f64) -> Result<(), CliError> {
    let fail = |e: &dyn std::fmt::Display| {
        CliError::Aborted(format!("cannot write the replay's results: {e}"))
    };
    let made = std::fs::symlink_metadata(out).is_err();
    bench_config::fsio::create_dirs(out).map_err(|e| fail(&e))?;
    let undo = || {
        for f in ["replay.csv", "replay.svg", "replay.png", "replay.json"] {
            let _ = std::fs::remove_file(out.join(f));
        }
        if made {
            let _ = std::fs::remove_dir(out);
        }
    };
    let text = serde_json::to_string_pretty(summary).map_err(|e| fail(&e))? + "\n";
    let written =
        bench_config::fsio::write_atomic(&out.join("replay.csv"), &per_cycle_csv(c, period_s))
            .map_err(|e| fail(&e))
            .and_then(|()| {
                crate::replay::plot::write(&out.join("replay"), c, period_s).map_err(|e| fail(&e))
            })
            .and_then(|()| {
                bench_config::fsio::write_atomic(&out.join("replay.json"), text.as_bytes())
                    .map_err(|e| fail(&e))
            });
    if written.is_err() {
        undo();
    }
    written
}
/// One row per cycle: the commands as recorded and as replayed.
fn per_cycle_csv(c: &Comparison, period_s: f64) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let _ = w.write_record([
        "cycle",
        "time_s",
        "identical",
        "u_t_recorded_v",
        "u_t_replayed_v",
        "du_t_v",
        "u_d_recorded_v",
        "u_d_replayed_v",
        "du_d_v",
        "control_t_recorded",
        "control_t_replayed",
        "control_d_recorded",
        "control_d_replayed",
    ]);
    let v = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.6}"));
    let cw = |x: Option<u16>| x.map_or(String::new(), |x| format!("0x{x:04X}"));
    for d in &c.per_cycle {
        let (rt, nt) = (d.recorded[0], d.replayed[0]);
        let (rd, nd) = (d.recorded[1], d.replayed[1]);
        let _ = w.write_record([
            d.cycle.to_string(),
            format!("{:.6}", d.cycle as f64 * period_s),
            u8::from(d.identical).to_string(),
            v(rt.map(|c| c.spool_v)),
            v(nt.map(|c| c.spool_v)),
            v(d.du_v(0)),
            v(rd.map(|c| c.spool_v)),
            v(nd.map(|c| c.spool_v)),
            v(d.du_v(1)),
            cw(rt.map(|c| c.control_word)),
            cw(nt.map(|c| c.control_word)),
            cw(rd.map(|c| c.control_word)),
            cw(nd.map(|c| c.control_word)),
        ]);
    }
    w.into_inner().unwrap_or_default()
}
