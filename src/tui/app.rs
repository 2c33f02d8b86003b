//! The screen's event loop: the campaign on a background thread, the terminal's keys turned
//! into the operator's requests, a frame drawn from the state at every tick.

use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};

use bench_config::BenchConfig;

use super::state::TuiState;
use crate::campaign::play::{self as campaign, Options};
use crate::campaign::telemetry::Screen;
use crate::output::outdir::OutDir;
use crate::plan::profile::RunPlan;
use crate::rt::cycle::{AfterHold, Flags};

/// What a key does to the screen and the bench.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyAction {
    Start,
    None,
    Quit,
}

/// Applies one key press (pure apart from the request flags it sets).
pub fn on_key(s: &mut TuiState, code: KeyCode, req: &Flags) -> KeyAction {
    if s.confirm_quit {
        return match code {
            KeyCode::Char('y') => {
                req.stop.store(true, Ordering::Relaxed);
                s.confirm_quit = false;
                KeyAction::Quit
            }
            _ => {
                s.confirm_quit = false;
                KeyAction::None
            }
        };
    }
    if s.waiting.is_some() {
        // the campaign waits after a held run: nothing moves, so no confirmation
        let word = match code {
            KeyCode::Char(' ') => Some(AfterHold::Continue),
            KeyCode::Char('n') => Some(AfterHold::SkipNext),
            KeyCode::Char('q') => Some(AfterHold::Quit),
            _ => None,
        };
        if let Some(w) = word {
            w.say(req);
            s.waiting = None;
            return KeyAction::None;
        }
    }
    match code {
        KeyCode::Char(' ') if !s.started => {
            s.started = true;
            KeyAction::Start
        }
        KeyCode::Char(' ') if s.live() => {
            req.hold.fetch_xor(true, Ordering::Relaxed);
            KeyAction::None
        }
        KeyCode::Char('n') if s.live() => {
            req.skip.store(true, Ordering::Relaxed);
            KeyAction::None
        }
        KeyCode::Char('e') => {
            req.estop.store(true, Ordering::Relaxed);
            s.estop = s.live() || s.estop;
            KeyAction::None
        }
        KeyCode::Char('q') if s.live() => {
            s.confirm_quit = true;
            KeyAction::None
        }
        KeyCode::Char('q') => KeyAction::Quit,
        KeyCode::Char('+') => {
            s.window_s = (s.window_s * 1.5).min(20.0);
            KeyAction::None
        }
        KeyCode::Char('-') => {
            s.window_s = (s.window_s / 1.5).max(0.5);
            KeyAction::None
        }
        KeyCode::Char('c') => {
            s.charts_on_small = !s.charts_on_small;
            KeyAction::None
        }
        KeyCode::Char('?') => {
            s.show_help = !s.show_help;
            KeyAction::None
        }
        KeyCode::Esc => {
            s.show_help = false;
            KeyAction::None
        }
        _ => KeyAction::None,
    }
}

/// The screen, and a panic hook (chained to ours) that restores the terminal. ratatui's own
/// `init` reports a failed restore with `eprintln!`, which panics on a hung-up terminal and
/// inside a panic hook aborts the process before the campaign can write its manifest.
fn open_terminal() -> std::io::Result<ratatui::DefaultTerminal> {
    use ratatui::crossterm::{execute, terminal};
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let _ = ratatui::try_restore();
        hook(info);
    }));
    terminal::enable_raw_mode()?;
    execute!(std::io::stdout(), terminal::EnterAlternateScreen)?;
    ratatui::Terminal::new(ratatui::backend::CrosstermBackend::new(std::io::stdout()))
}

/// What the terminal has for the screen.
enum Input {
    None,
    Ready,
    /// Hung up or closed: crossterm would spin on it.
    Gone,
}

/// Waits up to `wait` on the terminal (stdin) without crossterm, which busy-loops inside its
/// own poll once the terminal has hung up (a closed tmux window): a hang-up is `Gone`.
fn terminal_input(wait: Duration) -> Input {
    let mut p = libc::pollfd {
        fd: libc::STDIN_FILENO,
        events: libc::POLLIN,
        revents: 0,
    };
    let ms = wait.as_millis().min(1000) as i32;
    // SAFETY: p is one valid pollfd.
    let r = unsafe { libc::poll(&mut p, 1, ms) };
    if r < 0 {
        return Input::None;
    }
    if p.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
        Input::Gone
    } else if p.revents & libc::POLLIN != 0 {
        Input::Ready
    } else {
        Input::None
    }
}

/// Lifecycle messages first (never dropped), then the samples; the wall time for the ETA.
fn absorb(
    state: &mut TuiState,
    lifecycle: &mpsc::Receiver<crate::campaign::telemetry::TuiMsg>,
    samples: &mpsc::Receiver<crate::campaign::telemetry::TuiMsg>,
    started_at: &mut Option<Instant>,
) {
    while let Ok(msg) = lifecycle.try_recv() {
        state.apply(msg);
    }
    while let Ok(msg) = samples.try_recv() {
        state.apply(msg);
    }
    if state.started && state.done.is_none() {
        state.wall_s = started_at
            .get_or_insert_with(Instant::now)
            .elapsed()
            .as_secs_f64();
    }
}

