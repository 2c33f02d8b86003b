//! What one cycle received: the latest measurements (`Sample`) and what arrived this cycle
//! (`Inbox`). Folding a decoded message in is a pure function.

use drivers::canopen::{NmtState, emcy_code};
use drivers::devices::ValveState;
use drivers::nodes::{Device, PerDevice};
use drivers::router::ToController;

/// Latest decoded measurements (held from the last cycle a device answered).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    pub force_n: f64,
    pub x_t_m: f64,
    pub v_t_m_s: f64,
    pub x_d_m: f64,
    pub p_a_t_pa: f64,
    pub p_b_t_pa: f64,
    pub p_a_d_pa: f64,
    pub p_b_d_pa: f64,
    pub p_s_pa: f64,
    pub valve_state: [Option<ValveState>; 2],
    /// Each valve's last CiA 408 status word (0x6041), its flags included (limit touched,
    /// control deviation).
    pub valve_word: [u16; 2],
    /// The load cell's and the supply's CiA 404 input status (0x6150 bits: not valid,
    /// positive and negative overload).
    pub force_status: u8,
    pub supply_status: u8,
}

/// An EMCY that reports an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EmcyEvent {
    pub device: Device,
    pub error_code: u16,
    /// The device's error register (0x1001) as the EMCY carries it.
    pub error_register: u8,
    pub fault_code: u8,
}

/// What arrived in one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Inbox {
    /// A TPDO of the current SYNC arrived, per device (`Device::ALL` order).
    pub got: PerDevice<bool>,
    /// A heartbeat arrived, with its NMT state, per device.
    pub heartbeat: PerDevice<Option<NmtState>>,
    /// A boot-up message arrived (the device reset itself), per device; kept even when the
    /// pre-operational heartbeat follows it in the same cycle.
    pub boot_up: PerDevice<bool>,
    /// The first error EMCY of the cycle.
    pub emcy: Option<EmcyEvent>,
    /// Frames received (any).
    pub frames: u32,
}

/// The index of `d` in `Device::ALL`.
pub fn dev_index(d: Device) -> usize {
    d as usize
}

/// Folds one decoded message into the sample and the inbox.
pub fn apply(m: ToController, s: &mut Sample, inbox: &mut Inbox) {
    match m {
        ToController::Valve(d, v) => {
            inbox.got[dev_index(d)] = true;
            if d == Device::ValveT {
                (s.p_a_t_pa, s.p_b_t_pa) = (v.p_a_pa, v.p_b_pa);
            } else {
                (s.p_a_d_pa, s.p_b_d_pa) = (v.p_a_pa, v.p_b_pa);
            }
            let i = (d == Device::ValveD) as usize;
            s.valve_state[i] = Some(v.state());
            s.valve_word[i] = v.status.to_word();
        }
        ToController::Force(f) => {
            inbox.got[dev_index(Device::Force)] = true;
            s.force_n = f.force_n;
            s.force_status = f.status;
        }
        ToController::Position(d, p) => {
            inbox.got[dev_index(d)] = true;
            if d == Device::PositionT {
                (s.x_t_m, s.v_t_m_s) = (p.pos_m, p.speed_m_s);
            } else {
                s.x_d_m = p.pos_m;
            }
        }
        ToController::Supply(p) => {
            inbox.got[dev_index(Device::Supply)] = true;
            s.p_s_pa = p.p_supply_pa;
            s.supply_status = p.status;
        }
        ToController::Heartbeat(d, st) => {
            inbox.heartbeat[dev_index(d)] = Some(st);
            inbox.boot_up[dev_index(d)] |= st == NmtState::BootUp;
        }
        ToController::Emcy(d, e) => {
            if e.error_code != emcy_code::NO_ERROR && inbox.emcy.is_none() {
                inbox.emcy = Some(EmcyEvent {
                    device: d,
                    error_code: e.error_code,
                    error_register: e.error_register,
                    fault_code: e.fault_code,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_indices_follow_device_all() {
        for (i, d) in Device::ALL.iter().enumerate() {
            assert_eq!(dev_index(*d), i);
        }
    }
}
