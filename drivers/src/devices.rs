//! Typed device codecs on top of the DBC signals: what the controller and the emulator
//! exchange, in SI units. Resolutions are the DBC's (see the README's CAN map table).

use crate::can_map::msg;
use crate::frame::Frame;
use crate::signal::SignalError;

/// The valve amplifier's device state (CiA 408-like).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum ValveState {
    NotReady = 0,
    Disabled = 1,
    Hold = 2,
    Active = 3,
    Fault = 4,
}

impl ValveState {
    fn from_bits(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::NotReady,
            1 => Self::Disabled,
            2 => Self::Hold,
            3 => Self::Active,
            4 => Self::Fault,
            _ => return None,
        })
    }
}

/// Control word bits of the valve RPDO.
pub mod control_word {
    /// Enable the spool command (DISABLED → ACTIVE).
    pub const ENABLE: u16 = 0x0001;
    /// Hold: spool to the fail-safe position, stay enabled.
    pub const HOLD: u16 = 0x0002;
    /// Leave FAULT on a rising edge.
    pub const FAULT_RESET: u16 = 0x0080;
}

const STATUS_LIMIT: u8 = 0x08;
const STATUS_DEVIATION: u8 = 0x10;
const STATUS_FAIL_SAFE: u8 = 0x20;
const STATUS_STATE_MASK: u8 = 0x07;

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

/// The valve amplifier's RPDO: control word and spool command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveCommand {
    pub control: u16,
    pub spool_cmd_v: f64,
}

impl ValveCommand {
    /// The RPDO frame; the command is clamped to the DBC's ±10 V first.
    pub fn encode(&self, cob_id: u32) -> Result<Frame, CodecError> {
        use msg::valve_t_command as m;
        let mut d = [0u8; m::DLC as usize];
        m::CONTROL_WORD.encode(&mut d, self.control as f64)?;
        let v = if self.spool_cmd_v.is_nan() {
            0.0
        } else {
            self.spool_cmd_v
                .clamp(m::SPOOL_COMMAND.min, m::SPOOL_COMMAND.max)
        };
        m::SPOOL_COMMAND.encode(&mut d, v)?;
        Ok(Frame::classic(cob_id, &d).expect("RPDO fits"))
    }

    /// Decodes an RPDO frame.
    pub fn decode(frame: &Frame) -> Result<Self, CodecError> {
        use msg::valve_t_command as m;
        check_shape(frame, m::DLC)?;
        Ok(Self {
            control: m::CONTROL_WORD.decode(frame.data())? as u16,
            spool_cmd_v: m::SPOOL_COMMAND.decode(frame.data())?,
        })
    }
}

/// The valve amplifier's TPDO: status, actual spool and both chamber pressures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveStatus {
    pub state: ValveState,
    pub limit_touched: bool,
    pub control_deviation: bool,
    pub fail_safe: bool,
    pub sync: u8,
    pub spool_v: f64,
    pub p_a_pa: f64,
    pub p_b_pa: f64,
}

impl ValveStatus {
    /// The TPDO frame; pressures and spool are clamped into the DBC range (a sensor saturates).
    pub fn encode(&self, cob_id: u32) -> Result<Frame, CodecError> {
        use msg::valve_t_status as m;
        let mut d = [0u8; m::DLC as usize];
        let mut status = self.state as u8;
        if self.limit_touched {
            status |= STATUS_LIMIT;
        }
        if self.control_deviation {
            status |= STATUS_DEVIATION;
        }
        if self.fail_safe {
            status |= STATUS_FAIL_SAFE;
        }
        m::STATUS_WORD.encode(&mut d, status as f64)?;
        m::SYNC_ECHO.encode(&mut d, self.sync as f64)?;
        m::SPOOL_ACTUAL.encode(&mut d, saturate(self.spool_v, &m::SPOOL_ACTUAL))?;
        m::PRESSURE_A.encode(&mut d, saturate(self.p_a_pa, &m::PRESSURE_A))?;
        m::PRESSURE_B.encode(&mut d, saturate(self.p_b_pa, &m::PRESSURE_B))?;
        Ok(Frame::classic(cob_id, &d).expect("TPDO fits"))
    }

