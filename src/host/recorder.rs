//! The recorder: drains the loop's ring into the CSV and accumulates the window metrics. It
//! writes whole lines only (rows are serialized into memory and written line-complete) and at
//! least every `FLUSH_EVERY`, so that even SIGKILL leaves a whole CSV up to about 100 ms
//! before the end. The header is `CycleRecord`'s field names (serde). Normal priority.

use std::fs::File;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::metrics::{Accumulator, RunMetrics};
use super::telemetry::{self, Screen, TuiMsg};
use crate::rt::record::{CycleRecord, Phase, StatusSnapshot};

/// The longest a written row waits in memory.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);
/// Rows in memory before they are written anyway.
const BUFFER_BYTES: usize = 1 << 20;

/// What the recorder did.
#[derive(Debug, Clone, Default)]
pub struct RecorderReport {
    pub metrics: RunMetrics,
    pub rows: u64,
    /// Why it stopped writing, if it did.
    pub error: Option<String>,
}

/// Rows serialized in memory since the last write; the header goes with the first chunk.
#[derive(Default)]
struct Rows {
    writer: Option<csv::Writer<Vec<u8>>>,
    spare: Vec<u8>,
    header_written: bool,
}

impl Rows {
    fn writer(&mut self) -> &mut csv::Writer<Vec<u8>> {
        let header = !self.header_written;
        let spare = std::mem::take(&mut self.spare);
        self.writer.get_or_insert_with(|| {
            csv::WriterBuilder::new()
                .has_headers(header)
                .from_writer(spare)
        })
    }

    fn len(&self) -> usize {
        self.writer.as_ref().map_or(0, |w| w.get_ref().len())
    }

    /// The rows so far, every one complete with its line end.
    fn take(&mut self) -> Result<Vec<u8>, String> {
        let Some(w) = self.writer.take() else {
            return Ok(std::mem::take(&mut self.spare));
        };
        self.header_written = true;
        w.into_inner().map_err(|e| e.to_string())
    }

    fn give_back(&mut self, mut buf: Vec<u8>) {
        buf.clear();
        self.spare = buf;
    }
}

/// Where the rows go and what to tell whom.
pub struct Recorder {
    pub file: File,
    pub path: PathBuf,
    pub records: rtrb::Consumer<CycleRecord>,
    pub status: rtrb::Consumer<StatusSnapshot>,
    pub screen: Option<Screen>,
    /// Raised when the CSV cannot be written: the loop stops the run.
    pub failed: Arc<AtomicBool>,
    /// Bytes of whole lines on disk so far.
    pub written: u64,
}

impl Recorder {
    /// Runs on its own thread until the loop's last record (or the loop is gone).
    pub fn spawn(self) -> std::io::Result<std::thread::JoinHandle<RecorderReport>> {
        std::thread::Builder::new()
            .name("hivc-recorder".into())
            .spawn(move || self.record())
    }

    fn record(mut self) -> RecorderReport {
        let mut rows = Rows::default();
        let mut acc = Accumulator::default();
        let mut report = RecorderReport::default();
        // the first row (and the header) reach the file at once, later ones within FLUSH_EVERY
        let mut last_flush = Instant::now() - FLUSH_EVERY;
        loop {
            let r = match self.records.pop() {
                Ok(r) => r,
                Err(_) if self.records.is_abandoned() && self.records.is_empty() => break,
                Err(_) => {
                    if last_flush.elapsed() >= FLUSH_EVERY {
                        self.flush(&mut rows, &mut report);
                        last_flush = Instant::now();
                    }
                    std::thread::sleep(Duration::from_micros(200));
                    continue;
                }
            };
            acc.add(&r);
            report.rows += 1;
            if report.error.is_none()
                && let Err(e) = rows.writer().serialize(r)
            {
                self.fail(&mut report, e.to_string());
            }
            self.forward(&r, &acc);
            if last_flush.elapsed() >= FLUSH_EVERY || rows.len() >= BUFFER_BYTES {
                self.flush(&mut rows, &mut report);
                last_flush = Instant::now();
            }
            if r.phase == Phase::Done {
                break;
            }
        }
        self.flush(&mut rows, &mut report);
        if report.error.is_none()
            && let Err(e) = self.file.sync_all()
        {
            self.fail(&mut report, e.to_string());
        }
        report.metrics = acc.finish();
        report
    }

    /// Moves the serialized rows (whole lines) to the file in one write.
    fn flush(&mut self, rows: &mut Rows, report: &mut RecorderReport) {
        match rows.take() {
            Ok(buf) if report.error.is_none() && !buf.is_empty() => {
                match self.file.write_all(&buf) {
                    Ok(()) => self.written += buf.len() as u64,
                    Err(e) => {
                        // a full disk took part of the chunk: cut the file back to its last
                        // whole line, so that what is on disk stays a valid CSV
                        let _ = self.file.set_len(self.written);
                        self.fail(report, e.to_string());
                    }
                }
                rows.give_back(buf);
            }
            Ok(buf) => rows.give_back(buf),
            Err(e) => self.fail(report, e),
        }
    }

    fn fail(&self, report: &mut RecorderReport, e: String) {
        self.failed.store(true, Ordering::Relaxed);
        report
            .error
            .get_or_insert_with(|| format!("{}: {e}", self.path.display()));
    }

    /// The screen's decimated samples and every status snapshot.
    fn forward(&mut self, r: &CycleRecord, acc: &Accumulator) {
        let Some(screen) = &self.screen else { return };
        while let Ok(st) = self.status.pop() {
            telemetry::sample(screen, TuiMsg::Status(st));
        }
        if r.cycle.is_multiple_of(telemetry::SAMPLE_EVERY) || r.phase == Phase::Done {
            telemetry::sample(
                screen,
                TuiMsg::Sample {
                    rec: *r,
                    running: acc.finish(),
                },
            );
        }
    }
}
