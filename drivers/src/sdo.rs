//! CANopen SDO (CiA 301 §7.2.4): expedited and segmented upload and download, abort codes
//! with their text, timeouts; a client (one transfer at a time per node) and a server over an
//! object dictionary. Both are pure state machines: frames and the time go in, frames and
//! results come out; the bus and the clock are the caller's. Never used inside the
//! real-time cycle (configuration before a run, `devices`, `tare`).

use crate::frame::Frame;

/// Client → server COB-ID base (0x600 + node).
pub const SDO_RX_BASE: u32 = 0x600;
/// Server → client COB-ID base (0x580 + node).
pub const SDO_TX_BASE: u32 = 0x580;
/// The largest object a transfer carries (segmented; a bench device's objects are small).
pub const MAX_OBJECT_BYTES: usize = 4096;

/// An SDO abort code (CiA 301 Table 22) with its meaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbortCode(pub u32);

impl AbortCode {
    pub const TOGGLE: AbortCode = AbortCode(0x0503_0000);
    pub const TIMEOUT: AbortCode = AbortCode(0x0504_0000);
    pub const BAD_COMMAND: AbortCode = AbortCode(0x0504_0001);
    pub const OUT_OF_MEMORY: AbortCode = AbortCode(0x0504_0005);
    pub const WRITE_ONLY: AbortCode = AbortCode(0x0601_0001);
    pub const READ_ONLY: AbortCode = AbortCode(0x0601_0002);
    pub const NO_OBJECT: AbortCode = AbortCode(0x0602_0000);
    pub const LENGTH_MISMATCH: AbortCode = AbortCode(0x0607_0010);
    pub const NO_SUBINDEX: AbortCode = AbortCode(0x0609_0011);
    pub const INVALID_VALUE: AbortCode = AbortCode(0x0609_0030);
    pub const NOT_MAPPABLE: AbortCode = AbortCode(0x0604_0041);
    pub const PDO_TOO_LONG: AbortCode = AbortCode(0x0604_0042);
    pub const INCOMPATIBLE: AbortCode = AbortCode(0x0604_0043);
    pub const GENERAL: AbortCode = AbortCode(0x0800_0000);
    pub const DEVICE_STATE: AbortCode = AbortCode(0x0800_0022);

    /// The meaning CiA 301 gives the code.
    pub fn text(self) -> &'static str {
        match self.0 {
            0x0503_0000 => "toggle bit not alternated",
            0x0504_0000 => "SDO protocol timed out",
            0x0504_0001 => "client/server command specifier not valid or unknown",
            0x0504_0002 => "invalid block size",
            0x0504_0003 => "invalid sequence number",
            0x0504_0004 => "CRC error",
            0x0504_0005 => "out of memory",
            0x0601_0000 => "unsupported access to an object",
            0x0601_0001 => "attempt to read a write-only object",
            0x0601_0002 => "attempt to write a read-only object",
            0x0602_0000 => "object does not exist in the object dictionary",
            0x0604_0041 => "object cannot be mapped to the PDO",
            0x0604_0042 => {
                "the number and length of the objects to be mapped would exceed the PDO length"
            }
            0x0604_0043 => "general parameter incompatibility",
            0x0604_0047 => "general internal incompatibility in the device",
            0x0606_0000 => "access failed due to a hardware error",
            0x0607_0010 => "data type does not match, length of service parameter does not match",
            0x0607_0012 => "data type does not match, length of service parameter too high",
            0x0607_0013 => "data type does not match, length of service parameter too low",
            0x0609_0011 => "sub-index does not exist",
            0x0609_0030 => "invalid value for parameter (download only)",
            0x0609_0031 => "value of parameter written too high (download only)",
            0x0609_0032 => "value of parameter written too low (download only)",
            0x0609_0036 => "maximum value is less than minimum value",
            0x060A_0023 => "resource not available: SDO connection",
            0x0800_0000 => "general error",
            0x0800_0020 => "data cannot be transferred or stored to the application",
            0x0800_0021 => "data cannot be transferred or stored because of local control",
            0x0800_0022 => {
                "data cannot be transferred or stored because of the present device state"
            }
            0x0800_0023 => {
                "object dictionary dynamic generation fails or no object dictionary is present"
            }
            0x0800_0024 => "no data available",
            _ => "unknown abort code",
        }
    }
}

