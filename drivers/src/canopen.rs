//! The CANopen (CiA 301) subset the bench uses: NMT, SYNC with counter, heartbeat, EMCY.

use crate::can_map::msg;
use crate::frame::Frame;

/// COB-ID function bases; a device's COB-ID is the base plus its node ID.
pub const COB_NMT: u32 = 0x000;
pub const COB_SYNC: u32 = 0x080;
pub const COB_EMCY: u32 = 0x080;
pub const COB_TPDO1: u32 = 0x180;
pub const COB_RPDO1: u32 = 0x200;
pub const COB_HEARTBEAT: u32 = 0x700;

/// The highest SYNC counter value; the counter runs 1..=240 and wraps to 1.
pub const SYNC_COUNTER_MAX: u8 = 240;

/// The SYNC counter that goes with cycle `cycle` (cycle 0 → 1).
pub fn sync_counter(cycle: u64) -> u8 {
    (cycle % SYNC_COUNTER_MAX as u64) as u8 + 1
}

/// The counter of cycle `cycle` with overflow value `overflow` (CiA 301 0x1019): 1..=overflow;
/// none when 0 (the SYNC carries no counter).
pub fn sync_counter_in(cycle: u64, overflow: u8) -> Option<u8> {
    (overflow > 0).then(|| (cycle % u64::from(overflow)) as u8 + 1)
}

/// A SYNC with a counter, or without one (DLC 0).
pub fn sync_frame_of(counter: Option<u8>) -> Frame {
    match counter {
        Some(c) => sync_frame(c),
        None => Frame::classic(COB_SYNC, &[]).expect("SYNC frame"),
    }
}

/// A SYNC frame's counter: `Some(None)` for a SYNC without one (DLC 0), none for a frame
/// that is not a well-formed SYNC.
pub fn parse_sync_any(frame: &Frame) -> Option<Option<u8>> {
    if frame.id == COB_SYNC && !frame.fd && frame.is_empty() {
        return Some(None);
    }
    parse_sync(frame).map(Some)
}

/// The counter after `c`.
pub fn next_sync_counter(c: u8) -> u8 {
    if c >= SYNC_COUNTER_MAX { 1 } else { c + 1 }
}

/// NMT command specifiers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtCommand {
    Start = 1,
    Stop = 2,
    PreOperational = 0x80,
    ResetNode = 0x81,
    ResetCommunication = 0x82,
}

impl NmtCommand {
    fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Start,
            2 => Self::Stop,
            0x80 => Self::PreOperational,
            0x81 => Self::ResetNode,
            0x82 => Self::ResetCommunication,
            _ => return None,
        })
    }
}

/// A device's NMT state as its heartbeat reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum NmtState {
    BootUp = 0,
    Stopped = 4,
    Operational = 5,
    PreOperational = 0x7F,
}

impl NmtState {
    /// The state for a heartbeat byte.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::BootUp,
            4 => Self::Stopped,
            5 => Self::Operational,
            0x7F => Self::PreOperational,
            _ => return None,
        })
    }
}

/// An NMT command frame; `node` 0 addresses every node.
pub fn nmt_frame(cmd: NmtCommand, node: u8) -> Frame {
    let mut d = [0u8; 2];
    msg::nmt_command::COMMAND.insert_raw(&mut d, cmd as i64);
    msg::nmt_command::NODE_ID.insert_raw(&mut d, node as i64);
    Frame::classic(COB_NMT, &d).expect("NMT frame")
}

/// Decodes an NMT command frame into (command, addressed node).
pub fn parse_nmt(frame: &Frame) -> Option<(NmtCommand, u8)> {
    if frame.id != COB_NMT || frame.len() != msg::nmt_command::DLC as usize || frame.fd {
        return None;
    }
    let cmd = msg::nmt_command::COMMAND.extract_raw(frame.data()).ok()? as u8;
    let node = msg::nmt_command::NODE_ID.extract_raw(frame.data()).ok()? as u8;
    Some((NmtCommand::from_u8(cmd)?, node))
}

/// A SYNC frame with its counter.
pub fn sync_frame(counter: u8) -> Frame {
    let mut d = [0u8; 1];
    msg::sync::COUNTER.insert_raw(&mut d, counter as i64);
    Frame::classic(COB_SYNC, &d).expect("SYNC frame")
}

/// The counter of a SYNC frame, if it is a well-formed one.
pub fn parse_sync(frame: &Frame) -> Option<u8> {
    if frame.id != COB_SYNC || frame.fd || frame.len() != msg::sync::DLC as usize {
        return None;
    }
    let c = msg::sync::COUNTER.extract_raw(frame.data()).ok()? as u8;
    (1..=SYNC_COUNTER_MAX).contains(&c).then_some(c)
}

/// A heartbeat frame from `node`.
pub fn heartbeat_frame(node: u8, state: NmtState) -> Frame {
    Frame::classic(COB_HEARTBEAT + node as u32, &[state as u8]).expect("heartbeat frame")
}

