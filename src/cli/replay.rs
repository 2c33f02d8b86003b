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

/// `replay`: exit 0 when it replayed (1 with `--identical` and a difference, 2 on bad input).
pub fn replay(a: &ReplayArgs) -> Result<(), CliError> {
    crate::output::outdir::new_or_empty(&a.out)
        .map_err(|e| CliError::Input(format!("--out {}: {e}", a.out.display())))?;
    let dir = a
        .campaign
        .clone()
        .or_else(|| a.log.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."));
    let manifest = read_manifest(&dir)?;
    let index = run_of_log(&manifest, &a.log, a.run, &dir)?;
    let p = prepare(&manifest, &dir, a.bench.as_ref())?;
    let mut spec = p
        .plan
        .runs
        .iter()
        .find(|r| r.index == index)
        .cloned()
        .ok_or_else(|| CliError::Input(format!("the campaign's profile has no run {index}")))?;
    let recorded_mode = spec.mode;
    if let Some(m) = &a.mode {
        spec.mode = crate::rt::control::Mode::parse(m).map_err(CliError::input)?;
        crate::rt::control::Controller::new(&p.cfg.control(), spec.mode)
            .map_err(CliError::input)?;
    }
    let bytes = bench_config::fsio::read(&a.log, bench_config::fsio::Kind::CanLog)
        .map_err(CliError::input)?;
    let log = drivers::candump::parse(&bytes);
    let bus_of = bus_of_iface(&log, &bench_ifaces(&p)).map_err(|e| bad_log(&a.log, e))?;
    let sc = script(&log, &bus_of, &p.cfg.nodes()).map_err(|e| bad_log(&a.log, e))?;
    let played = play(&p, &spec, sc)?;
    let found = compare(
        played.tr.script(),
        &played.tr.sent,
        &p.cfg.nodes(),
        &played.spool,
    );
    let about = About {
        log: &log,
        index,
        name: &spec.name,
        recorded_mode: recorded_mode.name(),
        mode: spec.mode.name(),
        bench: a.bench.as_ref(),
        period_s: p.cfg.period_s(),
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
) -> Result<usize, CliError> {
    if let Some(i) = run {
        return Ok(i);
    }
    let name = log.file_name().and_then(|n| n.to_str()).unwrap_or("");
    manifest["runs"]
        .as_array()
        .into_iter()
        .flatten()
        .find(|r| r["candump"]["file"].as_str() == Some(name))
        .and_then(|r| r["index"].as_u64())
        .map(|i| i as usize)
        .ok_or_else(|| {
            CliError::Input(format!(
                "{}: not a CAN log the manifest of {} names (run --candump writes them); give the run with --run N",
                log.display(),
                dir.display()
            ))
        })
}

/// The campaign's inputs from its folder's copies; `bench` in place of its bench.
fn prepare(manifest: &Value, dir: &Path, bench: Option<&PathBuf>) -> Result<Prepared, CliError> {
    let copy = |role: &str| -> Result<PathBuf, CliError> {
        manifest["inputs"]
            .as_array()
            .and_then(|v| v.iter().find(|i| i["role"] == role))
            .and_then(|i| i["copy"].as_str())
            .filter(|c| crate::output::outdir::stays_inside(c))
            .map(|c| dir.join(c))
            .ok_or_else(|| {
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
        bus: None,
        shard: None,
        seed: None,
        lockstep: Some(true),
    };
    crate::plan::inputs::prepare(&request).map_err(CliError::input)
}

/// The interface names the bench's logs carry (`sim0`, `sim1` in process).
fn bench_ifaces(p: &Prepared) -> Vec<String> {
    if p.cfg.is_sim() {
        (0..p.cfg.bus_count()).map(|b| format!("sim{b}")).collect()
    } else {
        p.cfg.bus().interfaces.clone()
    }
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
                "the boot in the log does not answer this controller's boot: {e} (a log of another bench, or a bench file with other devices)"
            ))
        })?
    } else {
        say_err(
            "warning: the log has no boot (no NMT reset before its first SYNC): the valves' spool scaling is taken as CiA 408's default",
        );
        Default::default()
    };
    let mut spec_rt = crate::plan::spec::loop_spec(&p.cfg, spec, &p.plan.limits, true);
    spec_rt.io.spool = report.spool;
    let (mut records, drained) = rtrb::RingBuffer::new(1 << 12);
    tr.drain(drained);
    let (flags, writer_failed, panicked) = (
        Flags::default(),
        AtomicBool::new(false),
        AtomicBool::new(false),
    );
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
    index: usize,
    name: &'a str,
    recorded_mode: &'a str,
    mode: &'a str,
    bench: Option<&'a PathBuf>,
    period_s: f64,
}

