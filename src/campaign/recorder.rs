//! The recorder: drains the loop's ring into the CSV and accumulates the window metrics. It
//! writes whole lines only (rows are serialized into memory and written line-complete) and at
//! least every `FLUSH_EVERY`, so that SIGKILL leaves the CSV up to about 100 ms before the end,
//! every line whole but possibly the last (Linux stops a write between pages on a fatal
//! signal). The header is `CycleRecord`'s field names (serde). Normal priority.
//!
//! What is written is the campaign's choice (`CsvOptions`): every row, every N-th row (with
//! the last one and each row where the limit outside its bound changes, at most 100 per
//! run), or none; plain or gzip.
//! The metrics always see every row, so the summary is the same whatever is written.

use std::fs::File;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::analysis::metrics::{Accumulator, BroadbandRecorder, Excitation, RunMetrics};
use crate::campaign::telemetry::{self, Screen, TuiMsg};
use crate::output::csvrow;
use crate::output::runlog::{CsvOptions, RecorderReport};
use crate::rt::record::{CycleRecord, Phase, StatusSnapshot};

/// The longest a written row waits in memory.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);
/// How long the recorder sleeps on an empty ring: the ring holds 65 s of cycles at 1 kHz,
/// so 1 ms costs nothing in latency and wakes the thread five times less than 200 µs did
/// (which mattered with several lock-step campaigns sharing the cores).
const IDLE_WAIT: Duration = Duration::from_millis(1);
/// Rows in memory before they are written anyway.
const BUFFER_BYTES: usize = 1 << 20;

/// A gzip CSV is written and sync-flushed every this many rows (1 s at 1 kHz): at row
/// counts, never on the wall clock, so that the compressed bytes are the same in every run
/// of the same inputs, whatever the pacing or the number of jobs.
pub const GZIP_SYNC_ROWS: u64 = 1000;

/// Where the CSV's bytes go.
pub enum Sink {
    Plain(File),
    /// Sync-flushed every `GZIP_SYNC_ROWS` rows, so what was written is readable (with
    /// `zcat`) even if the process dies; the stream is finished at the end of the run.
    Gzip(flate2::write::GzEncoder<File>),
}

impl Sink {
    /// A sink for `file`.
    pub fn new(file: File, gzip: bool) -> Self {
        if gzip {
            Sink::Gzip(flate2::write::GzEncoder::new(
                file,
                flate2::Compression::fast(),
            ))
        } else {
            Sink::Plain(file)
        }
    }

    fn write_chunk(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match self {
            Sink::Plain(f) => f.write_all(buf),
            Sink::Gzip(g) => g.write_all(buf).and_then(|_| g.flush()),
        }
    }

    /// Plain files take chunks on the wall clock (every `FLUSH_EVERY`); gzip only at row
    /// counts.
    fn timed(&self) -> bool {
        matches!(self, Sink::Plain(_))
    }

    /// A plain file is cut back to `len` bytes (its last whole line) after a failed write.
    fn cut_back(&mut self, len: u64) {
        if let Sink::Plain(f) = self {
            let _ = f.set_len(len);
        }
    }

    fn finish(self) -> std::io::Result<()> {
        match self {
            Sink::Plain(f) => f.sync_all(),
            Sink::Gzip(g) => g.finish().and_then(|f| f.sync_all()),
        }
    }
}

/// Rows formatted in memory since the last write; the header goes with the first chunk.
#[derive(Default)]
struct Rows {
    buf: Vec<u8>,
    header_written: bool,
}

impl Rows {
    /// Appends `r`'s row, the header first in a log's first chunk.
    fn write(&mut self, r: &CycleRecord) {
        if !self.header_written {
            csvrow::append_header(&mut self.buf);
            self.header_written = true;
        }
        csvrow::append_row(&mut self.buf, r);
    }

    fn len(&self) -> usize {
        self.buf.len()
    }

    /// The rows so far, every one complete with its line end.
    fn take(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.buf)
    }

    fn give_back(&mut self, mut buf: Vec<u8>) {
        buf.clear();
        self.buf = buf;
    }
}

