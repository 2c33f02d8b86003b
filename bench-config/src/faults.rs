//! The fault schema: what a profile's `faults` section or `vcan-sim --fault
//! KIND:DEVICE@AT_S[+DURATION_S][*VALUE]` can inject, validated against the run. Pure data;
//! the emulator plays it (`vcan_sim::faults`), the loop reads its own controller faults.

use crate::located::{Checker, FieldPath, num};
use drivers::nodes::Device;
use serde::{Deserialize, Serialize};

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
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
    /// The supply pressure falls to `value` Pa (default 2 MPa) over 50 ms; the supply unit
    /// reports it with EMCY.
    SupplyLoss,
    /// The supply pressure sags to `value` Pa (default 6 MPa) over 50 ms without any EMCY (an
    /// accumulator running empty): only the supply-pressure limit can see it.
    SupplySag,
    /// The device stops its heartbeat but keeps sending TPDOs.
    HeartbeatLoss,
    /// The load cell's or the supply's analogue input reports its value not valid (CiA 404
    /// 0x6150 bit 0, a broken wire) while it goes on sending a number.
    SensorInvalid,
    /// Bus `value` (default 0) goes bus-off (in-process: the transport reports it).
    BusOff,
    /// The device reboots (a brown-out): boot-up message, pre-operational, its dictionary
    /// back to power-on values, no TPDOs until configured and started again.
    Reboot,
    /// The device sends no boot-up message after a reset of all nodes; it boots visibly
    /// only on an NMT reset-node addressed to it (active at the bench's power-on, `@0`).
    NoBootUp,
    /// Not the bench: the controller's loop thread panics (tests the panic hook).
    ControllerPanic,
    /// Not the bench: every controller cycle takes `value` µs longer (tests the overrun watchdog).
    ControllerStall,
}

impl FaultKind {
    /// Every kind, for error messages.
    pub const ALL: [FaultKind; 16] = [
        FaultKind::Dropout,
        FaultKind::Stuck,
        FaultKind::NoiseBurst,
        FaultKind::LateTpdo,
        FaultKind::WrongDlc,
        FaultKind::UnknownFlood,
        FaultKind::ValveFault,
        FaultKind::SupplyLoss,
        FaultKind::SupplySag,
        FaultKind::HeartbeatLoss,
        FaultKind::SensorInvalid,
        FaultKind::BusOff,
        FaultKind::Reboot,
        FaultKind::NoBootUp,
        FaultKind::ControllerPanic,
        FaultKind::ControllerStall,
    ];

    /// The name a profile or `--fault` writes.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Dropout => "dropout",
            FaultKind::Stuck => "stuck",
            FaultKind::NoiseBurst => "noise_burst",
            FaultKind::LateTpdo => "late_tpdo",
            FaultKind::WrongDlc => "wrong_dlc",
            FaultKind::UnknownFlood => "unknown_flood",
            FaultKind::ValveFault => "valve_fault",
            FaultKind::SupplyLoss => "supply_loss",
            FaultKind::SupplySag => "supply_sag",
            FaultKind::HeartbeatLoss => "heartbeat_loss",
            FaultKind::SensorInvalid => "sensor_invalid",
            FaultKind::BusOff => "bus_off",
            FaultKind::Reboot => "reboot",
            FaultKind::NoBootUp => "no_boot_up",
            FaultKind::ControllerPanic => "controller_panic",
            FaultKind::ControllerStall => "controller_stall",
        }
    }

    /// The range of `value` (and its meaning) where the kind takes one.
    pub fn value_range(self) -> Option<(f64, f64, &'static str)> {
        Some(match self {
            FaultKind::NoiseBurst => (0.0, 1000.0, "noise sigma factor"),
            FaultKind::LateTpdo => (1.0, (LATE_MAX_CYCLES) as f64, "cycles late"),
            FaultKind::UnknownFlood => (1.0, FLOOD_MAX_FRAMES as f64, "frames per cycle"),
            FaultKind::SupplyLoss | FaultKind::SupplySag => (0.0, 1e9, "supply pressure, Pa"),
            FaultKind::BusOff => (0.0, 1.0, "bus index"),
            FaultKind::ControllerStall => (1.0, STALL_MAX_US, "extra microseconds per cycle"),
            _ => return None,
        })
    }
}

/// Most cycles a `late_tpdo` fault may delay (the emulator keeps this many old frames).
pub const LATE_MAX_CYCLES: usize = 15;
/// Most frames per cycle of an `unknown_flood` (the emulator's outbox holds 512 frames).
pub const FLOOD_MAX_FRAMES: usize = 400;
/// Longest extra time per cycle of a `controller_stall` (µs): 0.1 s, so any run still ends.
pub const STALL_MAX_US: f64 = 1e5;

/// A `--fault` that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad fault `{spec}`: {what} (form KIND[:DEVICE]@AT_S[+DURATION_S][*VALUE])")]
pub struct FaultSpecError {
    pub spec: String,
    pub what: String,
}

/// One scheduled fault. In a profile either a table (`{ kind = "dropout", device = "force",
/// at_s = 1.5 }`) or the same text as `vcan-sim --fault` (`"dropout:force@1.5"`): one
/// syntax for both.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, remote = "Self")]
pub struct Fault {
    /// What goes wrong (each kind's meaning and `value` are in docs/safety.md's fault table).
    pub kind: FaultKind,
    /// The device it happens to (`valve_t`, `valve_d`, `force`, `position_t`, `position_d`,
    /// `supply`); some kinds need one.
    #[serde(default)]
    #[schemars(with = "Option<crate::schema_types::DeviceName>")]
    pub device: Option<Device>,
    /// When it begins, in bench seconds from the run's start.
    pub at_s: f64,
    /// How long it lasts (none: to the end of the run).
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// The kind's own number (a noise factor, cycles late, frames per cycle, a pressure, …);
    /// none: the kind's default.
    #[serde(default)]
    pub value: Option<f64>,
}

