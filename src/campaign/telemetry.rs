//! What the non-real-time side sends to the operator's screen. Two channels: samples and
//! status snapshots go through a bounded channel with `try_send` (a slow screen drops
//! frames, never the log, and never blocks anything); run start, run end and campaign end go
//! through an unbounded one and are never dropped.

use std::sync::mpsc::{Sender, SyncSender};

use crate::analysis::metrics::RunMetrics;
use crate::output::manifest::CampaignReason;
use crate::output::summary::SummaryEntry;
use crate::rt::record::{CycleRecord, StatusSnapshot};

/// One message to the screen.
#[derive(Debug, Clone)]
pub enum TuiMsg {
    RunStarted {
        index: usize,
        expected_s: f64,
    },
    Sample {
        rec: CycleRecord,
        running: RunMetrics,
    },
    Status(StatusSnapshot),
    RunFinished(Box<SummaryEntry>),
    /// A run the operator held ended at `timeouts.max_hold_s`; the campaign waits for the
    /// operator's word before the next one.
    WaitingAfterHold {
        held_index: usize,
        held_name: String,
        held_s: f64,
        next_index: usize,
        next_name: String,
    },
    CampaignDone {
        completed: bool,
        reason: Option<CampaignReason>,
        out: String,
    },
}

/// The screen's two channels.
#[derive(Debug, Clone)]
pub struct Screen {
    pub samples: SyncSender<TuiMsg>,
    pub lifecycle: Sender<TuiMsg>,
}

/// Records forwarded to the screen: one in this many (100 Hz at 1 kHz).
pub const SAMPLE_EVERY: u64 = 10;

/// A sample or a status snapshot: dropped when the screen is behind.
pub fn sample(s: &Screen, msg: TuiMsg) {
    let _ = s.samples.try_send(msg);
}

/// A run boundary or the campaign's end: never dropped (only lost if the screen is gone).
pub fn lifecycle(s: &Option<Screen>, msg: TuiMsg) {
    if let Some(s) = s {
        let _ = s.lifecycle.send(msg);
    }
}
