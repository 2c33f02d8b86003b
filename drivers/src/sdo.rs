//! CANopen SDO (CiA 301 §7.2.4): expedited and segmented upload and download, abort codes
//! with their text, timeouts; a client (one transfer at a time per node) and a server over an
//! object dictionary. Both are pure state machines: frames and the time go in, frames and
//! results come out; the bus and the clock are the caller's. Never used inside the
//! real-time cycle (configuration before a run, `devices`, `tare`).
//!
//! Block transfers are not supported (the server aborts them with 0x05040001); frames that
//! are not 8 bytes long are no SDO frames and are ignored by both ends. Checked against
//! python-canopen in `drivers/tests/python_canopen_sdo.rs`.

use crate::frame::Frame;

/// Client → server COB-ID base (0x600 + node).
pub const SDO_RX_BASE: u32 = 0x600;
/// Server → client COB-ID base (0x580 + node).
pub const SDO_TX_BASE: u32 = 0x580;
/// The largest object a transfer carries (segmented; a bench device's objects are small).
pub const MAX_OBJECT_BYTES: usize = 4096;

mod abort;
mod server;

pub use abort::{AbortCode, retry_delay_ns};
pub use server::{Dictionary, SdoServer};

/// Why a transfer failed. Displayed, an abort the device sent says "SDO abort 0x…
/// (CiA text)" (the node answered and refused), a timeout "no answer within … ms" (silence),
/// and an abort this client sent says so.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SdoError {
    /// The device answered with an abort: it refused.
    #[error(
        "node {node}: SDO {dir} of 0x{index:04X}:{sub:02X}: the device answered SDO abort {code}"
    )]
    Aborted {
        node: u8,
        dir: Direction,
        index: u16,
        sub: u8,
        code: AbortCode,
    },
    /// No answer in time (this client told the device with abort 0x05040000).
    #[error("node {node}: SDO {dir} of 0x{index:04X}:{sub:02X}: no answer within {timeout_ms} ms")]
    Timeout {
        node: u8,
        dir: Direction,
        index: u16,
        sub: u8,
        timeout_ms: u64,
    },
    /// The device's answer broke the protocol; this client aborted the transfer with `code`.
    #[error(
        "node {node}: SDO {dir} of 0x{index:04X}:{sub:02X}: {what}; this client sent SDO abort {code}"
    )]
    Protocol {
        node: u8,
        dir: Direction,
        index: u16,
        sub: u8,
        what: &'static str,
        code: AbortCode,
    },
    #[error("node {node}: an SDO transfer is already under way")]
    Busy { node: u8 },
    #[error(
        "node {node}: {len} bytes is more than an SDO transfer here carries ({MAX_OBJECT_BYTES})"
    )]
    TooLong { node: u8, len: usize },
    #[error("node {node}: the SDO request could not be sent: {error}")]
    Send { node: u8, error: crate::TxError },
    #[error("node {node}: the bus failed during an SDO transfer: {error}")]
    Bus { node: u8, error: crate::BusError },
}

/// Upload (read from the device) or download (write to it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    Upload,
    Download,
}

impl std::fmt::Display for Direction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Direction::Upload => "upload",
            Direction::Download => "download",
        })
    }
}

/// What the client does next.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Event {
    /// Send this frame.
    Send(Frame),
    /// The transfer ended (the data read, empty for a download); an abort the client sends
    /// itself (timeout, protocol error) comes as `Send` first, then this.
    Done(Result<Vec<u8>, SdoError>),
}

fn sdo_frame(id: u32, bytes: [u8; 8]) -> Frame {
    Frame::classic(id, &bytes).expect("an SDO COB-ID is an 11-bit ID with 8 bytes")
}

fn mux(index: u16, sub: u8) -> [u8; 3] {
    let i = index.to_le_bytes();
    [i[0], i[1], sub]
}

/// An abort frame for `index:sub` with `code`, from `id`.
pub fn abort_frame(id: u32, index: u16, sub: u8, code: AbortCode) -> Frame {
    let m = mux(index, sub);
    let c = code.0.to_le_bytes();
    sdo_frame(id, [0x80, m[0], m[1], m[2], c[0], c[1], c[2], c[3]])
}

