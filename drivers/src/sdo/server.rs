//! The SDO server of one node (the emulated devices): expedited and segmented transfers
//! from a `Dictionary`, one at a time. Block transfers are not supported: their initiate
//! requests are answered with abort 0x05040001, as CiA 301 has a server do with a command
//! specifier it does not know.

use super::{AbortCode, MAX_OBJECT_BYTES, SDO_RX_BASE, SDO_TX_BASE, abort_frame, mux, sdo_frame};
use crate::frame::Frame;

/// What a device's object dictionary answers an SDO server with.
pub trait Dictionary {
    /// The value of `index:sub`, or why it cannot be read.
    fn read(&self, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode>;
    /// Writes `data` to `index:sub`, or says why not.
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode>;
}

/// A segmented transfer under way.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Transfer {
    /// Download: what came so far, the size the initiate indicated (s = 1), the next toggle.
    Down {
        index: u16,
        sub: u8,
        data: Vec<u8>,
        size: Option<usize>,
        toggle: bool,
    },
    /// Upload: the object, how much of it was sent, the next toggle.
    Up {
        index: u16,
        sub: u8,
        data: Vec<u8>,
        pos: usize,
        toggle: bool,
    },
}

/// The server side of one node (the emulated devices): answers one transfer at a time.
#[derive(Debug, Clone, Default)]
pub struct SdoServer {
    node: u8,
    transfer: Option<Transfer>,
}

impl SdoServer {
    pub fn new(node: u8) -> Self {
        Self {
            node,
            transfer: None,
        }
    }

    fn tx(&self, b: [u8; 8]) -> Frame {
        sdo_frame(SDO_TX_BASE + self.node as u32, b)
    }

    /// Ends any transfer; the abort frame for `index:sub` with `code`.
    fn abort(&mut self, index: u16, sub: u8, code: AbortCode) -> Frame {
        self.transfer = None;
        abort_frame(SDO_TX_BASE + self.node as u32, index, sub, code)
    }

    /// The multiplexer of the transfer under way (0:0 without one).
    fn current(&self) -> (u16, u8) {
        match &self.transfer {
            Some(Transfer::Down { index, sub, .. } | Transfer::Up { index, sub, .. }) => {
                (*index, *sub)
            }
            None => (0, 0),
        }
    }

    /// A request frame; the answer, if it is one of this node's requests.
    ///
    /// A frame whose length is not 8 is ignored (no answer, the transfer under way goes on):
    /// CiA 301 SDO frames have 8 data bytes, so a shorter one is not a request of this
    /// transfer (a stray or foreign frame on the COB-ID), and CANopenNode ignores it too
    /// rather than aborting a transfer that is going well. A new initiate request ends any
    /// transfer under way and starts its own; a client's abort ends it without an answer.
    pub fn on_frame(&mut self, f: &Frame, od: &mut dyn Dictionary) -> Option<Frame> {
        if f.id != SDO_RX_BASE + self.node as u32 || f.extended {
            return None;
        }
        let Ok(d) = <[u8; 8]>::try_from(f.data()) else {
            return None;
        };
        let (cmd, index, sub) = (d[0], u16::from_le_bytes([d[1], d[2]]), d[3]);
        match cmd >> 5 {
            4 => {
                self.transfer = None;
                None
            }
            1 => Some(self.initiate_download(&d, index, sub, od)),
            2 => Some(self.initiate_upload(index, sub, od)),
            0 => Some(self.download_segment(&d, od)),
            3 => Some(self.upload_segment(cmd)),
            // 5: block upload, 6: block download (not supported here), 7: no such command
            _ => Some(self.abort(index, sub, AbortCode::BAD_COMMAND)),
        }
    }

