//! Layout tests on ratatui's TestBackend, driven by a scripted telemetry sequence.

use ratatui::Terminal;
use ratatui::backend::TestBackend;

use super::state::TuiState;
use super::view;
use crate::analysis::metrics::RunMetrics;
use crate::campaign::telemetry::TuiMsg;
use crate::output::summary::{Baseline, LoopStats, SummaryEntry};
use crate::rt::control::Mode;
use crate::rt::cycle::{Flags, Outcome};

const PROFILE: &str = r#"
name = "tui-test"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0, 2.0]
frequency_hz = [0.5]
duration_s = 4.0
mode = ["none", "gcf1", "compound"]
[[paper]]
disturbance = "sine"
amplitude_mm = 1.0
frequency_hz = 0.5
mode = "compound"
mean_pct = 74.4
peak_pct = 78.3
"#;

fn state() -> TuiState {
    let cfg = bench_config::BenchConfig::shipped();
    let plan = crate::plan::profile::parse(PROFILE, std::path::Path::new("t.toml"), &cfg).unwrap();
    TuiState::new(&plan, &cfg)
}

fn entry(index: usize, mode: Mode, mean: f64, peak: f64) -> TuiMsg {
    TuiMsg::RunFinished(Box::new(SummaryEntry {
        index,
        name: format!("run{index}"),
        disturbance: "sine".into(),
        disturbance_label: "sine-1mm-0.5hz".into(),
        condition_sha256: String::new(),
        amplitude_mm: Some(1.0),
        frequency_hz: Some(0.5),
        mode,
        repetition: 0,
        plant_overrides: Default::default(),
        force_setpoint_n: crate::rt::reference::ForceSetpoint::Constant(0.0),
        outcome: Outcome::Completed,
        valid: true,
        invalid: None,
        reason: None,
        mean_abs_error_n: Some(mean),
        peak_abs_error_n: Some(peak),
        tail_pp_n: None,
        compliance: None,
        response: None,
        validity_text: String::new(),
        window_s: [0.0, 1.0],
        window_samples: 1,
        baseline: Baseline::Missing,
        mean_enhancement_pct: None,
        peak_enhancement_pct: None,
        paper_mean_pct: None,
        paper_peak_pct: None,
        csv: None,
        csv_rows: None,
        loop_stats: LoopStats {
            cycles: 0,
            lateness_us: Default::default(),
            compute_us: Default::default(),
            overruns: 0,
            missed_periods: 0,
            missing_frames: Default::default(),
            late_frames: Default::default(),
            rejected_frames: Default::default(),
            send_errors: [0; 2],
            bus: Vec::new(),
            cycles_detection_to_safe_command: None,
            cycles_detection_to_nmt_stop: None,
        },
    }))
}

fn screen(s: &TuiState, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| view::draw(f, s)).unwrap();
    let buf = t.backend().buffer().clone();
    (0..h)
        .map(|y| {
            (0..w)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
                + "\n"
        })
        .collect()
}

/// A real-time status snapshot at `cycle` with nothing to report but the phase and hold.
fn status(
    cycle: u64,
    phase: crate::rt::record::Phase,
    holding: bool,
) -> crate::rt::record::StatusSnapshot {
    crate::rt::record::StatusSnapshot {
        cycle,
        phase,
        holding,
        lockstep: false,
        rate_hz: 1000.0,
        lateness: Default::default(),
        compute: Default::default(),
        overruns: 0,
        buses: 2,
        bus: [drivers::BusCounters::default(); 2],
        bus_state: [drivers::BusState::ErrorActive; 2],
        rejected: Default::default(),
        valve_state: [None; 2],
        nmt: drivers::nodes::PerDevice::splat(None),
        heartbeat_age_cycles: drivers::nodes::PerDevice::splat(0),
        limit_tripped: None,
        trip: None,
    }
}