/// The transfer under way.
#[derive(Debug, Clone, PartialEq, Eq)]
enum State {
    Idle,
    /// Waiting for the initiate response.
    Initiated,
    /// Segmented download: `sent` bytes of `data` acknowledged so far, `toggle` next.
    DownSegments {
        sent: usize,
        toggle: bool,
    },
    /// Segmented upload: `size` announced (if any), `toggle` of the segment asked for.
    UpSegments {
        size: Option<usize>,
        toggle: bool,
    },
}

/// The SDO client of one node: one transfer at a time.
#[derive(Debug, Clone)]
pub struct SdoClient {
    node: u8,
    timeout_ns: u64,
    state: State,
    dir: Direction,
    index: u16,
    sub: u8,
    data: Vec<u8>,
    deadline_ns: u64,
}

impl SdoClient {
    /// A client of `node` (1..=127) whose every answer must come within `timeout_ns`.
    pub fn new(node: u8, timeout_ns: u64) -> Self {
        Self {
            node,
            timeout_ns,
            state: State::Idle,
            dir: Direction::Upload,
            index: 0,
            sub: 0,
            data: Vec::new(),
            deadline_ns: 0,
        }
    }

    fn tx_id(&self) -> u32 {
        SDO_RX_BASE + self.node as u32
    }

    /// No transfer is under way.
    pub fn idle(&self) -> bool {
        self.state == State::Idle
    }

    fn begin(&mut self, dir: Direction, index: u16, sub: u8, now_ns: u64) -> Result<(), SdoError> {
        if !self.idle() {
            return Err(SdoError::Busy { node: self.node });
        }
        (self.dir, self.index, self.sub) = (dir, index, sub);
        self.state = State::Initiated;
        self.deadline_ns = now_ns.saturating_add(self.timeout_ns);
        Ok(())
    }

    /// Starts reading `index:sub`; the frame to send.
    pub fn upload(&mut self, index: u16, sub: u8, now_ns: u64) -> Result<Frame, SdoError> {
        self.begin(Direction::Upload, index, sub, now_ns)?;
        self.data.clear();
        let m = mux(index, sub);
        Ok(sdo_frame(
            self.tx_id(),
            [0x40, m[0], m[1], m[2], 0, 0, 0, 0],
        ))
    }

    /// Starts writing `data` to `index:sub` (expedited up to 4 bytes, segmented beyond).
    pub fn download(
        &mut self,
        index: u16,
        sub: u8,
        data: &[u8],
        now_ns: u64,
    ) -> Result<Frame, SdoError> {
        if data.len() > MAX_OBJECT_BYTES {
            return Err(SdoError::TooLong {
                node: self.node,
                len: data.len(),
            });
        }
        self.begin(Direction::Download, index, sub, now_ns)?;
        self.data = data.to_vec();
        let m = mux(index, sub);
        let mut b = [0x21, m[0], m[1], m[2], 0, 0, 0, 0];
        if (1..=4).contains(&data.len()) {
            // expedited, size indicated: n = 4 − len bytes unused
            b[0] = 0x23 | (((4 - data.len()) as u8) << 2);
            b[4..4 + data.len()].copy_from_slice(data);
        } else {
            b[4..8].copy_from_slice(&(data.len() as u32).to_le_bytes());
        }
        Ok(sdo_frame(self.tx_id(), b))
    }

    /// Ends the transfer as a protocol error, telling the device with an abort `code`.
    fn fail(&mut self, what: &'static str, code: AbortCode) -> Vec<Event> {
        self.state = State::Idle;
        vec![
            Event::Send(abort_frame(self.tx_id(), self.index, self.sub, code)),
            Event::Done(Err(SdoError::Protocol {
                node: self.node,
                dir: self.dir,
                index: self.index,
                sub: self.sub,
                what,
                code,
            })),
        ]
    }

    fn finish(&mut self) -> Vec<Event> {
        self.state = State::Idle;
        vec![Event::Done(Ok(std::mem::take(&mut self.data)))]
    }

