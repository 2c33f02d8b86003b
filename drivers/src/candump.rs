//! Reading candump's log format (`candump -L`, can-utils lib.c `sprint_canframe`):
//! `(seconds.micros) iface ID#DATA` for classic frames (3 hex digits for an 11-bit ID, 8 for
//! a 29-bit one), `ID##<flags>DATA` for CAN FD, `ID#R` for a remote request; error frames
//! carry CAN_ERR_FLAG (0x20000000) in an 8-digit ID. What `run --candump` writes and what
//! `candump -L` on a real bus writes read the same way.
//!
//! Pure: text in, frames and what could not be read out. A line that is not a frame is
//! counted with its reason, never guessed at; a last line without its newline (a log cut
//! while it was written) is left out and said.

use crate::frame::{FD_LENGTHS, Frame, MAX_CLASSIC_LEN, MAX_FD_LEN};

/// One frame of a log.
#[derive(Clone, Copy)]
pub struct LoggedFrame {
    /// The line's time stamp, nanoseconds.
    pub t_ns: u64,
    /// Index into `Log::ifaces`.
    pub iface: u16,
    pub frame: Frame,
    /// The line's number (1-based), for messages.
    pub line: u32,
}

/// Why a line is not a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum LineError {
    #[error("no `(seconds.micros)` time stamp")]
    Timestamp,
    #[error("no interface name")]
    Interface,
    #[error("no `ID#DATA`")]
    Layout,
    #[error("the CAN ID is not 3 or 8 hex digits (or too large)")]
    Id,
    #[error("the data are not whole hex bytes, or too many for the frame")]
    Data,
    #[error("a remote request (no data: nothing to replay)")]
    Remote,
    #[error("an error frame (a bus event, not a frame the controller received)")]
    ErrorFrame,
    #[error("not UTF-8 text")]
    NotText,
}

/// The frames of a log and what could not be read.
#[derive(Default)]
pub struct Log {
    /// Interface names in the order they first appear.
    pub ifaces: Vec<String>,
    pub frames: Vec<LoggedFrame>,
    /// Lines read (blank lines not counted).
    pub lines: u64,
    /// Lines that are not frames, per reason, with the first line of each.
    pub skipped: Vec<Skipped>,
    /// The last line had no newline: a log cut while it was written; left out.
    pub cut_line: Option<u32>,
}

/// Lines skipped for one reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Skipped {
    pub reason: LineError,
    pub count: u64,
    pub first_line: u32,
}

impl Log {
    /// Lines skipped, all reasons.
    pub fn skipped_lines(&self) -> u64 {
        self.skipped.iter().map(|s| s.count).sum()
    }

    fn skip(&mut self, reason: LineError, line: u32) {
        match self.skipped.iter_mut().find(|s| s.reason == reason) {
            Some(s) => s.count += 1,
            None => self.skipped.push(Skipped {
                reason,
                count: 1,
                first_line: line,
            }),
        }
    }

    fn iface_index(&mut self, name: &str) -> u16 {
        match self.ifaces.iter().position(|n| n == name) {
            Some(i) => i as u16,
            None => {
                self.ifaces.push(name.to_string());
                (self.ifaces.len() - 1) as u16
            }
        }
    }
}

/// Reads a whole log (its bytes as stored).
pub fn parse(bytes: &[u8]) -> Log {
    let mut log = Log::default();
    let whole = match bytes.iter().rposition(|&b| b == b'\n') {
        Some(i) => &bytes[..=i],
        None => &bytes[..0],
    };
    let mut n = 0u32;
    for raw in whole.split(|&b| b == b'\n') {
        n = n.saturating_add(1);
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        if raw.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        log.lines += 1;
        let parsed = std::str::from_utf8(raw)
            .map_err(|_| LineError::NotText)
            .and_then(|text| line(text));
        match parsed {
            Ok((t_ns, iface, frame)) => {
                let iface = log.iface_index(iface);
                log.frames.push(LoggedFrame {
                    t_ns,
                    iface,
                    frame,
                    line: n,
                });
            }
            Err(e) => log.skip(e, n),
        }
    }
    let tail = &bytes[whole.len()..];
    if !tail.iter().all(u8::is_ascii_whitespace) {
        // `whole` ends in a newline, so its split's last (empty) piece was counted: n is
        // the cut line's number
        log.cut_line = Some(n.max(1));
    }
    log
}

