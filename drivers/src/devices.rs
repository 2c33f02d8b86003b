//! Typed device codecs on top of the DBC signals: what the controller and the emulator
//! exchange, in SI units. Resolutions are the DBC's (see the README's CAN map table).

use crate::can_map::msg;
use crate::frame::Frame;
use crate::pdo::{PdoLayout, Quantity};
use crate::signal::SignalError;

pub use crate::cia408::{SpoolScale, StatusWord, ValveState, control_word};

/// Why a frame was not accepted as a device sample.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CodecError {
    #[error("wrong DLC {got}, expected {expected}")]
    WrongDlc { got: usize, expected: u8 },
    #[error("CAN FD frame where classic CAN is expected")]
    FdWhereClassic,
    #[error(transparent)]
    Signal(#[from] SignalError),
    #[error("invalid device state bits {0}")]
    BadState(u8),
    #[error("the PDO mapping carries no {0:?}")]
    NotMapped(Quantity),
}

fn check_shape(frame: &Frame, dlc: u8) -> Result<(), CodecError> {
    if frame.fd {
        return Err(CodecError::FdWhereClassic);
    }
    if frame.len() != dlc as usize {
        return Err(CodecError::WrongDlc {
            got: frame.len(),
            expected: dlc,
        });
    }
    Ok(())
}

/// The valve amplifier's RPDO: control word (0x6040) and spool set-point (0x6300:1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveCommand {
    pub control: u16,
    pub spool_cmd_v: f64,
}

impl ValveCommand {
    /// The RPDO frame; the set-point in `scale`'s increments, within ±100 %.
    pub fn encode(&self, cob_id: u32, scale: &SpoolScale) -> Result<Frame, CodecError> {
        use msg::valve_t_command as m;
        let mut d = [0u8; m::DLC as usize];
        m::CONTROL_WORD.encode(&mut d, self.control as f64)?;
        d[2..4].copy_from_slice(&scale.to_increments(self.spool_cmd_v).to_le_bytes());
        Ok(Frame::classic(cob_id, &d).expect("RPDO fits"))
    }

    /// Decodes an RPDO frame.
    pub fn decode(frame: &Frame, scale: &SpoolScale) -> Result<Self, CodecError> {
        use msg::valve_t_command as m;
        check_shape(frame, m::DLC)?;
        let d = frame.data();
        Ok(Self {
            control: m::CONTROL_WORD.decode(d)? as u16,
            spool_cmd_v: scale.to_volts(i16::from_le_bytes([d[2], d[3]])),
        })
    }
}

/// The valve amplifier's TPDO: status word, actual spool and both chamber pressures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveStatus {
    pub status: StatusWord,
    /// The SYNC counter echoed (layouts with a SYNC echo only).
    pub sync: Option<u8>,
    pub spool_v: f64,
    pub p_a_pa: f64,
    pub p_b_pa: f64,
}

/// Whether the layout's status is CiA 408's word (0x6041) or the DBC's packed byte.
fn status_is_word(layout: &PdoLayout) -> bool {
    layout
        .object_of(Quantity::Status)
        .is_some_and(|o| o.index == 0x6041)
}

impl ValveStatus {
    pub fn state(&self) -> ValveState {
        self.status.state
    }

    /// The TPDO frame in `layout`; pressures and spool are clamped into the field's range
    /// (a sensor saturates). The spool counts in `scale`'s increments.
    pub fn encode(
        &self,
        layout: &PdoLayout,
        cob_id: u32,
        scale: &SpoolScale,
    ) -> Result<Frame, CodecError> {
        let mut d = [0u8; 8];
        let status = if status_is_word(layout) {
            f64::from(self.status.to_word())
        } else {
            f64::from(self.status.to_packed())
        };
        put(layout, &mut d, Quantity::Status, status)?;
        put_sync(layout, &mut d, self.sync)?;
        let spool = f64::from(scale.to_increments(self.spool_v));
        put_raw(layout, &mut d, Quantity::SpoolActual, spool)?;
        put_saturated(layout, &mut d, Quantity::PressureA, self.p_a_pa)?;
        put_saturated(layout, &mut d, Quantity::PressureB, self.p_b_pa)?;
        frame(layout, cob_id, &d)
    }