impl std::fmt::Display for AbortCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "0x{:08X} ({})", self.0, self.text())
    }
}

/// Why a transfer failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SdoError {
    #[error("node {node}: SDO {dir} of 0x{index:04X}:{sub:02X} aborted by the device: {code}")]
    Aborted {
        node: u8,
        dir: Direction,
        index: u16,
        sub: u8,
        code: AbortCode,
    },
    #[error("node {node}: SDO {dir} of 0x{index:04X}:{sub:02X}: no answer within {timeout_ms} ms")]
    Timeout {
        node: u8,
        dir: Direction,
        index: u16,
        sub: u8,
        timeout_ms: u64,
    },
    #[error("node {node}: SDO {dir} of 0x{index:04X}:{sub:02X}: {what} (aborted with {code})")]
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
    pub fn on_frame(&mut self, f: &Frame, now_ns: u64) -> Vec<Event> {
        if self.idle() || f.id != SDO_TX_BASE + self.node as u32 || f.extended {
            return vec![];
        }
        let d = f.data();
        if d.len() < 8 {
            return self.fail("an SDO answer shorter than 8 bytes", AbortCode::BAD_COMMAND);
        }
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
            State::Initiated if (index, sub) != (self.index, self.sub) => {
                self.fail("the answer is for another object", AbortCode::GENERAL)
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
        if self.data.len() > size.unwrap_or(MAX_OBJECT_BYTES) {
            return self.fail(
                "more data than the device announced",
                AbortCode::LENGTH_MISMATCH,
            );
        }
        if cmd & 0x01 != 0 {
            if size.is_some_and(|s| s != self.data.len()) {
                return self.fail(
                    "less data than the device announced",
                    AbortCode::LENGTH_MISMATCH,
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

/// What a device's object dictionary answers an SDO server with.
pub trait Dictionary {
    /// The value of `index:sub`, or why it cannot be read.
    fn read(&self, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode>;
    /// Writes `data` to `index:sub`, or says why not.
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode>;
}

/// The server side of one node (the emulated devices): answers one transfer at a time.
#[derive(Debug, Clone, Default)]
pub struct SdoServer {
    node: u8,
    /// A segmented transfer under way: (index, sub, upload?, data, position, next toggle).
    segmented: Option<(u16, u8, bool, Vec<u8>, usize, bool)>,
}

impl SdoServer {
    pub fn new(node: u8) -> Self {
        Self {
            node,
            segmented: None,
        }
    }

    fn tx(&self, b: [u8; 8]) -> Frame {
        sdo_frame(SDO_TX_BASE + self.node as u32, b)
    }

    fn abort(&mut self, index: u16, sub: u8, code: AbortCode) -> Option<Frame> {
        self.segmented = None;
        Some(abort_frame(
            SDO_TX_BASE + self.node as u32,
            index,
            sub,
            code,
        ))
    }

    /// A request frame; the answer, if it is one of this node's requests.
    pub fn on_frame(&mut self, f: &Frame, od: &mut dyn Dictionary) -> Option<Frame> {
        if f.id != SDO_RX_BASE + self.node as u32 || f.extended {
            return None;
        }
        let d = f.data();
        if d.len() < 8 {
            return self.abort(0, 0, AbortCode::BAD_COMMAND);
        }
        let (cmd, index, sub) = (d[0], u16::from_le_bytes([d[1], d[2]]), d[3]);
        match cmd >> 5 {
            4 => {
                self.segmented = None;
                None
            }
            1 => Some(self.initiate_download(cmd, d, index, sub, od)),
            2 => Some(self.initiate_upload(index, sub, od)),
            0 => self.download_segment(cmd, d, od),
            3 => self.upload_segment(cmd),
            _ => self.abort(index, sub, AbortCode::BAD_COMMAND),
        }
    }

    fn initiate_download(
        &mut self,
        cmd: u8,
        d: &[u8],
        index: u16,
        sub: u8,
        od: &mut dyn Dictionary,
    ) -> Frame {
        let m = mux(index, sub);
        let ok = self.tx([0x60, m[0], m[1], m[2], 0, 0, 0, 0]);
        if cmd & 0x02 != 0 {
            let n = if cmd & 0x01 != 0 {
                4 - ((cmd >> 2) & 0x03) as usize
            } else {
                4
            };
            return match od.write(index, sub, &d[4..4 + n]) {
                Ok(()) => ok,
                Err(code) => abort_frame(SDO_TX_BASE + self.node as u32, index, sub, code),
            };
        }
        let size = u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize;
        if size > MAX_OBJECT_BYTES {
            return abort_frame(
                SDO_TX_BASE + self.node as u32,
                index,
                sub,
                AbortCode::OUT_OF_MEMORY,
            );
        }
        self.segmented = Some((index, sub, false, Vec::with_capacity(size), size, false));
        ok
    }

    fn initiate_upload(&mut self, index: u16, sub: u8, od: &mut dyn Dictionary) -> Frame {
        let m = mux(index, sub);
        match od.read(index, sub) {
            Err(code) => abort_frame(SDO_TX_BASE + self.node as u32, index, sub, code),
            Ok(v) if (1..=4).contains(&v.len()) => {
                let mut b = [
                    0x43 | (((4 - v.len()) as u8) << 2),
                    m[0],
                    m[1],
                    m[2],
                    0,
                    0,
                    0,
                    0,
                ];
                b[4..4 + v.len()].copy_from_slice(&v);
                self.tx(b)
            }
            Ok(v) => {
                let s = (v.len() as u32).to_le_bytes();
                self.segmented = Some((index, sub, true, v, 0, false));
                self.tx([0x41, m[0], m[1], m[2], s[0], s[1], s[2], s[3]])
            }
        }
    }

    fn download_segment(&mut self, cmd: u8, d: &[u8], od: &mut dyn Dictionary) -> Option<Frame> {
        let Some((index, sub, false, mut data, size, toggle)) = self.segmented.take() else {
            return self.abort(0, 0, AbortCode::BAD_COMMAND);
        };
        if (cmd & 0x10 != 0) != toggle {
            return self.abort(index, sub, AbortCode::TOGGLE);
        }
        let n = 7 - ((cmd >> 1) & 0x07) as usize;
        data.extend_from_slice(&d[1..1 + n]);
        if data.len() > size {
            return self.abort(index, sub, AbortCode::LENGTH_MISMATCH);
        }
        let ack = self.tx([0x20 | ((toggle as u8) << 4), 0, 0, 0, 0, 0, 0, 0]);
        if cmd & 0x01 == 0 {
            self.segmented = Some((index, sub, false, data, size, !toggle));
            return Some(ack);
        }
        if data.len() != size {
            return self.abort(index, sub, AbortCode::LENGTH_MISMATCH);
        }
        match od.write(index, sub, &data) {
            Ok(()) => Some(ack),
            Err(code) => self.abort(index, sub, code),
        }
    }

    fn upload_segment(&mut self, cmd: u8) -> Option<Frame> {
        let Some((index, sub, true, data, pos, toggle)) = self.segmented.take() else {
            return self.abort(0, 0, AbortCode::BAD_COMMAND);
        };
        if (cmd & 0x10 != 0) != toggle {
            return self.abort(index, sub, AbortCode::TOGGLE);
        }
        let n = (data.len() - pos).min(7);
        let last = pos + n == data.len();
        let mut b = [0u8; 8];
        b[0] = ((toggle as u8) << 4) | (((7 - n) as u8) << 1) | last as u8;
        b[1..1 + n].copy_from_slice(&data[pos..pos + n]);
        if !last {
            self.segmented = Some((index, sub, true, data, pos + n, !toggle));
        }
        Some(self.tx(b))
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