fn sample(cycle: u64, err: f64) -> TuiMsg {
    let rec = crate::rt::record::CycleRecord {
        cycle,
        time_s: cycle as f64 * 1e-3,
        phase: crate::rt::record::Phase::Disturbance,
        window: true,
        force_ref_n: 0.0,
        force_n: -err,
        force_error_n: err,
        x_d_ref_m: 1e-3,
        x_d_m: 0.9e-3,
        x_t_m: -0.9e-3,
        p_a_t_pa: 5e6,
        p_b_t_pa: 5e6,
        p_a_d_pa: 5e6,
        p_b_d_pa: 5e6,
        p_s_pa: 1e7,
        u_t_v: 0.01,
        u_d_v: 0.02,
        u_pid_v: 0.01,
        u_cf1_v: 0.0,
        u_cf2_v: 0.0,
        u_ff_v: 0.0,
        kp_gain: 0.25,
        k_adapt_pa: 0.0,
        lateness_us: 0.0,
        limit_tripped: None,
        missing_frames: 0,
        missed_periods: 0,
    };
    TuiMsg::Sample {
        rec,
        running: RunMetrics {
            mean_abs_error_n: err,
            peak_abs_error_n: err * 2.0,
            samples: cycle,
            tail_pp_n: 0.0,
            compliance: None,
            oscillation: None,
            oscillation_rms_n: None,
        },
    }
}

#[test]
fn the_ratio_table_fills_in_as_runs_complete() {
    let mut s = state();
    s.started = true;
    let before = screen(&s, 100, 30);
    assert!(before.contains("condition"), "{before}");
    assert!(before.contains("sine-1mm-0.5hz"));
    assert!(
        before.contains("(74.4/78.3)"),
        "paper values beside ours:\n{before}"
    );
    assert!(!before.contains("75.0/75.0"));
    s.apply(TuiMsg::RunStarted {
        index: 1,
        expected_s: 5.0,
    });
    s.apply(entry(1, Mode::None, 100.0, 200.0));
    s.apply(TuiMsg::RunStarted {
        index: 2,
        expected_s: 5.0,
    });
    let before_window = screen(&s, 100, 30);
    assert!(
        before_window.contains("|e| from the window on") && !before_window.contains("running |e|"),
        "no |e| 0.0 before anything was measured:\n{before_window}"
    );
    s.apply(sample(500, 40.0));
    let mid = screen(&s, 100, 30);
    assert!(
        mid.contains("running |e| mean 40.0 N peak 80.0 N  vs none 60.0 % / 60.0 %"),
        "{mid}"
    );
    s.apply(entry(2, Mode::Gcf1, 40.0, 80.0));
    s.apply(entry(3, Mode::Compound, 25.0, 50.0));
    let after = screen(&s, 100, 30);
    assert!(after.contains("60.0/60.0"), "{after}");
    assert!(after.contains("75.0/75.0 (74.4/78.3)"), "{after}");
}

/// The header shows bench time done of planned and the ETA at the pace so far.
#[test]
fn progress_counts_finished_runs_and_the_live_one() {
    let mut s = state();
    let p0 = s.progress();
    assert_eq!(p0.bench_done_s, 0.0);
    assert_eq!(p0.eta_s, None);
    let per_run = s.queue[0].planned_s;
    assert!(
        per_run > 4.0,
        "a 4 s sine plus ramps and settling: {per_run}"
    );
    let total = p0.bench_total_s;
    assert!((total - 6.0 * per_run).abs() < 1e-9);
    s.started = true;
    s.apply(TuiMsg::RunStarted {
        index: 1,
        expected_s: per_run,
    });
    s.apply(sample((per_run * 1e3).round() as u64, 10.0)); // run 1's last cycle
    s.apply(entry(1, Mode::None, 100.0, 200.0));
    s.apply(TuiMsg::RunStarted {
        index: 2,
        expected_s: per_run,
    });
    s.apply(sample(500, 40.0)); // t = 0.5 s into run 2
    s.wall_s = 2.0 * (per_run + 0.5);
    let p = s.progress();
    assert!((p.bench_done_s - (per_run + 0.5)).abs() < 1e-6);
    let eta = p.eta_s.unwrap();
    assert!((eta - 2.0 * (total - per_run - 0.5)).abs() < 1e-3, "{eta}");
    let head = screen(&s, 140, 30);
    assert!(
        head.contains(&format!("bench {:.0}/{:.0} s", per_run + 0.5, total)),
        "{head}"
    );
    assert!(head.contains("ETA "), "{head}");
}

