//! `hivc-bench tare`: the load cell's zero, measured at rest. The bench boots as before a run
//! (reset, identity, configuration), the devices start, the valves stay disabled, and the
//! force TPDO of `samples` SYNCs is averaged. The offset goes into the bench configuration
//! (`[tare] force_offset_n`, comments and layout kept) only with `--write`; the manifest of
//! every later campaign records it. Outside the real-time cycle.

use std::path::Path;

use drivers::Bus;
use drivers::canopen::{self, NmtCommand};
use drivers::nodes::Device;
use drivers::router::{ControllerRouter, ToController};
use drivers::socketcan_bus::monotonic_ns;

use crate::buses::boot::{BootError, boot};
use bench_config::BenchConfig;

/// What the tare measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tare {
    pub samples: usize,
    /// Mean and standard deviation of the raw reading (before the configured tare).
    pub mean_n: f64,
    pub std_n: f64,
}

/// Why no zero was taken.
#[derive(Debug, thiserror::Error)]
pub enum TareError {
    #[error("boot-up: {0}")]
    Boot(#[from] BootError),
    #[error("only {got} of {wanted} force samples arrived; is the load cell sending?")]
    Missing { got: usize, wanted: usize },
    #[error(
        "the force varies by {std_n:.1} N (standard deviation) at rest, more than {max_n} N: the bench is not at rest (pump pulsation, a moving rod?); nothing written"
    )]
    NotAtRest { std_n: f64, max_n: f64 },
    #[error(
        "the load cell reads {mean_n:.1} N at rest, more than sequence.rest_force_max_n ({max_n} N): that is a load, not a zero error; nothing written"
    )]
    Loaded { mean_n: f64, max_n: f64 },
    #[error("the bus failed: {0}")]
    Bus(String),
    #[error("cannot update {path}: {error}")]
    Write { path: String, error: String },
    #[error("another `tare --write` holds {path}; nothing measured or written")]
    Busy { path: String },
    #[error(
        "{path} changed while the tare measured (another tare or an editor won the race); not written: run the tare again"
    )]
    Changed { path: String },
}

/// The spread above which the bench is not at rest (the shipped load cell has 2 N rms noise).
pub const MAX_STD_N: f64 = 50.0;

/// How long one SYNC's force answer is waited for.
const ANSWER_NS: u64 = 100_000_000;
/// SYNCs in a row without a force answer after which the tare gives up.
const SILENT_SYNCS: u32 = 20;

/// Boots the bench, starts it and averages `samples` force readings; NMT stop after.
pub fn measure(cfg: &BenchConfig, buses: &mut dyn Bus, samples: usize) -> Result<Tare, TareError> {
    boot(cfg, buses, &mut |l| eprintln!("boot: {l}"), &|| None)?;
    let send_all = |buses: &mut dyn Bus, f: &drivers::Frame| -> Result<(), TareError> {
        (0..buses.bus_count()).try_for_each(|b| {
            buses
                .send(b, f)
                .map(|_| ())
                .map_err(|e| TareError::Bus(e.to_string()))
        })
    };
    send_all(buses, &canopen::nmt_frame(NmtCommand::Start, 0))?;
    let router = ControllerRouter {
        nodes: cfg.nodes(),
        layouts: cfg.tpdo_layouts(),
        spool: Default::default(),
    };
    let period_ns = (cfg.period_s() * 1e9) as u64;
    let settle = 50; // cycles for every device to be operational and the sample to be current
    let mut readings = Vec::with_capacity(samples);
    let mut next = monotonic_ns();
    let force_id = cfg.nodes().tpdo(Device::Force);
    let mut take = |rx: &drivers::Frame, counter: u8, counted: bool| -> bool {
        let is_force = rx.id == force_id;
        if is_force
            && let Ok(ToController::Force(f)) = router.decode(rx, counter)
            && counted
        {
            readings.push(f.force_n);
        }
        is_force
    };
    let result = (|| -> Result<(), TareError> {
        let mut silent = 0;
        for k in 0..(samples + settle) as u64 {
            let counter = canopen::sync_counter_in(k, cfg.bus().sync_counter).unwrap_or(0);
            send_all(
                buses,
                &canopen::sync_frame_of(canopen::sync_counter_in(k, cfg.bus().sync_counter)),
            )?;
            let sent = monotonic_ns();
            next += period_ns;
            // one SYNC per period, but each waits for the load cell's answer a while (a
            // lock-step emulator answers when it has computed, a real cell within the period)
            let mut answered = false;
            loop {
                let deadline = match (cfg.is_sim(), answered) {
                    (true, _) => 0,
                    (false, true) => next,
                    (false, false) => next.max(sent + ANSWER_NS),
                };
                match buses
                    .recv_until(deadline)
                    .map_err(|e| TareError::Bus(e.to_string()))?
                {
                    Some((_, rx)) => answered |= take(&rx.frame, counter, k >= settle as u64),
                    None => break,
                }
            }
            silent = if answered { 0 } else { silent + 1 };
            if silent >= SILENT_SYNCS {
                break; // the load cell is not sending: judged below, not waited for
            }
            next = next.max(monotonic_ns());
        }
        Ok(())
    })();
    let _ = send_all(buses, &canopen::nmt_frame(NmtCommand::Stop, 0));
    result?;
    judge(cfg, &readings, samples)
}