/// One line: its time, interface and frame.
pub fn line(text: &str) -> Result<(u64, &str, Frame), LineError> {
    let mut words = text.split_ascii_whitespace();
    let t_ns = timestamp(words.next().ok_or(LineError::Timestamp)?)?;
    let iface = words.next().ok_or(LineError::Interface)?;
    let body = words.next().ok_or(LineError::Layout)?;
    // candump -L may append " R" / " T" (received / sent) with -x: ignored
    Ok((t_ns, iface, frame(body)?))
}

fn timestamp(w: &str) -> Result<u64, LineError> {
    let inner = w
        .strip_prefix('(')
        .and_then(|w| w.strip_suffix(')'))
        .ok_or(LineError::Timestamp)?;
    let (s, frac) = inner.split_once('.').ok_or(LineError::Timestamp)?;
    let digits = |d: &str| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit());
    if !digits(s) || !digits(frac) || frac.len() > 9 {
        return Err(LineError::Timestamp);
    }
    let s: u64 = s.parse().map_err(|_| LineError::Timestamp)?;
    let scale = 10u64.pow(9 - frac.len() as u32);
    let frac_ns = frac.parse::<u64>().map_err(|_| LineError::Timestamp)? * scale;
    s.checked_mul(1_000_000_000)
        .and_then(|ns| ns.checked_add(frac_ns))
        .ok_or(LineError::Timestamp)
}

/// `ID#DATA`, `ID##FDATA` or `ID#R…`.
fn frame(body: &str) -> Result<Frame, LineError> {
    let (id_text, rest) = body.split_once('#').ok_or(LineError::Layout)?;
    let (id, extended) = id(id_text)?;
    if extended && id & 0x2000_0000 != 0 {
        return Err(LineError::ErrorFrame);
    }
    if let Some(fd) = rest.strip_prefix('#') {
        let mut chars = fd.chars();
        let flags = chars
            .next()
            .and_then(|c| c.to_digit(16))
            .ok_or(LineError::Data)?;
        let data = hex_bytes(chars.as_str(), MAX_FD_LEN)?;
        if !FD_LENGTHS.contains(&data.1) {
            return Err(LineError::Data);
        }
        return Ok(Frame::raw(
            id,
            extended,
            true,
            flags & 1 != 0,
            &data.0[..data.1],
        ));
    }
    if rest.starts_with(['R', 'r']) {
        return Err(LineError::Remote);
    }
    // a classic frame may carry its raw DLC 9..F after `_` (len8_dlc): the data are the same
    let data_text = match rest.split_once('_') {
        Some((d, dlc)) if dlc.len() == 1 && dlc.chars().all(|c| c.is_ascii_hexdigit()) => d,
        Some(_) => return Err(LineError::Data),
        None => rest,
    };
    let data = hex_bytes(data_text, MAX_CLASSIC_LEN)?;
    Ok(Frame::raw(id, extended, false, false, &data.0[..data.1]))
}

fn id(text: &str) -> Result<(u32, bool), LineError> {
    if !text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(LineError::Id);
    }
    let v = u32::from_str_radix(text, 16).map_err(|_| LineError::Id)?;
    match text.len() {
        3 if v <= 0x7FF => Ok((v, false)),
        8 if v & !0x2000_0000 <= 0x1FFF_FFFF => Ok((v, true)),
        _ => Err(LineError::Id),
    }
}

