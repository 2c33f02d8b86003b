//! Fault injection: a schedule of faults in bench time, from a profile's `faults` section or
//! from the command line (`--fault KIND:DEVICE@AT_S[+DURATION_S][*VALUE]`). Pure data; the
//! emulator asks it what is active at a given time, so lock-step fault runs stay deterministic.

use drivers::nodes::Device;
use serde::{Deserialize, Serialize};

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The device falls silent: no TPDO, no heartbeat.
    Dropout,
    /// The device keeps sending the value it had when the fault began.
    Stuck,
    /// Every sensor's noise σ is multiplied by `value` (default 50).
    NoiseBurst,
    /// The device's TPDOs arrive `value` cycles late (default 3).
    LateTpdo,
    /// The device's TPDO is sent one byte short.
    WrongDlc,
    /// `value` frames per cycle (default 20) with IDs no device uses.
    UnknownFlood,
    /// The valve amplifier goes to FAULT and sends EMCY.
    ValveFault,
    /// The supply pressure falls to `value` Pa (default 2 MPa) over 50 ms.
    SupplyLoss,
    /// The device stops its heartbeat but keeps sending TPDOs.
    HeartbeatLoss,
    /// Bus `value` (default 0) goes bus-off (in-process: the transport reports it).
    BusOff,
    /// Not the bench: the controller's loop thread panics (tests the panic hook).
    ControllerPanic,
    /// Not the bench: every controller cycle takes `value` µs longer (tests the overrun watchdog).
    ControllerStall,
}

/// One scheduled fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub kind: FaultKind,
    #[serde(default)]
    pub device: Option<Device>,
    pub at_s: f64,
    #[serde(default)]
    pub duration_s: Option<f64>,
    #[serde(default)]
    pub value: Option<f64>,
}

impl Fault {
    /// Whether the fault is in force at bench time `t_s`.
    pub fn active(&self, t_s: f64) -> bool {
        t_s >= self.at_s && self.duration_s.is_none_or(|d| t_s < self.at_s + d)
    }

    /// Whether the fault concerns `dev` (faults without a device concern every device).
    pub fn hits(&self, dev: Device) -> bool {
        self.device.is_none_or(|d| d == dev)
    }

    /// Parses `KIND[:DEVICE]@AT_S[+DURATION_S][*VALUE]`, e.g. `dropout:position_d@3`.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let err = |m: &str| {
            format!("bad fault `{spec}`: {m} (form KIND[:DEVICE]@AT_S[+DURATION_S][*VALUE])")
        };
        let (head, rest) = spec.split_once('@').ok_or_else(|| err("missing @AT_S"))?;
        let (kind_s, dev_s) = match head.split_once(':') {
            Some((k, d)) => (k, Some(d)),
            None => (head, None),
        };
        let kind: FaultKind =
            serde_plain(kind_s).ok_or_else(|| err(&format!("unknown kind `{kind_s}`")))?;
        let device = match dev_s {
            Some(d) => Some(
                serde_plain::<Device>(d).ok_or_else(|| err(&format!("unknown device `{d}`")))?,
            ),
            None => None,
        };
        let (rest, value) = match rest.split_once('*') {
            Some((r, v)) => (r, Some(v.parse::<f64>().map_err(|_| err("bad *VALUE"))?)),
            None => (rest, None),
        };
        let (at, dur) = match rest.split_once('+') {
            Some((a, d)) => (
                a,
                Some(d.parse::<f64>().map_err(|_| err("bad +DURATION_S"))?),
            ),
            None => (rest, None),
        };
        let at_s = at.parse::<f64>().map_err(|_| err("bad AT_S"))?;
        Ok(Self {
            kind,
            device,
            at_s,
            duration_s: dur,
            value,
        })
    }
}

fn serde_plain<T: for<'de> Deserialize<'de>>(s: &str) -> Option<T> {
    #[derive(Deserialize)]
    struct W<T> {
        v: T,
    }
    toml::from_str::<W<T>>(&format!("v = {s:?}"))
        .ok()
        .map(|w| w.v)
}

/// The faults of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultSchedule {
    pub faults: Vec<Fault>,
}

impl FaultSchedule {
    /// The first active fault of `kind` that concerns `dev`.
    pub fn active(&self, kind: FaultKind, dev: Option<Device>, t_s: f64) -> Option<&Fault> {
        self.faults
            .iter()
            .find(|f| f.kind == kind && f.active(t_s) && dev.is_none_or(|d| f.hits(d)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_line_faults_parse() {
        let f = Fault::parse("dropout:position_d@3.5").unwrap();
        assert_eq!(
            f,
            Fault {
                kind: FaultKind::Dropout,
                device: Some(Device::PositionD),
                at_s: 3.5,
                duration_s: None,
                value: None
            }
        );
        let g = Fault::parse("noise_burst@1+0.5*80").unwrap();
        assert_eq!((g.duration_s, g.value), (Some(0.5), Some(80.0)));
        assert!(g.active(1.2) && !g.active(1.6) && !g.active(0.9));
        assert!(
            Fault::parse("melt@1")
                .unwrap_err()
                .contains("unknown kind `melt`")
        );
        assert!(
            Fault::parse("stuck:nose@1")
                .unwrap_err()
                .contains("unknown device `nose`")
        );
        assert!(
            Fault::parse("stuck:force")
                .unwrap_err()
                .contains("missing @AT_S")
        );
    }
}