/// A run skipped 0.5 s in played 0.5 s: the rest of its planned time is off what is left,
/// not bench time played in no wall time (the ETA once fell as if the campaign had sped up).
#[test]
fn a_skipped_run_counts_only_what_it_played_for_the_pace() {
    let mut s = state();
    let per_run = s.queue[0].planned_s;
    let total = s.progress().bench_total_s;
    s.started = true;
    s.apply(TuiMsg::RunStarted {
        index: 1,
        expected_s: per_run,
    });
    s.apply(sample(500, 40.0));
    s.finish_run(1, Outcome::Skipped, false, None);
    s.wall_s = 1.0; // 0.5 bench s in 1 wall s: half real time
    let p = s.progress();
    assert!((p.bench_done_s - per_run).abs() < 1e-9, "{p:?}");
    let eta = p.eta_s.unwrap();
    assert!((eta - 2.0 * (total - per_run)).abs() < 1e-6, "{eta}");
}

#[test]
fn the_e_stop_banner_appears() {
    let mut s = state();
    let req = Flags::default();
    s.started = true;
    assert!(
        !screen(&s, 80, 24)
            .lines()
            .nth(1)
            .unwrap()
            .contains("E-STOP")
    );
    assert_eq!(
        super::app::on_key(&mut s, ratatui::crossterm::event::KeyCode::Char('e'), &req),
        super::app::KeyAction::None
    );
    assert!(
        req.estop.load(std::sync::atomic::Ordering::Relaxed),
        "the request reaches the loop"
    );
    let scr = screen(&s, 80, 24);
    assert!(
        scr.lines()
            .nth(1)
            .unwrap()
            .contains("E-STOP: valves fail-safe"),
        "{scr}"
    );
    s.apply(TuiMsg::CampaignDone {
        completed: false,
        reason: Some(crate::output::manifest::CampaignReason::RunAborted {
            index: 2,
            name: "x".into(),
            trip: Some(crate::rt::trip::Trip::new(
                crate::rt::trip::Cause::Estop(crate::rt::trip::Requester::Operator),
                bench_config::Action::Estop,
                9,
            )),
            injected: None,
        }),
        out: "/tmp/o".into(),
    });
    assert!(
        screen(&s, 80, 24)
            .lines()
            .nth(1)
            .unwrap()
            .contains("E-STOP")
    );
}

#[test]
fn a_small_terminal_still_shows_the_ratios_and_the_panels() {
    let mut s = state();
    s.started = true;
    s.apply(entry(1, Mode::None, 100.0, 200.0));
    s.apply(entry(3, Mode::Compound, 25.0, 50.0));
    let scr = screen(&s, 80, 24);
    assert!(scr.contains("compound"), "{scr}");
    // the header keeps the ETA and the run, dropping the badge first
    assert!(scr.lines().next().unwrap().contains("ETA"), "{scr}");
    assert!(
        scr.contains("75/75 (74/78)"),
        "compact cells on 80 columns:\n{scr}"
    );
    for panel in [" loop ", " bus ", " devices ", " runs "] {
        assert!(scr.contains(panel), "{panel} missing:\n{scr}");
    }
    assert!(
        scr.lines().last().unwrap().contains("space"),
        "the help line"
    );
}

