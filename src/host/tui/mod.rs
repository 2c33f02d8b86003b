//! `hivc-bench tui`: the operator's screen. It runs the campaign exactly as `run` does (same
//! loop, logs and outputs) on a background thread and is only another consumer of the
//! telemetry; it never touches the loop but through the operator's request flags.

pub mod state;
pub mod view;

use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};

use drivers::config::BenchConfig;

use super::campaign::{self, Options};
use super::outdir::OutDir;
use super::telemetry::Screen;
use crate::plan::profile::RunPlan;
use crate::rt::cycle::Flags;
use state::TuiState;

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
        _ => KeyAction::None,
    }
}

type CampaignThread = std::thread::JoinHandle<std::io::Result<campaign::CampaignOutcome>>;

/// Runs the screen until the operator quits (or a signal asks for a stop: a closed
/// terminal sends SIGHUP). Returns the campaign's outcome.
pub fn run_tui(
    plan: RunPlan,
    cfg: BenchConfig,
    mut opts: Options,
    dir: OutDir,
) -> Result<Option<bool>, String> {
    let (samples, rx) = mpsc::sync_channel(4096);
    let (lifecycle, lrx) = mpsc::channel();
    opts.screen = Some(Screen { samples, lifecycle });
    let mut state = TuiState::new(&plan, cfg.bus().bitrate_bps);
    // ratatui::init installs a panic hook that restores the terminal, chained to ours.
    let mut term = ratatui::try_init().map_err(|e| format!("cannot open the terminal: {e}"))?;
    let mut campaign: Option<CampaignThread> = None;
    let mut dir = Some(dir);
    let mut quitting = false;
    let frame = Duration::from_millis(40);
    let result = loop {
        let next = Instant::now() + frame;
        while let Ok(msg) = lrx.try_recv() {
            state.apply(msg);
        }
        while let Ok(msg) = rx.try_recv() {
            state.apply(msg);
        }
        if opts.flags.signal().is_some() {
            quitting = true;
        }
        if let Err(e) = term.draw(|f| view::draw(f, &state)) {
            break Err(format!("terminal: {e}"));
        }
        if quitting && (campaign.is_none() || state.done.is_some()) {
            break Ok(state.done.as_ref().map(|d| d.0));
        }
        let wait = next.saturating_duration_since(Instant::now());
        if event::poll(wait).unwrap_or(false)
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
    ratatui::restore();
    if let Some(h) = campaign {
        match h.join() {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Err(e.to_string()),
            Err(_) => return Err("the campaign thread panicked".into()),
        }
    }
    result
}

#[cfg(test)]
mod tests;