/// The mean and spread of the readings, refused when the bench is not at rest (pure).
pub fn judge(cfg: &BenchConfig, readings: &[f64], wanted: usize) -> Result<Tare, TareError> {
    if readings.len() < wanted {
        return Err(TareError::Missing {
            got: readings.len(),
            wanted,
        });
    }
    let n = readings.len() as f64;
    let mean_n = readings.iter().sum::<f64>() / n;
    let std_n = (readings.iter().map(|r| (r - mean_n).powi(2)).sum::<f64>() / n).sqrt();
    if std_n > MAX_STD_N {
        return Err(TareError::NotAtRest {
            std_n,
            max_n: MAX_STD_N,
        });
    }
    let max_n = cfg.sequence().rest_force_max_n;
    if mean_n.abs() > max_n {
        return Err(TareError::Loaded { mean_n, max_n });
    }
    Ok(Tare {
        samples: readings.len(),
        mean_n,
        std_n,
    })
}

/// The bench file held for `tare --write` from before the measurement to the write: the file
/// locked (`flock`; a second `tare --write` of it is refused at once, not after measuring),
/// its text as it was when the tare began (a file changed meanwhile is not overwritten).
#[derive(Debug)]
pub struct HeldBench {
    /// The file the bench path names (a link's target).
    target: std::path::PathBuf,
    shown: String,
    text: String,
    _lock: std::fs::File,
}

impl HeldBench {
    /// Locks `bench` (the file it names) and reads it.
    pub fn hold(bench: &Path) -> Result<Self, TareError> {
        let err = |e: &dyn std::fmt::Display| TareError::Write {
            path: bench.display().to_string(),
            error: e.to_string(),
        };
        let target = std::fs::canonicalize(bench).map_err(|e| err(&e))?;
        let lock = bench_config::fsio::open_file_lock(&target).map_err(|e| err(&e))?;
        if lock.try_lock().is_err() {
            return Err(TareError::Busy {
                path: bench.display().to_string(),
            });
        }
        // a writer that renamed its new file over this one between our open and our lock
        // leaves us the old file: the tare must be of the file the path names now
        let same = |a: &std::fs::Metadata, b: &std::fs::Metadata| {
            use std::os::unix::fs::MetadataExt;
            a.dev() == b.dev() && a.ino() == b.ino()
        };
        let now = std::fs::metadata(&target).map_err(|e| err(&e))?;
        if !same(&lock.metadata().map_err(|e| err(&e))?, &now) {
            return Err(TareError::Changed {
                path: bench.display().to_string(),
            });
        }
        let text = bench_config::fsio::read_text(&target, bench_config::fsio::Kind::Config)
            .map_err(|e| err(&e))?;
        Ok(Self {
            target,
            shown: bench.display().to_string(),
            text,
            _lock: lock,
        })
    }

    /// Writes `[tare] force_offset_n` and `force_sign` into the file: every comment (an
    /// end-of-line one too), the layout and the line endings kept; a new temp file renamed
    /// over the file it names (a full disk or a crash leaves the old file whole), its mode
    /// kept. Refused when the file changed since `hold`.
    pub fn write(self, offset_n: f64, sign: f64) -> Result<(), TareError> {
        let err = |e: &dyn std::fmt::Display| TareError::Write {
            path: self.shown.clone(),
            error: e.to_string(),
        };
        let now = bench_config::fsio::read_text(&self.target, bench_config::fsio::Kind::Config)
            .map_err(|e| err(&e))?;
        if now != self.text {
            return Err(TareError::Changed { path: self.shown });
        }
        let edited = edited(&self.text, offset_n, sign).map_err(|e| err(&e))?;
        bench_config::fsio::write_atomic(&self.target, edited.as_bytes()).map_err(|e| err(&e))
    }
}

/// `text` with `[tare] force_offset_n` (rounded to 0.01 N, the load cell's resolution) and
/// `force_sign` set; each value's comment and spacing kept, CRLF kept where the file has it.
pub fn edited(text: &str, offset_n: f64, sign: f64) -> Result<String, toml_edit::TomlError> {
    let crlf = text.contains("\r\n");
    let lf = text.replace("\r\n", "\n");
    let mut doc: toml_edit::DocumentMut = lf.parse()?;
    if !doc.contains_table("tare") {
        doc["tare"] = toml_edit::table();
    }
    let set = |doc: &mut toml_edit::DocumentMut, key: &str, v: f64| {
        let mut value = toml_edit::Value::from(v);
        if let Some(old) = doc["tare"].get(key).and_then(|i| i.as_value()) {
            *value.decor_mut() = old.decor().clone();
        }
        doc["tare"][key] = toml_edit::Item::Value(value);
    };
    set(
        &mut doc,
        "force_offset_n",
        (offset_n * 100.0).round() / 100.0,
    );
    set(&mut doc, "force_sign", sign);
    let out = doc.to_string();
    Ok(if crlf { out.replace('\n', "\r\n") } else { out })
}