#[test]
fn keys_hold_skip_and_confirm_quit_while_live() {
    let req = Flags::default();
    use ratatui::crossterm::event::KeyCode;
    use std::sync::atomic::Ordering;
    let mut s = state();
    assert_eq!(
        super::app::on_key(&mut s, KeyCode::Char(' '), &req),
        super::app::KeyAction::Start
    );
    assert!(s.live());
    assert_eq!(
        super::app::on_key(&mut s, KeyCode::Char('q'), &req),
        super::app::KeyAction::None
    );
    assert!(s.confirm_quit);
    assert!(screen(&s, 80, 24).contains("safe stop and quit? y / n"));
    assert_eq!(
        super::app::on_key(&mut s, KeyCode::Char('n'), &req),
        super::app::KeyAction::None,
        "n cancels the quit"
    );
    assert!(!s.confirm_quit);
    assert!(
        !req.stop.load(Ordering::Relaxed),
        "cancelling the quit stops nothing"
    );
    super::app::on_key(&mut s, KeyCode::Char(' '), &req);
    assert!(req.hold.load(Ordering::Relaxed), "space holds while live");
    super::app::on_key(&mut s, KeyCode::Char(' '), &req);
    assert!(!req.hold.load(Ordering::Relaxed), "and releases");
    super::app::on_key(&mut s, KeyCode::Char('n'), &req);
    assert!(req.skip.load(Ordering::Relaxed), "n skips the run");
    s.done = Some((true, None, "/tmp".into()));
    assert_eq!(
        super::app::on_key(&mut s, KeyCode::Char('q'), &req),
        super::app::KeyAction::Quit
    );
    assert!(
        !req.stop.load(Ordering::Relaxed),
        "quitting after the campaign needs no stop"
    );
}

#[test]
fn the_bus_panel_shows_frames_per_second_and_the_measured_load() {
    let mut s = state();
    s.started = true;
    let snap = |cycle: u64, frames: u64, bits: u64| crate::rt::record::StatusSnapshot {
        bus: [drivers::BusCounters {
            rx_frames: frames,
            bits,
            ..Default::default()
        }; 2],
        ..status(cycle, crate::rt::record::Phase::Disturbance, false)
    };
    s.apply(TuiMsg::Status(snap(1000, 0, 0)));
    // 1 s later: 5000 frames and 548 000 bits on a 1 Mbit/s bus
    s.apply(TuiMsg::Status(snap(2000, 5000, 548_000)));
    let scr = screen(&s, 80, 24);
    assert!(scr.contains("b0 5kf/s 55%"), "{scr}");
}