/// Where the rows go and what to tell whom.
pub struct Recorder {
    /// None: no CSV is written (`--csv none`).
    pub sink: Option<Sink>,
    pub csv: CsvOptions,
    pub path: PathBuf,
    pub records: rtrb::Consumer<CycleRecord>,
    pub status: rtrb::Consumer<StatusSnapshot>,
    pub screen: Option<Screen>,
    /// Raised when the CSV cannot be written: the loop stops the run.
    pub failed: Arc<AtomicBool>,
    /// Bytes of whole lines on disk so far.
    pub written: u64,
    /// What the run excites: a sine's compliance by lock-in, a chirp's or multisine's by H1.
    pub excitation: Excitation,
    /// The limit-cycle detector of the run (none where it cannot watch: a table, a sweep
    /// close to the Nyquist frequency).
    pub oscillation: Option<crate::analysis::oscillation::Detector>,
    /// The supervisor's `oscillation_rms_n` watch, replayed here for the screen.
    pub watch: Option<crate::rt::oscillation::OscillationWatch>,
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
        let mut acc = Accumulator::for_frequency(self.excitation.frequency_hz());
        let mut broadband = BroadbandRecorder::new(self.excitation.clone());
        let mut report = RecorderReport::default();
        let mut filter = crate::output::runlog::RowFilter::default();
        // the first row (and the header) reach the file at once, later ones within FLUSH_EVERY
        let mut last_flush = Instant::now() - FLUSH_EVERY;
        let timed = self.sink.as_ref().is_none_or(Sink::timed);
        loop {
            let r = match self.records.pop() {
                Ok(r) => r,
                Err(_) if self.records.is_abandoned() && self.records.is_empty() => break,
                Err(_) => {
                    if timed && last_flush.elapsed() >= FLUSH_EVERY {
                        self.flush(&mut rows, &mut report);
                        last_flush = Instant::now();
                    }
                    std::thread::sleep(IDLE_WAIT);
                    continue;
                }
            };
            acc.add(&r);
            if let Some(d) = &mut self.oscillation {
                d.add(r.force_error_n, r.phase == Phase::Settle, r.window);
            }
            broadband.add(&r);
            let kept = self.sink.is_some() && filter.keeps(&self.csv, &r);
            if kept {
                report.rows += 1;
                if report.error.is_none() {
                    rows.write(&r);
                }
            }
            let osc = self
                .watch
                .as_mut()
                .map(|w| w.sample(r.force_error_n, r.phase.closed()));
            self.forward(&r, &acc, osc);
            let due = if timed {
                last_flush.elapsed() >= FLUSH_EVERY || rows.len() >= BUFFER_BYTES
            } else {
                kept && report.rows.is_multiple_of(GZIP_SYNC_ROWS)
            };
            if due {
                self.flush(&mut rows, &mut report);
                last_flush = Instant::now();
            }
            if r.phase == Phase::Done {
                break;
            }
        }
        self.flush(&mut rows, &mut report);
        if let Some(sink) = self.sink.take()
            && let Err(e) = sink.finish()
            && report.error.is_none()
        {
            self.fail(&mut report, e.to_string());
        }
        report.metrics = acc.finish();
        report.metrics.oscillation = self.oscillation.and_then(|d| d.found());
        report.broadband = broadband.finish();
        report
    }

    /// Moves the serialized rows (whole lines) to the file in one write.
    fn flush(&mut self, rows: &mut Rows, report: &mut RecorderReport) {
        let buf = rows.take();
        if report.error.is_some() || buf.is_empty() {
            rows.give_back(buf);
            return;
        }
        let Some(sink) = self.sink.as_mut() else {
            rows.give_back(buf);
            return;
        };
        match sink.write_chunk(&buf) {
            Ok(()) => self.written += buf.len() as u64,
            Err(e) => {
                // a full disk took part of the chunk: cut the file back to its last whole
                // line, so that what is on disk stays a valid CSV
                sink.cut_back(self.written);
                self.fail(report, e.to_string());
            }
        }
        rows.give_back(buf);
    }

    fn fail(&self, report: &mut RecorderReport, e: String) {
        self.failed.store(true, Ordering::Relaxed);
        report
            .error
            .get_or_insert_with(|| format!("{}: {e}", self.path.display()));
    }

    /// The screen's decimated samples and every status snapshot.
    fn forward(&mut self, r: &CycleRecord, acc: &Accumulator, oscillation_rms_n: Option<f64>) {
        let Some(screen) = &self.screen else { return };
        while let Ok(st) = self.status.pop() {
            telemetry::sample(screen, TuiMsg::Status(st));
        }
        if r.cycle.is_multiple_of(telemetry::SAMPLE_EVERY) || r.phase == Phase::Done {
            telemetry::sample(
                screen,
                TuiMsg::Sample {
                    rec: *r,
                    running: RunMetrics {
                        oscillation_rms_n,
                        ..acc.finish()
                    },
                },
            );
        }
    }
}