impl Serialize for Fault {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Fault::serialize(self, s)
    }
}

impl<'de> Deserialize<'de> for Fault {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Fault;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a fault table or `KIND[:DEVICE]@AT_S[+DURATION_S][*VALUE]`")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Fault, E> {
                Fault::parse(v).map_err(E::custom)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, m: A) -> Result<Fault, A::Error> {
                Fault::deserialize(serde::de::value::MapAccessDeserializer::new(m))
            }
        }
        d.deserialize_any(V)
    }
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

    /// Checks timing and value against the run: finite, inside the kind's range, on a bus
    /// that exists, before `max_s`.
    pub fn validate(&self, path: &FieldPath, buses: usize, max_s: f64, c: &mut Checker) {
        c.range(path.key("at_s"), self.at_s, 0.0, max_s);
        if let Some(d) = self.duration_s {
            c.positive(path.key("duration_s"), d, max_s);
        }
        match (self.kind.value_range(), self.value) {
            (Some((lo, hi, what)), Some(v)) => {
                c.rule(
                    path.key("value"),
                    v.is_finite() && v >= lo && v <= hi,
                    || {
                        format!(
                            "{} is outside [{}, {}] ({what} of `{}`)",
                            num(v),
                            num(lo),
                            num(hi),
                            self.kind.name()
                        )
                    },
                );
            }
            (None, Some(v)) => c.rule(path.key("value"), false, || {
                format!("`{}` takes no value, got {v}", self.kind.name())
            }),
            _ => {}
        }
        if self.kind == FaultKind::BusOff {
            let b = self.value.unwrap_or(0.0);
            c.rule(
                path.key("value"),
                !(0.0..=1.0).contains(&b) || b < buses as f64,
                || format!("bus {b} does not exist: the bench has {buses}"),
            );
        }
        if self.kind == FaultKind::SensorInvalid {
            c.rule(
                path.key("device"),
                matches!(self.device, Some(Device::Force | Device::Supply)),
                || "sensor_invalid needs a CiA 404 input: force or supply".into(),
            );
        }
        if self.kind == FaultKind::NoBootUp {
            c.rule(path.key("at_s"), self.at_s == 0.0, || {
                format!(
                    "{}: no_boot_up acts only at the bench's power-on, so at_s = 0",
                    num(self.at_s)
                )
            });
        }
        if self.kind == FaultKind::ValveFault {
            c.rule(
                path.key("device"),
                self.device
                    .is_none_or(|d| matches!(d, Device::ValveT | Device::ValveD)),
                || "valve_fault needs a valve (valve_t or valve_d)".into(),
            );
        }
    }

    /// Parses `KIND[:DEVICE]@AT_S[+DURATION_S][*VALUE]`, e.g. `dropout:position_d@3`.
    pub fn parse(spec: &str) -> Result<Self, FaultSpecError> {
        let err = |m: &str| FaultSpecError {
            spec: spec.to_string(),
            what: m.to_string(),
        };
        let (head, rest) = spec.split_once('@').ok_or_else(|| err("missing @AT_S"))?;
        let (kind_s, dev_s) = match head.split_once(':') {
            Some((k, d)) => (k, Some(d)),
            None => (head, None),
        };
        let kind = FaultKind::ALL
            .into_iter()
            .find(|k| k.name() == kind_s)
            .ok_or_else(|| {
                let kinds: Vec<&str> = FaultKind::ALL.iter().map(|k| k.name()).collect();
                err(&format!(
                    "unknown kind `{kind_s}`; the kinds are {}",
                    kinds.join(", ")
                ))
            })?;
        let device =
            match dev_s {
                Some(d) => Some(Device::ALL.into_iter().find(|x| x.name() == d).ok_or_else(
                    || {
                        let names: Vec<&str> = Device::ALL.iter().map(|x| x.name()).collect();
                        err(&format!(
                            "unknown device `{d}`; the devices are {}",
                            names.join(", ")
                        ))
                    },
                )?),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A profile may write a fault as a table or as `--fault` text: the same fault.
    #[test]
    fn a_fault_reads_the_same_as_a_table_and_as_text() {
        #[derive(Deserialize)]
        struct P {
            faults: Vec<Fault>,
        }
        let p: P = toml::from_str(
            "faults = [\"late_tpdo:position_t@1.5+0.5*3\", { kind = \"late_tpdo\", device = \"position_t\", at_s = 1.5, duration_s = 0.5, value = 3 }]",
        )
        .unwrap();
        assert_eq!(p.faults[0], p.faults[1]);
        let e = toml::from_str::<P>("faults = [\"melt@1\"]")
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("unknown kind `melt`; the kinds are dropout, stuck"),
            "{e}"
        );
        let e = toml::from_str::<P>("faults = [3]")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("a fault table or `KIND[:DEVICE]@AT_S"), "{e}");
    }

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
                .to_string()
                .contains("unknown kind `melt`")
        );
        assert!(
            Fault::parse("stuck:nose@1")
                .unwrap_err()
                .to_string()
                .contains("unknown device `nose`")
        );
        assert!(
            Fault::parse("stuck:force")
                .unwrap_err()
                .to_string()
                .contains("missing @AT_S")
        );
    }
}