/// The issue's list, as seen at 80×24: every key in the footer (no stray colon), the `?` box
/// whole and closed by Esc, legends and a time axis, the devices panel in words, run names
/// that tell the runs apart, the limits panel, and NMT stop shown after an e-stop.
#[test]
fn the_operator_screen_reads_whole_at_80_by_24() {
    use ratatui::crossterm::event::KeyCode;
    let mut s = state();
    let req = Flags::default();
    s.started = true;
    s.apply(TuiMsg::RunStarted {
        index: 1,
        expected_s: 4.0,
    });
    let mut snap = crate::rt::record::StatusSnapshot {
        cycle: 100,
        phase: crate::rt::record::Phase::Disturbance,
        holding: false,
        lockstep: true,
        rate_hz: 1000.0,
        lateness: Default::default(),
        compute: Default::default(),
        overruns: 0,
        buses: 2,
        bus: Default::default(),
        bus_state: [
            drivers::BusState::ErrorActive,
            drivers::BusState::ErrorPassive,
        ],
        rejected: Default::default(),
        valve_state: [Some(drivers::devices::ValveState::Disabled); 2],
        nmt: drivers::nodes::PerDevice::splat(Some(drivers::canopen::NmtState::Operational)),
        heartbeat_age_cycles: drivers::nodes::PerDevice::splat(0),
        limit_tripped: None,
        trip: None,
    };
    s.apply(TuiMsg::Status(snap));
    for k in 0..200 {
        s.apply(sample(k, 12.0 + k as f64 * 0.01));
    }
    let scr = screen(&s, 80, 24);
    let footer = scr.lines().nth(23).unwrap();
    for k in [" space ", " n ", " e ", " q ", " +/- ", " c ", " ? "] {
        assert!(footer.contains(k), "footer lacks `{k}`: {footer}");
    }
    assert!(!footer.contains("E-STOP:"), "{footer}");
    assert!(scr.contains("valvT  disabled 0.0s"), "{scr}");
    assert!(scr.contains("b1 passive"), "the bus state is shown: {scr}");
    assert!(scr.contains("supply oper     0.0s"), "{scr}");
    assert!(scr.contains("force  oper"), "{scr}");
    assert!(scr.contains("pCh  5M/10.5M"), "{scr}");
    // the runs of one condition and of two amplitudes read apart
    assert!(scr.contains("1mm-0.5hz-none"), "{scr}");
    assert!(scr.contains("2mm-0.5hz-none"), "{scr}");
    assert!(scr.contains("1mm-0.5hz-gcf1"), "{scr}");
    // limits: value against bound
    assert!(scr.contains("F    14/8k"), "{scr}");
    assert!(scr.contains("pS   10M/<7M"), "{scr}");
    // charts with legend and time axis
    s.charts_on_small = true;
    let charts = screen(&s, 120, 50);
    assert!(
        charts.contains("set-point") && charts.contains("measured"),
        "{charts}"
    );
    assert!(charts.contains(" s"), "{charts}");
    // at 80×24 the charts take the screen: the force and its error, tall enough to read
    let small = screen(&s, 80, 24);
    let head = small.lines().next().unwrap();
    assert!(head.contains("ETA") && head.contains("run 1/6"), "{head}");
    assert!(
        small.contains("force N") && small.contains("force error N"),
        "{small}"
    );
    assert!(!small.contains("valve commands"), "{small}");
    let rows_of = |title: &str| {
        let lines: Vec<&str> = small.lines().collect();
        let top = lines.iter().position(|l| l.contains(title)).unwrap();
        lines[top + 1..]
            .iter()
            .take_while(|l| !l.starts_with('└'))
            .count()
    };
    assert!(
        rows_of("force N") >= 6 && rows_of("force error N") >= 6,
        "{small}"
    );
    s.charts_on_small = false;
    // the help box: every line whole, Esc closes it
    super::app::on_key(&mut s, KeyCode::Char('?'), &req);
    let help = screen(&s, 80, 24);
    assert!(
        help.contains("start / hold (freeze the disturbance, keep the force loop)"),
        "{help}"
    );
    assert!(help.contains("this help (Esc or ? closes it)"), "{help}");
    super::app::on_key(&mut s, KeyCode::Esc, &req);
    assert!(!screen(&s, 80, 24).contains("keys (Esc closes)"));
    // after an e-stop the devices are shown stopped, not as they were
    super::app::on_key(&mut s, KeyCode::Char('e'), &req);
    snap.cycle = 300;
    s.apply(TuiMsg::Status(snap));
    let after = screen(&s, 80, 24);
    assert!(after.contains("force  stopped"), "{after}");
    assert!(!after.contains("force  oper"), "{after}");
}