    /// Decodes a TPDO frame in `layout`.
    pub fn decode(
        layout: &PdoLayout,
        frame: &Frame,
        scale: &SpoolScale,
    ) -> Result<Self, CodecError> {
        check_shape(frame, layout.dlc())?;
        let d = frame.data();
        let raw = get(layout, d, Quantity::Status)? as u16;
        let status = if status_is_word(layout) {
            StatusWord::from_word(raw)
        } else {
            StatusWord::from_packed(raw as u8)
        }
        .map_err(|bits| CodecError::BadState(bits as u8))?;
        Ok(Self {
            status,
            sync: get_sync(layout, d)?,
            spool_v: scale.to_volts(get_raw(layout, d, Quantity::SpoolActual)? as i16),
            p_a_pa: get(layout, d, Quantity::PressureA)?,
            p_b_pa: get(layout, d, Quantity::PressureB)?,
        })
    }
}

/// Clamps a measured value into a signal's range, as a real sensor saturates.
fn saturate(v: f64, s: &crate::signal::SignalSpec) -> f64 {
    if v.is_nan() {
        s.min.max(0.0).min(s.max)
    } else {
        v.clamp(s.min, s.max)
    }
}

/// Writes `v` into the field of `q`, if the layout maps it.
fn put(l: &PdoLayout, d: &mut [u8; 8], q: Quantity, v: f64) -> Result<(), CodecError> {
    if let Some(s) = l.field(q) {
        s.encode(d, v)?;
    }
    Ok(())
}

/// `put` after clamping into the field's range.
fn put_saturated(l: &PdoLayout, d: &mut [u8; 8], q: Quantity, v: f64) -> Result<(), CodecError> {
    match l.field(q) {
        Some(s) => put(l, d, q, saturate(v, s)),
        None => Ok(()),
    }
}

fn put_sync(l: &PdoLayout, d: &mut [u8; 8], sync: Option<u8>) -> Result<(), CodecError> {
    put(l, d, Quantity::SyncEcho, sync.unwrap_or(0) as f64)
}

/// Writes the raw integer `n` into the field of `q` (its factor undone), if mapped.
fn put_raw(l: &PdoLayout, d: &mut [u8; 8], q: Quantity, n: f64) -> Result<(), CodecError> {
    match l.field(q) {
        Some(s) => put(l, d, q, n * s.factor + s.offset),
        None => Ok(()),
    }
}

/// The raw integer of `q`'s field (its factor undone).
fn get_raw(l: &PdoLayout, d: &[u8], q: Quantity) -> Result<f64, CodecError> {
    let s = l.field(q).ok_or(CodecError::NotMapped(q))?;
    Ok(((s.decode(d)? - s.offset) / s.factor).round())
}

/// The value of `q` (which a validated layout always maps).
fn get(l: &PdoLayout, d: &[u8], q: Quantity) -> Result<f64, CodecError> {
    Ok(l.field(q).ok_or(CodecError::NotMapped(q))?.decode(d)?)
}

/// The SYNC echo, where the layout has one.
fn get_sync(l: &PdoLayout, d: &[u8]) -> Result<Option<u8>, CodecError> {
    match l.field(Quantity::SyncEcho) {
        Some(s) => Ok(Some(s.decode(d)? as u8)),
        None => Ok(None),
    }
}

fn frame(l: &PdoLayout, cob_id: u32, d: &[u8; 8]) -> Result<Frame, CodecError> {
    Ok(Frame::classic(cob_id, &d[..l.dlc() as usize]).expect("a layout fits 8 bytes"))
}

/// The load cell's TPDO (compression positive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSample {
    pub force_n: f64,
    pub status: u8,
    /// The SYNC counter echoed (layouts with a SYNC echo only).
    pub sync: Option<u8>,
}

/// A CiA 404 analogue input's status (0x6150:n), the load cell's and the supply's status
/// byte in either layout.
pub mod ai_status {
    /// The value is not valid (sensor fault, broken wire, not yet measured).
    pub const NOT_VALID: u8 = 0x01;
    /// Beyond the positive end of the input's range.
    pub const POSITIVE_OVERLOAD: u8 = 0x02;
    /// Beyond the negative end of the input's range.
    pub const NEGATIVE_OVERLOAD: u8 = 0x04;
    /// The bits the profile defines; the others are the vendor's.
    pub const DEFINED: u8 = NOT_VALID | POSITIVE_OVERLOAD | NEGATIVE_OVERLOAD;
}

