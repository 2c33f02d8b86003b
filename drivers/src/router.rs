//! Turns received frames into typed messages for one side of the bus, or into a counted
//! rejection with its reason. Never panics, never passes a wrong value on.

use crate::canopen::{self, COB_HEARTBEAT, Emcy, NmtCommand, NmtState};
use crate::devices::{
    CodecError, ForceSample, PositionSample, SpoolScale, SupplySample, ValveCommand, ValveStatus,
};
use crate::frame::Frame;
use crate::nodes::{Device, NodeIds, PerDevice};
use crate::pdo::PdoLayout;
use crate::signal::SignalError;

/// Why a received frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RejectReason {
    UnknownId,
    WrongDlc,
    FdWhereClassic,
    OutOfRange,
    StaleSync,
    BadContent,
}

impl RejectReason {
    /// Every reason, index = `as usize`.
    pub const ALL: [RejectReason; 6] = [
        RejectReason::UnknownId,
        RejectReason::WrongDlc,
        RejectReason::FdWhereClassic,
        RejectReason::OutOfRange,
        RejectReason::StaleSync,
        RejectReason::BadContent,
    ];

    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::UnknownId => "unknown_id",
            RejectReason::WrongDlc => "wrong_dlc",
            RejectReason::FdWhereClassic => "fd_where_classic",
            RejectReason::OutOfRange => "out_of_range",
            RejectReason::StaleSync => "stale_sync",
            RejectReason::BadContent => "bad_content",
        }
    }
}

impl From<CodecError> for RejectReason {
    fn from(e: CodecError) -> Self {
        match e {
            CodecError::WrongDlc { .. } => RejectReason::WrongDlc,
            CodecError::FdWhereClassic => RejectReason::FdWhereClassic,
            CodecError::Signal(SignalError::OutOfRange { .. }) => RejectReason::OutOfRange,
            CodecError::Signal(_) | CodecError::BadState(_) | CodecError::NotMapped(_) => {
                RejectReason::BadContent
            }
        }
    }
}

/// Rejected frames per reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectCounters(pub [u64; 6]);

impl RejectCounters {
    /// Counts one rejection.
    pub fn count(&mut self, r: RejectReason) {
        self.0[r as usize] += 1;
    }

    /// The count for one reason.
    pub fn get(&self, r: RejectReason) -> u64 {
        self.0[r as usize]
    }

    /// All rejections.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }
}

impl serde::Serialize for RejectCounters {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(6))?;
        for r in RejectReason::ALL {
            m.serialize_entry(r.name(), &self.get(r))?;
        }
        m.end()
    }
}

/// What the controller receives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToController {
    Valve(Device, ValveStatus),
    Force(ForceSample),
    Position(Device, PositionSample),
    Supply(SupplySample),
    Heartbeat(Device, NmtState),
    Emcy(Device, Emcy),
}

/// The controller's decoder: node IDs and each device's TPDO layout.
#[derive(Debug, Clone, Copy)]
pub struct ControllerRouter {
    pub nodes: NodeIds,
    pub layouts: PerDevice<PdoLayout>,
    /// Each valve's spool scaling (its 0x6311:1, read at boot), tested valve first.
    pub spool: [SpoolScale; 2],
}

impl ControllerRouter {
    /// The router for the DBC layouts (`Preset::Hivc`).
    pub fn hivc(nodes: NodeIds) -> Self {
        Self {
            nodes,
            layouts: PerDevice::from_fn(PdoLayout::hivc),
            spool: [SpoolScale::default(); 2],
        }
    }

    /// Decodes one frame. `expected_sync` is the counter of the SYNC whose TPDOs are being
    /// collected; a TPDO with another echo is `StaleSync` (a layout without an echo is
    /// checked by reception timing instead, in the I/O stage).
    pub fn decode(&self, frame: &Frame, expected_sync: u8) -> Result<ToController, RejectReason> {
        let n = &self.nodes;
        for (i, dev) in Device::ALL.into_iter().enumerate() {
            if frame.id == n.tpdo(dev) {
                let l = &self.layouts[i];
                let msg = match dev {
                    Device::ValveT | Device::ValveD => {
                        let scale = &self.spool[(dev == Device::ValveD) as usize];
                        let s = ValveStatus::decode(l, frame, scale)?;
                        check_sync(s.sync, expected_sync)?;
                        ToController::Valve(dev, s)
                    }
                    Device::Force => {
                        let s = ForceSample::decode(l, frame)?;
                        check_sync(s.sync, expected_sync)?;
                        ToController::Force(s)
                    }
                    Device::PositionT | Device::PositionD => {
                        let s = PositionSample::decode(l, frame)?;
                        check_sync(s.sync, expected_sync)?;
                        ToController::Position(dev, s)
                    }
                    Device::Supply => {
                        let s = SupplySample::decode(l, frame)?;
                        check_sync(s.sync, expected_sync)?;
                        ToController::Supply(s)
                    }
                };
                return Ok(msg);
            }
            if frame.id == n.heartbeat(dev) {
                if frame.fd {
                    return Err(RejectReason::FdWhereClassic);
                }
                if frame.len() != 1 {
                    return Err(RejectReason::WrongDlc);
                }
                let st = NmtState::from_u8(frame.data()[0]).ok_or(RejectReason::BadContent)?;
                return Ok(ToController::Heartbeat(dev, st));
            }
            if frame.id == n.emcy(dev) {
                if frame.fd {
                    return Err(RejectReason::FdWhereClassic);
                }
                let e = Emcy::parse(frame.data()).ok_or(RejectReason::WrongDlc)?;
                return Ok(ToController::Emcy(dev, e));
            }
        }
        Err(RejectReason::UnknownId)
    }
}