/// A hold shows how long it has lasted and what happens at timeouts.max_hold_s; after a held
/// run the screen asks (wrapped, not cut at 80 columns) and its keys answer the campaign.
#[test]
fn a_hold_counts_up_and_the_question_after_it_is_answered_by_keys() {
    use crate::rt::cycle::AfterHold;
    use ratatui::crossterm::event::KeyCode;
    let req = Flags::default();
    let mut s = state();
    s.started = true;
    s.apply(TuiMsg::RunStarted {
        index: 1,
        expected_s: 5.0,
    });
    let snap = |cycle: u64, holding: bool| status(cycle, crate::rt::record::Phase::Hold, holding);
    s.apply(TuiMsg::Status(snap(1000, true)));
    s.apply(TuiMsg::Status(snap(4250, true)));
    let scr = screen(&s, 120, 40);
    assert!(
        scr.contains("HOLD 3.2 of 10 s: then the run ends (invalid) and the campaign waits"),
        "{scr}"
    );
    s.apply(TuiMsg::WaitingAfterHold {
        held_index: 1,
        held_name: "sine-1mm-0.5hz-none".into(),
        held_s: 10.0,
        next_index: 2,
        next_name: "sine-1mm-0.5hz-compound".into(),
    });
    let scr = screen(&s, 80, 24);
    let joined: String = scr.lines().map(str::trim_end).collect::<Vec<_>>().join(" ");
    for part in [
        "HELD: run 1 (sine-1mm-0.5hz-none) ended after 10.0 s of hold by the operator",
        "space: continue with run 2 (sine-1mm-0.5hz-compound)",
        "n: skip it",
        "q: quit",
    ] {
        assert!(joined.contains(part), "{part}: {scr}");
    }
    // space while the campaign waits continues (no hold, no start)
    super::app::on_key(&mut s, KeyCode::Char(' '), &req);
    assert_eq!(AfterHold::take(&req), Some(AfterHold::Continue));
    assert!(!req.hold.load(std::sync::atomic::Ordering::Relaxed));
    assert!(s.waiting.is_none());
    for (key, word) in [('n', AfterHold::SkipNext), ('q', AfterHold::Quit)] {
        s.apply(TuiMsg::WaitingAfterHold {
            held_index: 1,
            held_name: "a".into(),
            held_s: 10.0,
            next_index: 2,
            next_name: "b".into(),
        });
        super::app::on_key(&mut s, KeyCode::Char(key), &req);
        assert_eq!(AfterHold::take(&req), Some(word), "{key}");
        assert!(
            !s.confirm_quit,
            "nothing moves while it waits: no confirmation"
        );
        assert!(!req.skip.load(std::sync::atomic::Ordering::Relaxed));
    }
    // `?` says it too, whole (the box grows with its wrapped lines)
    super::app::on_key(&mut s, KeyCode::Char('?'), &req);
    let help = screen(&s, 80, 24);
    for part in [
        "A hold past timeouts.max_hold_s ends the run (invalid, never the",
        "campaign); the campaign then waits: space continues, n skips the next run,",
        "q quits.",
    ] {
        assert!(help.contains(part), "{part}: {help}");
    }
}

/// The end of a campaign is shown as what it was, and the footer offers only the keys that
/// still act (before the start, live, waiting, over).
#[test]
fn end_states_and_the_keys_that_still_act() {
    use super::state::EndState;
    use crate::output::manifest::CampaignReason;
    use crate::rt::trip::{Cause, Requester, Trip};
    let words = |s: &TuiState| -> Vec<&str> { view::keys_now(s).iter().map(|k| k.1).collect() };
    let mut s = state();
    assert_eq!(words(&s), ["start", "quit", "help"]);
    s.started = true;
    assert!(words(&s).contains(&"hold") && words(&s).contains(&"e-stop"));
    assert!(!words(&s).contains(&"start/hold"));
    let run_aborted = |cause| CampaignReason::RunAborted {
        index: 2,
        name: "b".into(),
        trip: Some(Trip::new(cause, bench_config::Action::Stop, 5)),
        injected: None,
    };
    for (completed, reason, want) in [
        (true, None, EndState::Completed),
        (
            false,
            Some(run_aborted(Cause::StopRequested(Requester::Operator))),
            EndState::Quit,
        ),
        (
            false,
            Some(CampaignReason::StoppedBetweenRuns {
                next_index: 3,
                next_name: "c".into(),
                by: Requester::Operator,
            }),
            EndState::Quit,
        ),
        (
            false,
            Some(run_aborted(Cause::StopRequested(Requester::Signal {
                signal: 15,
            }))),
            EndState::Aborted,
        ),
        (
            false,
            Some(run_aborted(Cause::HoldTimeout)),
            EndState::Aborted,
        ),
    ] {
        let mut s = state();
        s.started = true;
        s.apply(TuiMsg::CampaignDone {
            completed,
            reason,
            out: "/tmp/x".into(),
        });
        assert_eq!(s.end_state(), Some(want));
        assert_eq!(words(&s), ["quit", "window", "charts", "help"]);
        let scr = screen(&s, 100, 30);
        assert!(scr.contains(want.words()), "{scr}");
        assert!(!scr.contains("ETA"), "{scr}");
    }
    let mut s = state();
    s.started = true;
    s.estop = true;
    s.apply(TuiMsg::CampaignDone {
        completed: false,
        reason: Some(run_aborted(Cause::Estop(Requester::Operator))),
        out: "/tmp/x".into(),
    });
    assert_eq!(s.end_state(), Some(EndState::EStopped));
}