    /// Initiate download (CiA 301 §7.2.4.3.3): e = 1 expedited, 4 − n bytes with s = 1, all
    /// 4 with s = 0 (size not indicated); e = 0 segmented, bytes 4..8 the size if s = 1, no
    /// size (the segments up to c = 1 decide) if s = 0.
    fn initiate_download(
        &mut self,
        d: &[u8; 8],
        index: u16,
        sub: u8,
        od: &mut dyn Dictionary,
    ) -> Frame {
        self.transfer = None;
        let cmd = d[0];
        let (expedited, sized) = (cmd & 0x02 != 0, cmd & 0x01 != 0);
        let m = mux(index, sub);
        let ok = self.tx([0x60, m[0], m[1], m[2], 0, 0, 0, 0]);
        if expedited {
            let n = if sized {
                4 - ((cmd >> 2) & 0x03) as usize
            } else {
                4
            };
            return match od.write(index, sub, &d[4..4 + n]) {
                Ok(()) => ok,
                Err(code) => self.abort(index, sub, code),
            };
        }
        let size = sized.then(|| u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize);
        if size.is_some_and(|s| s > MAX_OBJECT_BYTES) {
            return self.abort(index, sub, AbortCode::OUT_OF_MEMORY);
        }
        self.transfer = Some(Transfer::Down {
            index,
            sub,
            data: Vec::with_capacity(size.unwrap_or(0)),
            size,
            toggle: false,
        });
        ok
    }

    fn initiate_upload(&mut self, index: u16, sub: u8, od: &mut dyn Dictionary) -> Frame {
        self.transfer = None;
        let m = mux(index, sub);
        match od.read(index, sub) {
            Err(code) => self.abort(index, sub, code),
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
                self.transfer = Some(Transfer::Up {
                    index,
                    sub,
                    data: v,
                    pos: 0,
                    toggle: false,
                });
                self.tx([0x41, m[0], m[1], m[2], s[0], s[1], s[2], s[3]])
            }
        }
    }

    /// A download segment: with a size indicated, exactly that many bytes must come (else
    /// 0x06070010); without, as many as the segments carry, up to `MAX_OBJECT_BYTES` (else
    /// out of memory, 0x05040005).
    fn download_segment(&mut self, d: &[u8; 8], od: &mut dyn Dictionary) -> Frame {
        let (cur_index, cur_sub) = self.current();
        let Some(Transfer::Down {
            index,
            sub,
            mut data,
            size,
            toggle,
        }) = self.transfer.take()
        else {
            return self.abort(cur_index, cur_sub, AbortCode::BAD_COMMAND);
        };
        let cmd = d[0];
        if (cmd & 0x10 != 0) != toggle {
            return self.abort(index, sub, AbortCode::TOGGLE);
        }
        let n = 7 - ((cmd >> 1) & 0x07) as usize;
        data.extend_from_slice(&d[1..1 + n]);
        let last = cmd & 0x01 != 0;
        match size {
            Some(s) if data.len() > s || (last && data.len() != s) => {
                return self.abort(index, sub, AbortCode::LENGTH_MISMATCH);
            }
            None if data.len() > MAX_OBJECT_BYTES => {
                return self.abort(index, sub, AbortCode::OUT_OF_MEMORY);
            }
            _ => {}
        }
        let ack = self.tx([0x20 | ((toggle as u8) << 4), 0, 0, 0, 0, 0, 0, 0]);
        if !last {
            self.transfer = Some(Transfer::Down {
                index,
                sub,
                data,
                size,
                toggle: !toggle,
            });
            return ack;
        }
        match od.write(index, sub, &data) {
            Ok(()) => ack,
            Err(code) => self.abort(index, sub, code),
        }
    }

    fn upload_segment(&mut self, cmd: u8) -> Frame {
        let (cur_index, cur_sub) = self.current();
        let Some(Transfer::Up {
            index,
            sub,
            data,
            pos,
            toggle,
        }) = self.transfer.take()
        else {
            return self.abort(cur_index, cur_sub, AbortCode::BAD_COMMAND);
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
            self.transfer = Some(Transfer::Up {
                index,
                sub,
                data,
                pos: pos + n,
                toggle: !toggle,
            });
        }
        self.tx(b)
    }
}