    /// The next download segment (7 bytes at most), from `sent` on.
    fn segment(&mut self, sent: usize, toggle: bool) -> Frame {
        let n = (self.data.len() - sent).min(7);
        let last = sent + n == self.data.len();
        let mut b = [0u8; 8];
        b[0] = ((toggle as u8) << 4) | (((7 - n) as u8) << 1) | last as u8;
        b[1..1 + n].copy_from_slice(&self.data[sent..sent + n]);
        self.state = State::DownSegments {
            sent: sent + n,
            toggle: !toggle,
        };
        sdo_frame(self.tx_id(), b)
    }

    /// A frame from the bus; the events it causes (none when it is not this node's answer).
    ///
    /// A frame whose length is not 8 is ignored (no event, no change of state, the deadline
    /// not moved): CiA 301 SDO frames have 8 data bytes, so a shorter one is no answer of this
    /// transfer, and CANopenNode's client ignores it too.
    pub fn on_frame(&mut self, f: &Frame, now_ns: u64) -> Vec<Event> {
        if self.idle() || f.id != SDO_TX_BASE + self.node as u32 || f.extended {
            return vec![];
        }
        let Ok(d) = <[u8; 8]>::try_from(f.data()) else {
            return vec![];
        };
        let d = &d[..];
        let (cmd, index, sub) = (d[0], u16::from_le_bytes([d[1], d[2]]), d[3]);
        if cmd == 0x80 {
            self.state = State::Idle;
            let code = AbortCode(u32::from_le_bytes([d[4], d[5], d[6], d[7]]));
            return vec![Event::Done(Err(SdoError::Aborted {
                node: self.node,
                dir: self.dir,
                index: self.index,
                sub: self.sub,
                code,
            }))];
        }
        self.deadline_ns = now_ns.saturating_add(self.timeout_ns);
        match self.state.clone() {
            // CANopenNode's client answers this with 0x06040043 too
            State::Initiated if (index, sub) != (self.index, self.sub) => {
                self.fail("the answer is for another object", AbortCode::INCOMPATIBLE)
            }
            State::Initiated => self.on_initiate(cmd, d),
            State::DownSegments { sent, toggle } => {
                // the acknowledgement carries the toggle of the segment it acknowledges
                if cmd & 0xE0 != 0x20 {
                    return self.fail("not a download segment response", AbortCode::BAD_COMMAND);
                }
                if (cmd & 0x10 != 0) == toggle {
                    return self.fail("toggle bit not alternated", AbortCode::TOGGLE);
                }
                if sent == self.data.len() {
                    self.data.clear();
                    return self.finish();
                }
                vec![Event::Send(self.segment(sent, toggle))]
            }
            State::UpSegments { size, toggle } => self.on_up_segment(cmd, d, size, toggle),
            State::Idle => vec![],
        }
    }

    fn on_initiate(&mut self, cmd: u8, d: &[u8]) -> Vec<Event> {
        match (self.dir, cmd >> 5) {
            (Direction::Download, 3) => {
                if self.data.len() <= 4 && !self.data.is_empty() {
                    self.data.clear();
                    self.finish()
                } else {
                    vec![Event::Send(self.segment(0, false))]
                }
            }
            (Direction::Upload, 2) => {
                let (expedited, sized) = (cmd & 0x02 != 0, cmd & 0x01 != 0);
                if expedited {
                    let n = if sized {
                        4 - ((cmd >> 2) & 0x03) as usize
                    } else {
                        4
                    };
                    self.data = d[4..4 + n].to_vec();
                    return self.finish();
                }
                let size = sized.then(|| u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize);
                if size.is_some_and(|s| s > MAX_OBJECT_BYTES) {
                    return self.fail(
                        "the object is larger than this client takes",
                        AbortCode::OUT_OF_MEMORY,
                    );
                }
                self.state = State::UpSegments {
                    size,
                    toggle: false,
                };
                vec![Event::Send(sdo_frame(
                    self.tx_id(),
                    [0x60, 0, 0, 0, 0, 0, 0, 0],
                ))]
            }
            _ => self.fail("not an initiate response", AbortCode::BAD_COMMAND),
        }
    }