/// A mode's column title is whole or its short form, never a cut name (`own_motion_f` at 80
/// columns once).
#[test]
fn narrow_columns_name_modes_whole_or_short() {
    use super::view::mode_label;
    assert_eq!(mode_label(Mode::OwnMotionFf, 13), "own_motion_ff");
    assert_eq!(mode_label(Mode::OwnMotionFf, 12), "own_ff");
    assert_eq!(mode_label(Mode::Gcf2Gcf3, 8), "gcf2+3");
    assert_eq!(mode_label(Mode::Gcf1, 4), "gcf1");
    for m in [
        Mode::Gcf1,
        Mode::Gcf2Gcf3,
        Mode::Compound,
        Mode::CrossFf,
        Mode::OwnMotionFf,
    ] {
        let short = mode_label(m, 6);
        assert!(short.len() <= 6 && !short.is_empty(), "{short}");
    }
}

/// A replay's footer and `?` box offer the replay's keys, not the bench's (no e-stop, no
/// hold: there is no bench).
#[test]
fn a_replay_offers_its_own_keys() {
    let mut s = state();
    s.replay = Some(replay_info(Vec::new()));
    s.started = true;
    let scr = screen(&s, 100, 30);
    let footer = scr.lines().last().unwrap();
    assert!(
        footer.contains("pause") && footer.contains("next run"),
        "{footer}"
    );
    assert!(
        !footer.contains("e-stop") && scr.contains("replay ×20"),
        "{scr}"
    );
    s.show_help = true;
    let help = screen(&s, 100, 30);
    assert!(help.contains("pause / play the replay"), "{help}");
    assert!(!help.contains("E-STOP"), "{help}");
}

/// Table 2 at 80×24: nine conditions, eight rows of room. The table says which rows it
/// shows and follows the running run's condition (its ninth row was once simply gone);
/// labels that differ only at their end (plant factors) still read apart when cut.
#[test]
fn a_table_longer_than_the_screen_follows_the_running_condition() {
    let cfg = bench_config::BenchConfig::shipped();
    let text = include_str!("../../bench-profiles/paper-table2.toml");
    let plan = crate::plan::profile::parse(text, std::path::Path::new("t2.toml"), &cfg).unwrap();
    let mut s = TuiState::new(&plan, &cfg);
    s.started = true;
    let start = screen(&s, 80, 24);
    assert!(start.contains("conditions 1–8 of 9"), "{start}");
    assert!(
        start.contains("sine-1mm-0.5hz") && !start.contains("sine-4mm-2hz"),
        "{start}"
    );
    let last = s.queue.last().unwrap().index;
    s.apply(TuiMsg::RunStarted {
        index: last,
        expected_s: 5.0,
    });
    let end = screen(&s, 80, 24);
    assert!(end.contains("conditions 2–9 of 9"), "{end}");
    assert!(
        end.contains("sine-4mm-2hz"),
        "the running condition shows:\n{end}"
    );
    assert!(start.lines().count() == 24 && end.lines().count() == 24);
    // a tall screen shows them all, with the plain title
    let tall = screen(&s, 80, 40);
    assert!(
        tall.contains("enhancement % mean/peak (paper) ") && !tall.contains(" of 9 "),
        "{tall}"
    );
    let cut = |l: &str| view::fit_label(l, 20);
    let (a, b) = (
        cut("sine-1mm-0.5hz-tested.coupling.k_n_per_mx2"),
        cut("sine-1mm-0.5hz-tested.coupling.k_n_per_mx0.5"),
    );
    assert_ne!(a, b);
    assert_eq!(a.chars().count(), 20, "{a}");
    assert!(
        a.starts_with("sine-1m") && a.ends_with("k_n_per_mx2"),
        "{a}"
    );
    assert_eq!(cut("sine-1mm-0.5hz"), "sine-1mm-0.5hz");
}