    /// Decodes a TPDO frame.
    pub fn decode(frame: &Frame) -> Result<Self, CodecError> {
        use msg::valve_t_status as m;
        check_shape(frame, m::DLC)?;
        let d = frame.data();
        let status = m::STATUS_WORD.decode(d)? as u8;
        let state = ValveState::from_bits(status & STATUS_STATE_MASK)
            .ok_or(CodecError::BadState(status & STATUS_STATE_MASK))?;
        Ok(Self {
            state,
            limit_touched: status & STATUS_LIMIT != 0,
            control_deviation: status & STATUS_DEVIATION != 0,
            fail_safe: status & STATUS_FAIL_SAFE != 0,
            sync: m::SYNC_ECHO.decode(d)? as u8,
            spool_v: m::SPOOL_ACTUAL.decode(d)?,
            p_a_pa: m::PRESSURE_A.decode(d)?,
            p_b_pa: m::PRESSURE_B.decode(d)?,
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

/// The load cell's TPDO (compression positive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSample {
    pub force_n: f64,
    pub status: u8,
    pub sync: u8,
}

/// Force status bits.
pub mod force_status {
    pub const OVERLOAD: u8 = 0x01;
    pub const SENSOR_FAULT: u8 = 0x02;
}

impl ForceSample {
    /// The TPDO frame; beyond the range the value saturates and the overload bit is set.
    pub fn encode(&self, cob_id: u32) -> Result<Frame, CodecError> {
        use msg::force_sensor_sample as m;
        let mut d = [0u8; m::DLC as usize];
        let f = saturate(self.force_n, &m::FORCE);
        let status = if f != self.force_n {
            self.status | force_status::OVERLOAD
        } else {
            self.status
        };
        m::FORCE.encode(&mut d, f)?;
        m::STATUS.encode(&mut d, status as f64)?;
        m::SYNC_ECHO.encode(&mut d, self.sync as f64)?;
        Ok(Frame::classic(cob_id, &d).expect("TPDO fits"))
    }

    /// Decodes a TPDO frame.
    pub fn decode(frame: &Frame) -> Result<Self, CodecError> {
        use msg::force_sensor_sample as m;
        check_shape(frame, m::DLC)?;
        let d = frame.data();
        Ok(Self {
            force_n: m::FORCE.decode(d)?,
            status: m::STATUS.decode(d)? as u8,
            sync: m::SYNC_ECHO.decode(d)? as u8,
        })
    }
}

/// A rod position sensor's TPDO.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSample {
    pub pos_m: f64,
    pub speed_m_s: f64,
    pub status: u8,
    pub sync: u8,
}

impl PositionSample {
    /// The TPDO frame.
    pub fn encode(&self, cob_id: u32) -> Result<Frame, CodecError> {
        use msg::position_t_sample as m;
        let mut d = [0u8; m::DLC as usize];
        m::POSITION.encode(&mut d, saturate(self.pos_m, &m::POSITION))?;
        m::SPEED.encode(&mut d, saturate(self.speed_m_s, &m::SPEED))?;
        m::STATUS.encode(&mut d, self.status as f64)?;
        m::SYNC_ECHO.encode(&mut d, self.sync as f64)?;
        Ok(Frame::classic(cob_id, &d).expect("TPDO fits"))
    }

    /// Decodes a TPDO frame.
    pub fn decode(frame: &Frame) -> Result<Self, CodecError> {
        use msg::position_t_sample as m;
        check_shape(frame, m::DLC)?;
        let d = frame.data();
        Ok(Self {
            pos_m: m::POSITION.decode(d)?,
            speed_m_s: m::SPEED.decode(d)?,
            status: m::STATUS.decode(d)? as u8,
            sync: m::SYNC_ECHO.decode(d)? as u8,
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
    pub sync: u8,
}

impl SupplySample {
    /// The TPDO frame.
    pub fn encode(&self, cob_id: u32) -> Result<Frame, CodecError> {
        use msg::supply_unit_sample as m;
        let mut d = [0u8; m::DLC as usize];
        m::SUPPLY_PRESSURE.encode(&mut d, saturate(self.p_supply_pa, &m::SUPPLY_PRESSURE))?;
        m::RETURN_PRESSURE.encode(&mut d, saturate(self.p_return_pa, &m::RETURN_PRESSURE))?;
        m::OIL_TEMPERATURE.encode(&mut d, saturate(self.oil_temp_c, &m::OIL_TEMPERATURE))?;
        m::STATUS.encode(&mut d, self.status as f64)?;
        m::SYNC_ECHO.encode(&mut d, self.sync as f64)?;
        Ok(Frame::classic(cob_id, &d).expect("TPDO fits"))
    }

    /// Decodes a TPDO frame.
    pub fn decode(frame: &Frame) -> Result<Self, CodecError> {
        use msg::supply_unit_sample as m;
        check_shape(frame, m::DLC)?;
        let d = frame.data();
        Ok(Self {
            p_supply_pa: m::SUPPLY_PRESSURE.decode(d)?,
            p_return_pa: m::RETURN_PRESSURE.decode(d)?,
            oil_temp_c: m::OIL_TEMPERATURE.decode(d)?,
            status: m::STATUS.decode(d)? as u8,
            sync: m::SYNC_ECHO.decode(d)? as u8,
        })
    }
}

/// Supply-unit transmission type: one TPDO every this many SYNCs.
pub const SUPPLY_SYNC_DIVIDER: u64 = 10;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn valve_status_round_trips_with_flags() {
        let s = ValveStatus {
            state: ValveState::Active,
            limit_touched: true,
            control_deviation: false,
            fail_safe: true,
            sync: 12,
            spool_v: 0.1234,
            p_a_pa: 6.1e6,
            p_b_pa: 4.4e6,
        };
        let f = s.encode(0x190).unwrap();
        let back = ValveStatus::decode(&f).unwrap();
        assert_eq!(back.state, ValveState::Active);
        assert!(back.limit_touched && back.fail_safe && !back.control_deviation);
        assert_eq!(back.sync, 12);
        assert!((back.spool_v - 0.1234).abs() < 2e-4);
        assert!((back.p_a_pa - 6.1e6).abs() <= 200.0);
    }

    #[test]
    fn shapes_are_checked_before_values() {
        let f = Frame::classic(0x1A0, &[0; 5]).unwrap();
        assert_eq!(
            ForceSample::decode(&f),
            Err(CodecError::WrongDlc {
                got: 5,
                expected: 6
            })
        );
        let fd = Frame::fd(0x1A0, &[0; 8]).unwrap();
        assert_eq!(ForceSample::decode(&fd), Err(CodecError::FdWhereClassic));
        let bad_state = Frame::classic(0x190, &[7, 1, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(
            ValveStatus::decode(&bad_state),
            Err(CodecError::BadState(7))
        );
    }

    #[test]
    fn force_beyond_range_saturates_and_flags_overload() {
        let f = ForceSample {
            force_n: 25_000.0,
            status: 0,
            sync: 1,
        }
        .encode(0x1A0)
        .unwrap();
        let back = ForceSample::decode(&f).unwrap();
        assert_eq!(back.force_n, 20_000.0);
        assert_eq!(back.status & force_status::OVERLOAD, force_status::OVERLOAD);
    }

    #[test]
    fn commands_clamp_to_full_scale() {
        let f = ValveCommand {
            control: control_word::ENABLE,
            spool_cmd_v: 42.0,
        }
        .encode(0x210)
        .unwrap();
        let back = ValveCommand::decode(&f).unwrap();
        assert!((back.spool_cmd_v - 9.99969482421875).abs() < 1e-12);
        assert_eq!(back.control, control_word::ENABLE);
    }
}
