//! `run --candump`: a run's frames, as the tap copied them out of the loop, written in
//! candump's log format (`candump -L`: `(seconds.micros) iface ID#DATA`, `ID##F…` for CAN FD)
//! that can-utils' `canplayer`, cantools (`python3 -m cantools decode DBC < LOG`) and
//! python-can read. Lock-step logs carry bench time from 0 and are the same bytes in every run
//! of the same inputs; real-time logs carry the wall clock.

use std::fmt::Write as _;
use std::time::Duration;

use crate::buses::tap::TappedFrame;
use crate::output::runlog::CandumpLog;

/// Bytes kept before a write.
const BUFFER_BYTES: usize = 1 << 20;

/// One line of the log for `f` on interface `iface`.
pub fn line(out: &mut String, f: &TappedFrame, iface: &str) {
    let (s, us) = (f.t_ns / 1_000_000_000, (f.t_ns % 1_000_000_000) / 1000);
    let _ = write!(out, "({s:010}.{us:06}) {iface} ");
    let fr = &f.frame;
    let _ = if fr.extended {
        write!(out, "{:08X}", fr.id)
    } else {
        write!(out, "{:03X}", fr.id)
    };
    if fr.fd {
        // candump's FD flags digit: bit 0 bit-rate switch
        let _ = write!(out, "##{:X}", u8::from(fr.brs));
    } else {
        out.push('#');
    }
    for b in fr.data() {
        let _ = write!(out, "{b:02X}");
    }
    out.push('\n');
}

/// Drains `frames` into `file` until the tap is gone and the ring empty.
pub fn spawn(
    mut frames: rtrb::Consumer<TappedFrame>,
    file: std::fs::File,
    name: String,
    ifaces: Vec<String>,
    dropped: std::sync::Arc<std::sync::atomic::AtomicU64>,
) -> std::io::Result<std::thread::JoinHandle<CandumpLog>> {
    std::thread::Builder::new()
        .name("hivc-candump".into())
        .spawn(move || {
            let mut log = CandumpLog {
                file: name,
                ..Default::default()
            };
            let mut w = std::io::BufWriter::with_capacity(BUFFER_BYTES, file);
            let mut text = String::with_capacity(BUFFER_BYTES);
            loop {
                match frames.pop() {
                    Ok(f) => {
                        let iface = ifaces.get(f.bus as usize).map_or("can?", String::as_str);
                        line(&mut text, &f, iface);
                        log.frames += 1;
                        if text.len() >= BUFFER_BYTES - 256 {
                            keep(&mut w, &mut text, &mut log);
                        }
                    }
                    Err(_) if frames.is_abandoned() && frames.is_empty() => break,
                    Err(_) => {
                        keep(&mut w, &mut text, &mut log);
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            }
            keep(&mut w, &mut text, &mut log);
            let synced = w
                .into_inner()
                .map_err(|e| e.into_error())
                .and_then(|f| f.sync_all());
            if let (Err(e), None) = (synced, &log.error) {
                log.error = Some(e.to_string());
            }
            log.dropped = dropped.load(std::sync::atomic::Ordering::Relaxed);
            log
        })
}

/// Writes what `text` holds (the first error is kept; later lines are dropped then).
fn keep(w: &mut impl std::io::Write, text: &mut String, log: &mut CandumpLog) {
    if text.is_empty() {
        return;
    }
    if log.error.is_none()
        && let Err(e) = w.write_all(text.as_bytes())
    {
        log.error = Some(e.to_string());
    }
    text.clear();
}

#[cfg(test)]
mod tests {
    use super::*;
    use drivers::frame::Frame;

    fn tapped(t_ns: u64, id: u32, data: &[u8]) -> TappedFrame {
        TappedFrame {
            t_ns,
            bus: 0,
            tx: true,
            frame: Frame::classic(id, data).unwrap(),
        }
    }

    /// The form `candump -L` prints (can-utils lib.c: `(%010lu.%06lu) %s %03X#…`).
    #[test]
    fn lines_are_in_candumps_log_format() {
        let mut s = String::new();
        line(
            &mut s,
            &tapped(
                1_436_509_052_249_713_000,
                0x44,
                &[0x2A, 0x36, 0x6C, 0x2B, 0xBA],
            ),
            "vcan0",
        );
        assert_eq!(s, "(1436509052.249713) vcan0 044#2A366C2BBA\n");
        s.clear();
        line(&mut s, &tapped(1_000, 0x80, &[]), "sim1");
        assert_eq!(s, "(0000000000.000001) sim1 080#\n");
        s.clear();
        let mut f = tapped(0, 0x123, &[1, 2]);
        f.frame = Frame::fd(0x123, &[1, 2]).unwrap();
        line(&mut s, &f, "can0");
        assert!(s.starts_with("(0000000000.000000) can0 123##"), "{s}");
    }
}