/// A replay's ETA is what is left at its speed (a skip once made it fall as if the pace had
/// risen); logs it could not play are said at its end; a screen campaign with a skipped run
/// does not say "every run completed".
#[test]
fn a_replay_says_its_eta_and_its_unplayable_logs_and_skips_are_counted() {
    let mut s = state();
    s.replay = Some(replay_info(vec![(2, "its log has no rows".into())]));
    s.started = true;
    let total = s.progress().bench_total_s;
    let per_run = s.queue[0].planned_s;
    s.apply(TuiMsg::RunStarted {
        index: 1,
        expected_s: per_run,
    });
    s.apply(sample(500, 10.0));
    s.finish_run(1, Outcome::Skipped, false, None);
    s.wall_s = 0.1;
    let eta = s.progress().eta_s.unwrap();
    assert!((eta - (total - per_run) / 20.0).abs() < 1e-9, "{eta}");
    s.apply(TuiMsg::CampaignDone {
        completed: true,
        reason: None,
        out: "/tmp/x".into(),
    });
    let end = screen(&s, 200, 30);
    assert!(
        end.contains("Not played (1): run 2: its log has no rows."),
        "{end}"
    );
    s.finish_run(2, Outcome::Completed, true, Some((1.0, 2.0)));
    let marks = screen(&s, 200, 40);
    assert!(
        marks.contains("?  2 ") && !marks.contains("✓  2 "),
        "not shown as done:\n{marks}"
    );
    // the bench's own campaign: a skipped run is counted, not "every run completed"
    let mut live = state();
    live.started = true;
    live.finish_run(1, Outcome::Skipped, false, None);
    for q in 2..=live.queue.len() {
        live.finish_run(q, Outcome::Completed, true, Some((1.0, 2.0)));
    }
    live.apply(TuiMsg::CampaignDone {
        completed: true,
        reason: None,
        out: "/tmp/o".into(),
    });
    let done = screen(&live, 200, 30);
    assert!(
        done.contains("DONE: 5 of 6 runs completed, 1 skipped by the operator"),
        "{done}"
    );
    assert!(!done.contains("every run completed"), "{done}");
}

/// A completed campaign replayed at 20× from /tmp/x, with these logs it could not play.
fn replay_info(unplayable: Vec<(usize, String)>) -> super::state::ReplayInfo {
    super::state::ReplayInfo {
        dir: "/tmp/x".into(),
        speed: 20.0,
        paused: false,
        outcome: "completed".into(),
        reason_text: None,
        unplayable,
    }
}

/// Nine limit detectors: on a screen of 30 rows or more each has its line (`osc` too); on a
/// short one the panel says how many it leaves out, and never leaves out one that trips.
#[test]
fn the_limits_panel_shows_every_detector_or_says_what_it_leaves_out() {
    let mut s = state();
    s.started = true;
    s.apply(TuiMsg::RunStarted {
        index: 1,
        expected_s: 4.0,
    });
    for k in 0..50 {
        s.apply(sample(k, 12.0));
    }
    let tall = screen(&s, 120, 36);
    for label in [
        "F ", "e ", "xTmm", "xDmm", "pCh", "pS ", "u V", "Fdot", "osc",
    ] {
        assert!(tall.contains(label), "`{label}` missing: {tall}");
    }
    assert!(!tall.contains("more"), "{tall}");
    let short = screen(&s, 80, 24);
    assert!(short.contains("+2 more"), "{short}");
    // a line outside its bound is kept, whatever its place
    let lines: Vec<String> = (0..9).map(|k| format!("l{k}")).collect();
    let mut tripped = lines.clone();
    tripped[8] = "osc  !30/20".into();
    let fit = view::fit_limit_lines(tripped, 8);
    assert_eq!(fit.len(), 8);
    assert_eq!(fit[6], "osc  !30/20");
    assert_eq!(fit[7], "+2 more");
    assert_eq!(view::fit_limit_lines(lines.clone(), 9), lines);
}