fn summary(a: &About, p: &Played, c: &Comparison, log: &Path, dir: &Path) -> Value {
    let skipped: Vec<Value> = a
        .log
        .skipped
        .iter()
        .map(|s| json!({"reason": s.reason.to_string(), "lines": s.count, "first_line": s.first_line}))
        .collect();
    json!({
        "log": log.display().to_string(),
        "campaign": dir.display().to_string(),
        "run": {"index": a.index, "name": a.name},
        "mode_recorded": a.recorded_mode,
        "mode_replayed": a.mode,
        "bench": a.bench.map_or("the campaign's (inputs/bench.toml)".to_string(), |b| b.display().to_string()),
        "log_read": {
            "lines": a.log.lines,
            "frames": a.log.frames.len(),
            "skipped": skipped,
            "cut_line": a.log.cut_line,
        },
        "boot_replayed": p.booted,
        "unusable": p.tr.script().unusable,
        "received_frames_unread": p.tr.unread,
        "frames_sent_past_the_log": p.tr.sent_past_end,
        "replayed_outcome": p.result.outcome,
        "replayed_trip": p.result.ending.trip.map(|t| json!({"cycle": t.cycle, "time_s": t.cycle as f64 * a.period_s, "what": t.to_string()})),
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
        a.log.frames.len(),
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
    let u = p.tr.script().unusable;
    if let Some((cycle, line)) = u.first_gap {
        s += &format!(
            "; frames missing after cycle {cycle} (log line {line}): {} cycles in {} gaps (the controller then rejects TPDOs whose SYNC echo is not its own cycle's)",
            u.cycles_missing, u.gaps
        );
    }
    for (n, what) in [
        (u.unknown_ids, "frames with IDs of no device of this bench"),
        (
            u.second_master,
            "frames of a second master (SYNC or valve command)",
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
    s + &outcome_words(p, c) + &format!("\n{}\n", out.display())
}

/// What the comparison found, and how the replayed run ended.
fn outcome_words(p: &Played, c: &Comparison) -> String {
    let mut s = format!(
        "\n{} of {} cycles identical ({} of {} boot frames); ",
        c.cycles_identical,
        c.cycles_recorded,
        c.boot.recorded - c.boot.differing.min(c.boot.recorded),
        c.boot.recorded
    );
    s += &if c.bit_identical {
        "every frame the controller sent is the recorded bytes".to_string()
    } else {
        format!(
            "first difference in cycle {} (log line {}); command difference max {:.4} / {:.4} V, rms {:.4} / {:.4} V (tested / disturbance valve)",
            c.first_difference.map_or(0, |d| d.0),
            c.first_difference.map_or(0, |d| d.1),
            c.max_abs_du_v[0],
            c.max_abs_du_v[1],
            c.rms_du_v[0],
            c.rms_du_v[1]
        )
    };
    if let Some(t) = p.result.ending.trip {
        s += &format!(
            "\nthe replayed controller stopped at cycle {}: {t}",
            t.cycle
        );
    }
    if p.tr.sent_past_end > 0 {
        s += &format!(
            "\nthe controller went on past the log's end ({} frames sent after it)",
            p.tr.sent_past_end
        );
    }
    s
}

/// replay.json, replay.csv (per cycle) and the figure.
fn write_out(out: &Path, summary: &Value, c: &Comparison, period_s: f64) -> Result<(), CliError> {
    let fail = |e: &dyn std::fmt::Display| CliError::Aborted(format!("{}: {e}", out.display()));
    bench_config::fsio::create_dirs(out).map_err(|e| fail(&e))?;
    let text = serde_json::to_string_pretty(summary).map_err(|e| fail(&e))? + "\n";
    bench_config::fsio::write_atomic(&out.join("replay.json"), text.as_bytes())
        .map_err(|e| fail(&e))?;
    bench_config::fsio::write_atomic(&out.join("replay.csv"), &per_cycle_csv(c, period_s))
        .map_err(|e| fail(&e))?;
    crate::replay::plot::write(&out.join("replay"), c, period_s).map_err(|e| fail(&e))?;
    Ok(())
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