fn check_sync(echo: Option<u8>, expected: u8) -> Result<(), RejectReason> {
    if echo.is_none_or(|e| e == expected) {
        Ok(())
    } else {
        Err(RejectReason::StaleSync)
    }
}

/// What the devices receive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToDevices {
    Nmt(NmtCommand, u8),
    /// A SYNC, with its counter if it carries one.
    Sync(Option<u8>),
    ValveCommand(Device, ValveCommand),
    ControllerHeartbeat(NmtState),
}

/// The devices' (emulator's) decoder.
#[derive(Debug, Clone, Copy)]
pub struct DeviceRouter {
    pub nodes: NodeIds,
    /// Each valve's spool scaling (its own 0x6311:1), tested valve first.
    pub spool: [SpoolScale; 2],
}

impl DeviceRouter {
    /// Decodes one frame.
    pub fn decode(&self, frame: &Frame) -> Result<ToDevices, RejectReason> {
        let n = &self.nodes;
        if frame.id == canopen::COB_NMT {
            return canopen::parse_nmt(frame)
                .map(|(c, node)| ToDevices::Nmt(c, node))
                .ok_or(shape_reason(frame, 2));
        }
        if frame.id == canopen::COB_SYNC {
            return canopen::parse_sync_any(frame)
                .map(ToDevices::Sync)
                .ok_or(shape_reason(frame, 1));
        }
        for (i, dev) in [Device::ValveT, Device::ValveD].into_iter().enumerate() {
            if frame.id == n.rpdo(dev) {
                let cmd = ValveCommand::decode(frame, &self.spool[i])?;
                return Ok(ToDevices::ValveCommand(dev, cmd));
            }
        }
        if frame.id == COB_HEARTBEAT + n.controller as u32 {
            if frame.len() != 1 || frame.fd {
                return Err(shape_reason(frame, 1));
            }
            return NmtState::from_u8(frame.data()[0])
                .map(ToDevices::ControllerHeartbeat)
                .ok_or(RejectReason::BadContent);
        }
        // Other devices' TPDOs, heartbeats and EMCYs are on the bus too: not for us, not an error.
        Err(RejectReason::UnknownId)
    }
}

fn shape_reason(frame: &Frame, dlc: usize) -> RejectReason {
    if frame.fd {
        RejectReason::FdWhereClassic
    } else if frame.len() != dlc {
        RejectReason::WrongDlc
    } else {
        RejectReason::BadContent
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::devices::ValveState;
    use proptest::prelude::*;

    fn router() -> ControllerRouter {
        ControllerRouter::hivc(NodeIds::default())
    }

    #[test]
    fn tpdos_from_another_sync_are_stale() {
        let s = ForceSample {
            force_n: 12.0,
            status: 0,
            sync: Some(5),
        };
        let f = s.encode(&PdoLayout::hivc(Device::Force), 0x1A0).unwrap();
        assert!(matches!(router().decode(&f, 5), Ok(ToController::Force(_))));
        assert_eq!(router().decode(&f, 6), Err(RejectReason::StaleSync));
    }

    #[test]
    fn each_malformation_has_its_reason() {
        let r = router();
        assert_eq!(
            r.decode(&Frame::classic(0x555, &[]).unwrap(), 1),
            Err(RejectReason::UnknownId)
        );
        assert_eq!(
            r.decode(&Frame::classic(0x1B0, &[0; 7]).unwrap(), 1),
            Err(RejectReason::WrongDlc)
        );
        assert_eq!(
            r.decode(&Frame::fd(0x1B0, &[0; 8]).unwrap(), 1),
            Err(RejectReason::FdWhereClassic)
        );
        // position 0x7FFFFFFF * 0.1 um = 214 m: out of range
        assert_eq!(
            r.decode(
                &Frame::classic(0x1B0, &[0xFF, 0xFF, 0xFF, 0x7F, 0, 0, 0, 1]).unwrap(),
                1
            ),
            Err(RejectReason::OutOfRange)
        );
        assert_eq!(
            r.decode(&Frame::classic(0x710, &[9]).unwrap(), 1),
            Err(RejectReason::BadContent)
        );
        let v = ValveStatus {
            status: crate::cia408::StatusWord::of(ValveState::Hold),
            sync: Some(1),
            spool_v: 0.0,
            p_a_pa: 5e6,
            p_b_pa: 5e6,
        };
        assert!(matches!(
            r.decode(
                &v.encode(
                    &PdoLayout::hivc(Device::ValveD),
                    0x191,
                    &SpoolScale::default()
                )
                .unwrap(),
                1
            ),
            Ok(ToController::Valve(Device::ValveD, _))
        ));
    }

    #[test]
    fn counters_count_per_reason() {
        let mut c = RejectCounters::default();
        c.count(RejectReason::WrongDlc);
        c.count(RejectReason::WrongDlc);
        c.count(RejectReason::UnknownId);
        assert_eq!(c.get(RejectReason::WrongDlc), 2);
        assert_eq!(c.total(), 3);
    }

    proptest! {
        /// Any frame whatsoever decodes to a message or a reason; never a panic.
        #[test]
        fn arbitrary_frames_never_panic(id in 0u32..0x800, data in proptest::collection::vec(any::<u8>(), 0..=8), sync in 1u8..=240) {
            let f = Frame::classic(id, &data).unwrap();
            let _ = router().decode(&f, sync);
            let _ = DeviceRouter {
                nodes: NodeIds::default(),
                spool: [SpoolScale::default(); 2],
            }.decode(&f);
        }
    }
}