/// The terminal was closed: nobody to ask. The kernel's SIGHUP may arrive after the poll
/// sees the hang-up; the stop is recorded as the hang-up it is.
fn hung_up(flags: &Flags) {
    let _ = flags.signal.compare_exchange(
        0,
        libc::SIGHUP as usize,
        Ordering::Relaxed,
        Ordering::Relaxed,
    );
    flags.stop.store(true, Ordering::Relaxed);
}

type CampaignThread = std::thread::JoinHandle<std::io::Result<campaign::CampaignOutcome>>;

/// Runs the screen until the operator quits (or a signal asks for a stop: a closed
/// terminal sends SIGHUP). Returns the campaign's outcome (none: quit before the start).
pub fn run_tui(
    plan: RunPlan,
    cfg: BenchConfig,
    mut opts: Options,
    dir: OutDir,
) -> Result<Option<campaign::CampaignOutcome>, String> {
    let (samples, rx) = mpsc::sync_channel(4096);
    let (lifecycle, lrx) = mpsc::channel();
    opts.screen = Some(Screen { samples, lifecycle });
    let mut state = TuiState::new(&plan, &cfg);
    let mut started_at: Option<Instant> = None;
    let mut term = open_terminal().map_err(|e| format!("cannot open the terminal: {e}"))?;
    let mut campaign: Option<CampaignThread> = None;
    let mut dir = Some(dir);
    let mut quitting = false;
    let frame = Duration::from_millis(40);
    let result = loop {
        let next = Instant::now() + frame;
        absorb(&mut state, &lrx, &rx, &mut started_at);
        quitting |= opts.flags.signal().is_some();
        if let Err(e) = term.draw(|f| super::view::draw(f, &state)) {
            break Err(format!("terminal: {e}"));
        }
        if quitting && (campaign.is_none() || state.done.is_some()) {
            break Ok(());
        }
        let wait = next.saturating_duration_since(Instant::now());
        let input = match terminal_input(wait) {
            Input::Gone => {
                hung_up(&opts.flags);
                quitting = true;
                continue;
            }
            Input::None => continue,
            Input::Ready => event::poll(Duration::ZERO).unwrap_or(false),
        };
        if input
            && let Ok(Event::Key(k)) = event::read()
            && k.kind == KeyEventKind::Press
        {
            match on_key(&mut state, k.code, &opts.flags) {
                KeyAction::Start => {
                    let (p, c, o) = (plan.clone(), cfg.clone(), opts.clone());
                    if let Some(mut d) = dir.take() {
                        campaign = Some(std::thread::spawn(move || {
                            campaign::run_campaign(&p, &c, &o, &mut d, &mut |_, _| {})
                        }));
                    }
                }
                KeyAction::Quit => quitting = true,
                KeyAction::None => {}
            }
        }
    };
    // a terminal that is gone cannot be restored; saying so on it would panic
    let _ = ratatui::try_restore();
    let outcome = match campaign.map(|h| h.join()) {
        None => None,
        Some(Ok(Ok(o))) => Some(o),
        Some(Ok(Err(e))) => return Err(e.to_string()),
        Some(Err(_)) => return Err("the campaign thread panicked".into()),
    };
    result.map(|()| outcome)
}

/// What a key does during a replay: space pauses, `n` shows the next run, `q` (or Ctrl-C)
/// quits; the view's keys act as live; nothing reaches a bench (there is none).
fn on_replay_key(
    s: &mut TuiState,
    replay: &mut super::replay::Replay,
    k: ratatui::crossterm::event::KeyEvent,
) -> bool {
    use ratatui::crossterm::event::KeyModifiers;
    let ctrl_c = k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
    match k.code {
        KeyCode::Char('q') => return true,
        _ if ctrl_c => return true,
        KeyCode::Char(' ') => {
            if let Some(r) = &mut s.replay {
                r.paused = !r.paused;
            }
        }
        KeyCode::Char('n') => replay.skip(s),
        KeyCode::Char('e') => {}
        code => {
            on_key(s, code, &Flags::default());
        }
    }
    false
}

/// `tui --replay DIR`: a past campaign played back on the screen at `speed` × bench time
/// until the operator quits.
pub fn run_replay(dir: &std::path::Path, speed: f64) -> Result<(), String> {
    let (plan, cfg, mut replay, info) = super::replay::open(dir, speed)?;
    let mut state = TuiState::new(&plan, &cfg);
    state.replay = Some(info);
    let mut term = open_terminal().map_err(|e| format!("cannot open the terminal: {e}"))?;
    let frame = Duration::from_millis(40);
    let mut last = Instant::now();
    let result = loop {
        let now = Instant::now();
        let dt = now.duration_since(last).as_secs_f64();
        last = now;
        if !state.replay.as_ref().is_some_and(|r| r.paused) {
            replay.advance(dt * speed, &mut state);
            // the ETA is the replay's: the wall time it has played
            if state.done.is_none() {
                state.wall_s += dt;
            }
        }
        if let Err(e) = term.draw(|f| super::view::draw(f, &state)) {
            break Err(format!("terminal: {e}"));
        }
        let wait = (now + frame).saturating_duration_since(Instant::now());
        let ready = match terminal_input(wait) {
            Input::Gone => break Ok(()),
            Input::None => continue,
            Input::Ready => event::poll(Duration::ZERO).unwrap_or(false),
        };
        if ready
            && let Ok(Event::Key(k)) = event::read()
            && k.kind == KeyEventKind::Press
            && on_replay_key(&mut state, &mut replay, k)
        {
            break Ok(());
        }
    };
    let _ = ratatui::try_restore();
    result
}