/// An emergency message: CiA 301 error code, error register and a device fault code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Emcy {
    pub error_code: u16,
    pub error_register: u8,
    pub fault_code: u8,
}

/// CiA 301 error codes used by the bench's devices.
pub mod emcy_code {
    /// Error reset / no error.
    pub const NO_ERROR: u16 = 0x0000;
    /// Generic error.
    pub const GENERIC: u16 = 0x1000;
    /// Pressure (supply) out of range: device-specific "fluid" error.
    pub const PRESSURE: u16 = 0x3100;
    /// Device hardware fault.
    pub const HARDWARE: u16 = 0x5000;
    /// Monitoring: communication (heartbeat / SYNC lost).
    pub const COMMUNICATION: u16 = 0x8100;
    /// Communication: life guard or heartbeat error (a heartbeat consumer timed out).
    pub const HEARTBEAT: u16 = 0x8130;
    /// Monitoring: control deviation.
    pub const CONTROL_DEVIATION: u16 = 0x8611;
    /// Protocol error: unexpected SYNC data length (CiA 301).
    pub const SYNC_LENGTH: u16 = 0x8240;
}

/// What an EMCY error code means (CiA 301 Table 21, "Emergency error codes", and the
/// communication and protocol codes of 0x81xx / 0x82xx); device profiles define the rest of
/// their classes (CiA 408 for valves, CiA 404 for sensors).
pub fn emcy_meaning(code: u16) -> &'static str {
    match code {
        0x0000 => "error reset or no error",
        0x8110 => "CAN overrun (objects lost)",
        0x8120 => "CAN in error passive mode",
        0x8130 => "life guard error or heartbeat error",
        0x8140 => "recovered from bus off",
        0x8150 => "CAN-ID collision",
        0x8210 => "PDO not processed due to length error",
        0x8220 => "PDO length exceeded",
        0x8230 => "DAM MPDO not processed, destination object not available",
        0x8240 => "unexpected SYNC data length",
        0x8250 => "RPDO timeout",
        _ => match code >> 8 {
            0x10 => "generic error",
            0x20..=0x2F => "current",
            0x30..=0x3F => "voltage",
            0x40..=0x4F => "temperature",
            0x50..=0x5F => "device hardware",
            0x60..=0x6F => "device software",
            0x70..=0x7F => "additional modules",
            0x80 | 0x83..=0x8F => "monitoring",
            0x81 => "communication",
            0x82 => "protocol error",
            0x90..=0x9F => "external error",
            0xF0..=0xF0 => "additional functions",
            0xFF => "device specific",
            _ => "not a CiA 301 error class",
        },
    }
}

impl Emcy {
    /// The EMCY frame from `node`.
    pub fn frame(&self, node: u8) -> Frame {
        let mut d = [0u8; 8];
        let s = &msg::valve_t_emcy::SIGNALS;
        s[0].insert_raw(&mut d, self.error_code as i64);
        s[1].insert_raw(&mut d, self.error_register as i64);
        s[2].insert_raw(&mut d, self.fault_code as i64);
        Frame::classic(COB_EMCY + node as u32, &d).expect("EMCY frame")
    }

    /// Decodes an EMCY payload (any node).
    pub fn parse(data: &[u8]) -> Option<Self> {
        if data.len() != msg::valve_t_emcy::DLC as usize {
            return None;
        }
        let s = &msg::valve_t_emcy::SIGNALS;
        Some(Self {
            error_code: s[0].extract_raw(data).ok()? as u16,
            error_register: s[1].extract_raw(data).ok()? as u8,
            fault_code: s[2].extract_raw(data).ok()? as u8,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sync_counter_runs_1_to_240_and_wraps() {
        assert_eq!(sync_counter(0), 1);
        assert_eq!(sync_counter(239), 240);
        assert_eq!(sync_counter(240), 1);
        assert_eq!(next_sync_counter(240), 1);
        assert_eq!(next_sync_counter(7), 8);
        assert_eq!(parse_sync(&sync_frame(17)), Some(17));
        assert_eq!(parse_sync(&Frame::classic(0x80, &[0]).unwrap()), None);
        assert_eq!(parse_sync(&Frame::classic(0x80, &[241]).unwrap()), None);
        assert_eq!(parse_sync(&Frame::classic(0x80, &[1, 2]).unwrap()), None);
    }

    #[test]
    fn nmt_and_emcy_round_trip() {
        let f = nmt_frame(NmtCommand::Start, 0x10);
        assert_eq!(f.data(), &[1, 0x10]);
        assert_eq!(parse_nmt(&f), Some((NmtCommand::Start, 0x10)));
        assert_eq!(parse_nmt(&Frame::classic(0, &[9, 0]).unwrap()), None);
        let e = Emcy {
            error_code: emcy_code::PRESSURE,
            error_register: 1,
            fault_code: 7,
        };
        let fr = e.frame(0x10);
        assert_eq!(fr.id, 0x90);
        assert_eq!(Emcy::parse(fr.data()), Some(e));
        assert_eq!(heartbeat_frame(0x20, NmtState::Operational).data(), &[5]);
    }
}