/// Hex pairs (candump may separate bytes with `.`) into at most `max` bytes.
fn hex_bytes(text: &str, max: usize) -> Result<([u8; MAX_FD_LEN], usize), LineError> {
    let mut out = [0u8; MAX_FD_LEN];
    let mut n = 0;
    let digits: Vec<u8> = text.bytes().filter(|&b| b != b'.').collect();
    if !digits.len().is_multiple_of(2) {
        return Err(LineError::Data);
    }
    for pair in digits.chunks(2) {
        if n == max {
            return Err(LineError::Data);
        }
        let hex = std::str::from_utf8(pair).map_err(|_| LineError::Data)?;
        out[n] = u8::from_str_radix(hex, 16).map_err(|_| LineError::Data)?;
        n += 1;
    }
    Ok((out, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// can-utils' own examples (lib.h: `(1345212884.318850) can0 123#112233`, the FD form
    /// `123##1112233`, the remote `123#R`) and the 29-bit and error-frame forms.
    #[test]
    fn lines_read_as_can_utils_documents_them() {
        let (t, i, f) = line("(1436509052.249713) vcan0 044#2A366C2BBA").unwrap();
        assert_eq!(t, 1_436_509_052_249_713_000);
        assert_eq!(i, "vcan0");
        assert_eq!((f.id, f.extended, f.fd), (0x44, false, false));
        assert_eq!(f.data(), &[0x2A, 0x36, 0x6C, 0x2B, 0xBA]);
        let (_, _, f) = line("(0.000001) can1 12345678#").unwrap();
        assert_eq!((f.id, f.extended, f.len()), (0x1234_5678, true, 0));
        let (_, _, f) = line("(1.5) can0 123##1112233").unwrap();
        assert!(f.fd && f.brs);
        assert_eq!(f.data(), &[0x11, 0x22, 0x33]);
        assert_eq!(line("(1.0) can0 123#R").unwrap_err(), LineError::Remote);
        assert_eq!(
            line("(1.0) can0 20000080#0000000000000000").unwrap_err(),
            LineError::ErrorFrame
        );
        assert_eq!(line("(1.0) can0 1234#00").unwrap_err(), LineError::Id);
        assert_eq!(line("(1.0) can0 800#00").unwrap_err(), LineError::Id);
        assert_eq!(line("(1.0) can0 123#0").unwrap_err(), LineError::Data);
        assert_eq!(
            line("(1.0) can0 123#000000000000000000").unwrap_err(),
            LineError::Data
        );
        assert_eq!(line("1.0 can0 123#00").unwrap_err(), LineError::Timestamp);
        assert_eq!(line("(1.0) can0").unwrap_err(), LineError::Layout);
        let (_, _, f) = line("(1.0) can0 123#11.22.33").unwrap();
        assert_eq!(f.data(), &[0x11, 0x22, 0x33]);
    }

    #[test]
    fn a_cut_last_line_and_bad_lines_are_counted_not_guessed() {
        let text =
            b"(0.000000) sim0 080#00\nnot a frame\n(0.000000) sim1 080#00\n\n(0.001000) sim0 18";
        let log = parse(text);
        assert_eq!(log.frames.len(), 2);
        assert_eq!(log.ifaces, ["sim0", "sim1"]);
        assert_eq!(log.frames[1].iface, 1);
        assert_eq!(log.lines, 3);
        assert_eq!(log.skipped_lines(), 1);
        assert_eq!(log.skipped[0].first_line, 2);
        assert_eq!(log.cut_line, Some(5));
        let whole = parse(b"(0.000000) sim0 080#00\n");
        assert_eq!((whole.frames.len(), whole.cut_line), (1, None));
        let nothing = parse(b"");
        assert!(nothing.frames.is_empty() && nothing.cut_line.is_none());
        let binary = parse(b"\xff\xfe\n");
        assert_eq!(binary.skipped[0].reason, LineError::NotText);
    }
}