impl ForceSample {
    /// The TPDO frame; beyond the range the value saturates and the overload bit of its
    /// side is set (CiA 404: positive or negative overload).
    pub fn encode(&self, layout: &PdoLayout, cob_id: u32) -> Result<Frame, CodecError> {
        let mut d = [0u8; 8];
        let spec = layout
            .field(Quantity::Force)
            .ok_or(CodecError::NotMapped(Quantity::Force))?;
        let f = saturate(self.force_n, spec);
        let status = match f.partial_cmp(&self.force_n) {
            Some(std::cmp::Ordering::Less) => self.status | ai_status::POSITIVE_OVERLOAD,
            Some(std::cmp::Ordering::Greater) => self.status | ai_status::NEGATIVE_OVERLOAD,
            _ => self.status,
        };
        put(layout, &mut d, Quantity::Force, f)?;
        put(layout, &mut d, Quantity::Status, status as f64)?;
        put_sync(layout, &mut d, self.sync)?;
        frame(layout, cob_id, &d)
    }

    /// Decodes a TPDO frame.
    pub fn decode(layout: &PdoLayout, frame: &Frame) -> Result<Self, CodecError> {
        check_shape(frame, layout.dlc())?;
        let d = frame.data();
        Ok(Self {
            force_n: get(layout, d, Quantity::Force)?,
            status: get(layout, d, Quantity::Status)? as u8,
            sync: get_sync(layout, d)?,
        })
    }
}

/// A rod position sensor's TPDO.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSample {
    pub pos_m: f64,
    pub speed_m_s: f64,
    pub status: u8,
    pub sync: Option<u8>,
}

impl PositionSample {
    /// The TPDO frame.
    pub fn encode(&self, layout: &PdoLayout, cob_id: u32) -> Result<Frame, CodecError> {
        let mut d = [0u8; 8];
        put_saturated(layout, &mut d, Quantity::Position, self.pos_m)?;
        put_saturated(layout, &mut d, Quantity::Speed, self.speed_m_s)?;
        put(layout, &mut d, Quantity::Status, self.status as f64)?;
        put_sync(layout, &mut d, self.sync)?;
        frame(layout, cob_id, &d)
    }

    /// Decodes a TPDO frame.
    pub fn decode(layout: &PdoLayout, frame: &Frame) -> Result<Self, CodecError> {
        check_shape(frame, layout.dlc())?;
        let d = frame.data();
        Ok(Self {
            pos_m: get(layout, d, Quantity::Position)?,
            speed_m_s: get(layout, d, Quantity::Speed)?,
            status: get(layout, d, Quantity::Status)? as u8,
            sync: get_sync(layout, d)?,
        })
    }
}

/// The hydraulic supply unit's TPDO (every 10th SYNC).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupplySample {
    pub p_supply_pa: f64,
    pub p_return_pa: f64,
    pub oil_temp_c: f64,
    pub status: u8,
    pub sync: Option<u8>,
}

impl SupplySample {
    /// The TPDO frame.
    pub fn encode(&self, layout: &PdoLayout, cob_id: u32) -> Result<Frame, CodecError> {
        let mut d = [0u8; 8];
        put_saturated(layout, &mut d, Quantity::SupplyPressure, self.p_supply_pa)?;
        put_saturated(layout, &mut d, Quantity::ReturnPressure, self.p_return_pa)?;
        put_saturated(layout, &mut d, Quantity::OilTemperature, self.oil_temp_c)?;
        put(layout, &mut d, Quantity::Status, self.status as f64)?;
        put_sync(layout, &mut d, self.sync)?;
        frame(layout, cob_id, &d)
    }

    /// Decodes a TPDO frame.
    pub fn decode(layout: &PdoLayout, frame: &Frame) -> Result<Self, CodecError> {
        check_shape(frame, layout.dlc())?;
        let d = frame.data();
        Ok(Self {
            p_supply_pa: get(layout, d, Quantity::SupplyPressure)?,
            p_return_pa: get(layout, d, Quantity::ReturnPressure)?,
            oil_temp_c: get(layout, d, Quantity::OilTemperature)?,
            status: get(layout, d, Quantity::Status)? as u8,
            sync: get_sync(layout, d)?,
        })
    }
}

