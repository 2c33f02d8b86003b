//! What the non-real-time side sends to the operator's screen. The recorder forwards a
//! decimated stream of cycle records with the running metrics, and every status snapshot;
//! the campaign sends run boundaries. Bounded channel, `try_send`: a slow screen drops frames,
//! never the log, and never blocks anything.

use std::sync::mpsc::SyncSender;

use crate::campaign::SummaryEntry;
use crate::metrics::RunMetrics;
use crate::record::{CycleRecord, StatusSnapshot};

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
    CampaignDone {
        completed: bool,
        reason: Option<String>,
        out: String,
    },
}

/// Records forwarded to the screen: one in this many (100 Hz at 1 kHz).
pub const SAMPLE_EVERY: u64 = 10;

/// Sends without ever blocking.
pub fn send(tx: &Option<SyncSender<TuiMsg>>, msg: TuiMsg) {
    if let Some(tx) = tx {
        let _ = tx.try_send(msg);
    }
}