    fn on_up_segment(
        &mut self,
        cmd: u8,
        d: &[u8],
        size: Option<usize>,
        toggle: bool,
    ) -> Vec<Event> {
        if cmd >> 5 != 0 {
            return self.fail("not an upload segment", AbortCode::BAD_COMMAND);
        }
        if (cmd & 0x10 != 0) != toggle {
            return self.fail("toggle bit not alternated", AbortCode::TOGGLE);
        }
        let n = 7 - ((cmd >> 1) & 0x07) as usize;
        self.data.extend_from_slice(&d[1..1 + n]);
        // the codes CANopenNode's client uses for the same checks
        match size {
            Some(s) if self.data.len() > s => {
                return self.fail(
                    "more data than the device announced",
                    AbortCode::LENGTH_TOO_HIGH,
                );
            }
            None if self.data.len() > MAX_OBJECT_BYTES => {
                return self.fail(
                    "the object is larger than this client takes",
                    AbortCode::OUT_OF_MEMORY,
                );
            }
            _ => {}
        }
        if cmd & 0x01 != 0 {
            if size.is_some_and(|s| s != self.data.len()) {
                return self.fail(
                    "less data than the device announced",
                    AbortCode::LENGTH_TOO_LOW,
                );
            }
            return self.finish();
        }
        let next = !toggle;
        self.state = State::UpSegments { size, toggle: next };
        vec![Event::Send(sdo_frame(
            self.tx_id(),
            [0x60 | ((next as u8) << 4), 0, 0, 0, 0, 0, 0, 0],
        ))]
    }

    /// The clock: past the deadline the transfer is aborted (the device told) and fails.
    pub fn on_time(&mut self, now_ns: u64) -> Vec<Event> {
        if self.idle() || now_ns < self.deadline_ns {
            return vec![];
        }
        self.state = State::Idle;
        vec![
            Event::Send(abort_frame(
                self.tx_id(),
                self.index,
                self.sub,
                AbortCode::TIMEOUT,
            )),
            Event::Done(Err(SdoError::Timeout {
                node: self.node,
                dir: self.dir,
                index: self.index,
                sub: self.sub,
                timeout_ms: self.timeout_ns / 1_000_000,
            })),
        ]
    }
}

/// The thin shell around a client: sends `first` on `bus` (of `buses`), feeds every answer
/// and the clock (`now_ns`) to the client until the transfer ends, and hands every frame it
/// receives that is not the transfer's to `other` (heartbeats seen meanwhile, say).
pub fn transfer(
    buses: &mut dyn crate::Bus,
    bus: usize,
    client: &mut SdoClient,
    first: Frame,
    now_ns: &dyn Fn() -> u64,
    other: &mut dyn FnMut(usize, &Frame),
) -> Result<Vec<u8>, SdoError> {
    let node = client.node;
    let send = |buses: &mut dyn crate::Bus, f: &Frame| {
        buses
            .send(bus, f)
            .map_err(|error| SdoError::Send { node, error })
    };
    send(buses, &first)?;
    loop {
        let got = buses
            .recv_until(now_ns().saturating_add(1_000_000))
            .map_err(|error| SdoError::Bus { node, error })?;
        let mut events = match got {
            Some((b, rx)) if b == bus && rx.frame.id == SDO_TX_BASE + node as u32 => {
                client.on_frame(&rx.frame, now_ns())
            }
            Some((b, rx)) => {
                other(b, &rx.frame);
                vec![]
            }
            None => vec![],
        };
        events.extend(client.on_time(now_ns()));
        for e in events {
            match e {
                Event::Send(f) => {
                    // an abort on its way out must not hide the transfer's own error
                    if let Err(e) = send(buses, &f)
                        && f.data()[0] != 0x80
                    {
                        return Err(e);
                    }
                }
                Event::Done(r) => return r,
            }
        }
    }
}

#[cfg(test)]
mod tests;