/// Supply-unit transmission type: one TPDO every this many SYNCs.
pub const SUPPLY_SYNC_DIVIDER: u64 = 10;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nodes::Device;

    #[test]
    fn valve_status_round_trips_with_flags() {
        let s = ValveStatus {
            status: StatusWord {
                limit_touched: true,
                ..StatusWord::of(ValveState::Active)
            },
            sync: Some(12),
            spool_v: 0.1234,
            p_a_pa: 6.1e6,
            p_b_pa: 4.4e6,
        };
        let scale = SpoolScale::default();
        for l in [
            PdoLayout::hivc(Device::ValveT),
            PdoLayout::preset(crate::pdo::Preset::Cia, crate::pdo::Kind::Valve),
        ] {
            let f = s.encode(&l, 0x190, &scale).unwrap();
            let back = ValveStatus::decode(&l, &f, &scale).unwrap();
            assert_eq!(back.state(), ValveState::Active);
            assert!(back.status.limit_touched && !back.status.control_deviation);
            assert!((back.spool_v - 0.1234).abs() < 4e-4, "{}", back.spool_v);
            assert!((back.p_a_pa - 6.1e6).abs() <= 200.0);
        }
        let l = PdoLayout::hivc(Device::ValveT);
        let f = s.encode(&l, 0x190, &scale).unwrap();
        assert_eq!(ValveStatus::decode(&l, &f, &scale).unwrap().sync, Some(12));
        // the CiA layout carries 0x6041 as the profile writes it: ACTIVE is 0x000F
        let cia = PdoLayout::preset(crate::pdo::Preset::Cia, crate::pdo::Kind::Valve);
        let f = ValveStatus {
            status: StatusWord::of(ValveState::Active),
            ..s
        }
        .encode(&cia, 0x190, &scale)
        .unwrap();
        assert_eq!(&f.data()[..2], &[0x0F, 0x00]);
    }

    #[test]
    fn shapes_are_checked_before_values() {
        let f = Frame::classic(0x1A0, &[0; 5]).unwrap();
        assert_eq!(
            ForceSample::decode(&PdoLayout::hivc(Device::Force), &f),
            Err(CodecError::WrongDlc {
                got: 5,
                expected: 6
            })
        );
        let fd = Frame::fd(0x1A0, &[0; 8]).unwrap();
        assert_eq!(
            ForceSample::decode(&PdoLayout::hivc(Device::Force), &fd),
            Err(CodecError::FdWhereClassic)
        );
        // 0101: no CiA 408 state has those bits
        let bad_state = Frame::classic(0x190, &[5, 1, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(
            ValveStatus::decode(
                &PdoLayout::hivc(Device::ValveT),
                &bad_state,
                &SpoolScale::default()
            ),
            Err(CodecError::BadState(5))
        );
    }

    #[test]
    fn force_beyond_range_saturates_and_flags_overload() {
        let f = ForceSample {
            force_n: 25_000.0,
            status: 0,
            sync: Some(1),
        }
        .encode(&PdoLayout::hivc(Device::Force), 0x1A0)
        .unwrap();
        let back = ForceSample::decode(&PdoLayout::hivc(Device::Force), &f).unwrap();
        assert_eq!(back.force_n, 20_000.0);
        assert_eq!(back.status, ai_status::POSITIVE_OVERLOAD);
        let f = ForceSample {
            force_n: -25_000.0,
            status: 0,
            sync: Some(1),
        }
        .encode(&PdoLayout::hivc(Device::Force), 0x1A0)
        .unwrap();
        let back = ForceSample::decode(&PdoLayout::hivc(Device::Force), &f).unwrap();
        assert_eq!(back.force_n, -20_000.0);
        assert_eq!(back.status, ai_status::NEGATIVE_OVERLOAD);
    }

    #[test]
    fn commands_clamp_to_100_percent_in_the_devices_increments() {
        let scale = SpoolScale::default();
        let f = ValveCommand {
            control: control_word::ACTIVE,
            spool_cmd_v: 42.0,
        }
        .encode(0x210, &scale)
        .unwrap();
        assert_eq!(f.data(), &[0x07, 0x00, 0x00, 0x40], "0x0007, 16384");
        let back = ValveCommand::decode(&f, &scale).unwrap();
        assert_eq!(back.spool_cmd_v, 10.0);
        assert_eq!(back.control, control_word::ACTIVE);
        let f = ValveCommand {
            control: control_word::ACTIVE,
            spool_cmd_v: -2.5,
        }
        .encode(0x210, &scale)
        .unwrap();
        assert_eq!(i16::from_le_bytes([f.data()[2], f.data()[3]]), -4096);
    }
}
