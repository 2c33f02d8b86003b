//! Why a run stops: a `Trip` is what a supervisor (or the sequencer) found, with the action
//! it asks for, what was measured and the cycle. All `Copy`, no heap: a trip costs the cycle
//! nothing; it is turned into words only on the non-real-time side.

use std::fmt;

use bench_config::{Action, LimitId};
use drivers::devices::ValveState;
use drivers::nodes::Device;
use serde::Serialize;

/// Who asked for a stop or an e-stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "by", rename_all = "snake_case")]
pub enum Requester {
    /// A signal (its number: 1 SIGHUP, 2 SIGINT, 3 SIGQUIT, 10 SIGUSR1, 12 SIGUSR2, 15 SIGTERM).
    Signal { signal: i32 },
    /// The operator's key.
    Operator,
    /// A panic in another thread of the controller.
    Panic,
}

/// A set of devices (for start-up reports).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeviceSet(pub u8);

impl DeviceSet {
    /// Adds `d`.
    pub fn insert(&mut self, d: Device) {
        self.0 |= 1 << d as u8;
    }

    /// The devices in the set, in `Device::ALL` order.
    pub fn iter(self) -> impl Iterator<Item = Device> {
        Device::ALL
            .into_iter()
            .filter(move |d| self.0 & (1 << *d as u8) != 0)
    }
}

impl Serialize for DeviceSet {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter().map(Device::name))
    }
}

impl fmt::Display for DeviceSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = self.iter().map(Device::name).collect();
        write!(f, "[{}]", names.join(", "))
    }
}

/// A reading the loop cannot use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reading {
    Force,
    PositionT,
    PositionD,
    ChamberPressure,
    SupplyPressure,
}

impl Reading {
    fn name(self) -> &'static str {
        match self {
            Reading::Force => "force",
            Reading::PositionT => "position_t",
            Reading::PositionD => "position_d",
            Reading::ChamberPressure => "chamber pressure",
            Reading::SupplyPressure => "supply pressure",
        }
    }
}

/// What tripped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Cause {
    /// A limit detector.
    Limit {
        detector: LimitId,
    },
    /// No frame at all for `tpdo_stale_cycles` cycles (emulator or bus dead).
    NoFrames,
    TpdoMissing {
        device: Device,
    },
    HeartbeatTimeout {
        device: Device,
    },
    /// A boot-up message mid-run: the device reset itself and lost its configuration.
    Rebooted {
        device: Device,
    },
    ValveFault {
        device: Device,
    },
    /// A CiA 404 input says its value is not valid or beyond its range (0x6150 bits).
    SensorStatus {
        device: Device,
        status: u8,
    },
    Emcy {
        device: Device,
        error_code: u16,
        error_register: u8,
        fault_code: u8,
        /// The device's EMCY policy took it as a warning (no error pending).
        warning: bool,
    },
    /// A valve reports a CiA 408 status flag (0x6041 bit 10 limit touched, bit 11 control
    /// deviation): an indication.
    ValveFlag {
        device: Device,
        limit_touched: bool,
        control_deviation: bool,
    },
    BusOff {
        bus: u8,
    },
    /// Commands could not be sent for `tpdo_stale_cycles` cycles in a row.
    SendFailed {
        bus: u8,
    },
    OverrunBurst {
        overruns: u32,
        window_cycles: u32,
        limit: u32,
    },
    SensorStuck {
        device: Device,
    },
    /// A reading that is not a finite number, or physically impossible.
    Implausible {
        reading: Reading,
    },
    StopRequested(Requester),
    Estop(Requester),
    Skipped,
    WriterFailed,
    RecorderOverflow,
    /// Held by a limit (one that has not cleared) longer than `max_hold_s` in all: a stop
    /// and the campaign's end.
    HoldTimeout,
    /// Held by the operator longer than `max_hold_s` in all: the run ends safely (invalid),
    /// the campaign waits for the operator's word; not an abort.
    OperatorHeld,
    StartupTimeout {
        not_operational: DeviceSet,
        no_tpdo: DeviceSet,
    },
    /// The bench was not at rest before enabling.
    NotAtRest {
        reading: Reading,
    },
    EnableTimeout {
        valve_t: Option<ValveState>,
        valve_d: Option<ValveState>,
    },
}

/// `v` to six significant digits, trailing zeros dropped (a measured 30.457866758596722 N
/// reads 30.4579; the manifest keeps the whole value).
fn sig6(v: f64) -> String {
    let a = v.abs();
    if !v.is_finite() || a == 0.0 || !(1e-4..1e7).contains(&a) {
        if !(v.is_finite() && a != 0.0) {
            return format!("{v}");
        }
        let t = format!("{v:.5e}");
        let (mantissa, exponent) = t.split_once('e').unwrap_or((&t, "0"));
        return format!("{}e{exponent}", trim_zeros(mantissa));
    }
    let decimals = (5 - a.log10().floor() as i32).max(0) as usize;
    trim_zeros(&format!("{v:.decimals$}")).to_string()
}

/// `1.500` → `1.5`, `2.000` → `2`; a number without a point as it is.
fn trim_zeros(t: &str) -> &str {
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.')
    } else {
        t
    }
}

/// A trip: the cause, the action, what was measured against what bound, and when.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trip {
    pub cause: Cause,
    pub action: Action,
    /// What was measured (NaN where nothing is).
    pub value: f64,
    /// The bound it crossed, where there is one.
    pub bound: Option<f64>,
    pub cycle: u64,
}

impl Trip {
    /// A trip without a measured value.
    pub fn new(cause: Cause, action: Action, cycle: u64) -> Self {
        Self {
            cause,
            action,
            value: f64::NAN,
            bound: None,
            cycle,
        }
    }

    /// A trip with a measured value against a bound.
    pub fn measured(cause: Cause, action: Action, value: f64, bound: f64, cycle: u64) -> Self {
        Self {
            cause,
            action,
            value,
            bound: Some(bound),
            cycle,
        }
    }

    /// The stronger of two (the first on a tie).
    pub fn stronger(a: Option<Trip>, b: Option<Trip>) -> Option<Trip> {
        match (a, b) {
            (Some(x), Some(y)) if y.action > x.action => Some(y),
            (Some(x), _) => Some(x),
            (None, y) => y,
        }
    }

    /// The operator's remedy, where there is one to give.
    pub fn remedy(&self) -> Option<&'static str> {
        match self.cause {
            Cause::OverrunBurst { .. } => Some(
                "pin the loop to a CPU (`cpu` in [loop]), lower loop.rate_hz, raise loop.priority, or give it an isolated core (isolcpus/nohz_full)",
            ),
            Cause::NoFrames | Cause::TpdoMissing { .. } | Cause::HeartbeatTimeout { .. } => {
                Some("check the bus wiring and termination, the device's power and its node ID")
            }
            Cause::HoldTimeout => {
                Some("find why the held limit does not clear, or raise timeouts.max_hold_s")
            }
            Cause::OperatorHeld => {
                Some("the campaign waits for the operator: continue, skip the next run or quit")
            }
            Cause::Rebooted { .. } => Some(
                "check the device's power supply and wiring; the next run boots and configures it again",
            ),
            Cause::RecorderOverflow => Some("write the logs to a faster disk"),
            _ => None,
        }
    }
}

fn sig_name(n: i32) -> String {
    match n {
        1 => "SIGHUP".into(),
        2 => "SIGINT".into(),
        3 => "SIGQUIT".into(),
        10 => "SIGUSR1".into(),
        12 => "SIGUSR2".into(),
        15 => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

impl fmt::Display for Requester {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Requester::Signal { signal } => write!(f, "{}", sig_name(*signal)),
            Requester::Operator => write!(f, "the operator"),
            Requester::Panic => write!(f, "a panic in the controller"),
        }
    }
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Cause::Limit { detector } => write!(f, "limit {}", detector.name()),
            Cause::NoFrames => write!(
                f,
                "watchdog: no frames from the bench (emulator or bus dead)"
            ),
            Cause::TpdoMissing { device } => write!(f, "watchdog: {} TPDO missing", device.name()),
            Cause::HeartbeatTimeout { device } => {
                write!(f, "watchdog: {} heartbeat timeout", device.name())
            }
            Cause::ValveFault { device } => write!(f, "{}: FAULT state", device.name()),
            Cause::SensorStatus { device, status } => {
                use drivers::devices::ai_status::*;
                let said: Vec<&str> = [
                    (NOT_VALID, "value not valid"),
                    (POSITIVE_OVERLOAD, "positive overload"),
                    (NEGATIVE_OVERLOAD, "negative overload"),
                ]
                .into_iter()
                .filter(|(bit, _)| status & bit != 0)
                .map(|(_, text)| text)
                .collect();
                write!(
                    f,
                    "{}: {} (CiA 404 status 0x{status:02X})",
                    device.name(),
                    said.join(", ")
                )
            }
            Cause::Rebooted { device } => write!(
                f,
                "{} rebooted mid-run (boot-up message); its configuration is gone",
                device.name()
            ),
            Cause::Emcy { .. } | Cause::ValveFlag { .. } => device_report(self, f),
            Cause::BusOff { bus } => write!(f, "bus-off on bus {bus}"),
            Cause::SendFailed { bus } => write!(f, "commands cannot be sent on bus {bus}"),
            Cause::OverrunBurst {
                overruns,
                window_cycles,
                limit,
            } => write!(
                f,
                "overrun burst: {overruns} overruns in {window_cycles} cycles, limit {limit}"
            ),
            Cause::SensorStuck { device } => write!(f, "watchdog: {} sensor stuck", device.name()),
            Cause::Implausible { reading } => write!(f, "implausible {} reading", reading.name()),
            Cause::StopRequested(by) => write!(f, "stop requested by {by}"),
            Cause::Estop(by) => write!(f, "e-stop by {by}"),
            Cause::Skipped => write!(f, "skipped by the operator"),
            Cause::WriterFailed => write!(f, "the log writer failed"),
            Cause::RecorderOverflow => write!(f, "log writer cannot keep up (ring full)"),
            Cause::HoldTimeout => write!(
                f,
                "held by a limit that did not clear for longer than timeouts.max_hold_s (s)"
            ),
            Cause::OperatorHeld => write!(
                f,
                "held by the operator for longer than timeouts.max_hold_s (s); the run ended safely"
            ),
            Cause::StartupTimeout {
                not_operational,
                no_tpdo,
            } => write!(
                f,
                "startup: not operational: {not_operational}; no TPDO for the current SYNC: {no_tpdo}"
            ),
            Cause::NotAtRest { reading } => {
                write!(f, "plausibility check: {} not at rest", reading.name())
            }
            Cause::EnableTimeout { valve_t, valve_d } => {
                write!(f, "enable: valves not ACTIVE: [{valve_t:?}, {valve_d:?}]")
            }
        }
    }
}

impl Trip {
    /// Whether the cause is a device's or a bus's failure: what an injected fault (the
    /// profile's `faults`) makes happen on purpose.
    pub fn is_device_failure(&self) -> bool {
        matches!(
            self.cause,
            Cause::NoFrames
                | Cause::TpdoMissing { .. }
                | Cause::HeartbeatTimeout { .. }
                | Cause::Rebooted { .. }
                | Cause::ValveFault { .. }
                | Cause::SensorStatus { .. }
                | Cause::Emcy { .. }
                | Cause::ValveFlag { .. }
                | Cause::BusOff { .. }
                | Cause::SendFailed { .. }
                | Cause::SensorStuck { .. }
                | Cause::Implausible { .. }
        )
    }

    /// The trip in words with `remedy` after it instead of its own.
    pub fn text_with(&self, remedy: Option<&str>) -> String {
        let mut s = self.cause.to_string();
        match (self.value.is_nan(), self.bound) {
            (false, Some(b)) => s += &format!(": {} against {}", sig6(self.value), sig6(b)),
            (false, None) => s += &format!(": {}", sig6(self.value)),
            _ => {}
        }
        s += &format!(" ({}, cycle {})", self.action.name(), self.cycle);
        if let Some(r) = remedy {
            s += "; ";
            s += r;
        }
        s
    }
}

impl fmt::Display for Trip {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text_with(self.remedy()))
    }
}

/// The text of a device's own report (an EMCY, a valve's status flag).
fn device_report(c: &Cause, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    match *c {
        Cause::Emcy {
            device,
            error_code,
            error_register,
            fault_code,
            warning,
        } => write!(
            f,
            "EMCY {} from {}: 0x{error_code:04X} {} (error register 0x{error_register:02X}, fault {fault_code})",
            if warning { "warning" } else { "error" },
            device.name(),
            drivers::canopen::emcy_meaning(error_code)
        ),
        Cause::ValveFlag {
            device,
            limit_touched,
            control_deviation,
        } => write!(
            f,
            "{} reports{}{}",
            device.name(),
            if limit_touched {
                " its set-point limited (0x6041 bit 10)"
            } else {
                ""
            },
            if control_deviation {
                " a control deviation (0x6041 bit 11)"
            } else {
                ""
            }
        ),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trips_say_what_was_measured_and_what_to_do() {
        let t = Trip::measured(
            Cause::OverrunBurst {
                overruns: 23,
                window_cycles: 100,
                limit: 20,
            },
            Action::Stop,
            23.0,
            20.0,
            2789,
        );
        let s = t.to_string();
        assert!(s.starts_with("overrun burst: 23 overruns in 100 cycles, limit 20: 23 against 20 (stop, cycle 2789); pin the loop"), "{s}");
        let l = Trip::measured(
            Cause::Limit {
                detector: LimitId::ForceAbsN,
            },
            Action::Stop,
            9123.5,
            8000.0,
            7,
        );
        assert_eq!(
            l.to_string(),
            "limit force_abs_n: 9123.5 against 8000 (stop, cycle 7)"
        );
        let o = Trip::measured(
            Cause::Limit {
                detector: LimitId::OscillationRmsN,
            },
            Action::Stop,
            30.457866758596722,
            20.0,
            1314,
        );
        assert_eq!(
            o.to_string(),
            "limit oscillation_rms_n: 30.4579 against 20 (stop, cycle 1314)"
        );
        for (v, want) in [
            (2.0e6, "2000000"),
            (1.0e7, "1e7"),
            (1.23456789e8, "1.23457e8"),
            (0.00012345678, "0.000123457"),
            (-5.5e-6, "-5.5e-6"),
            (0.0, "0"),
            (f64::INFINITY, "inf"),
        ] {
            assert_eq!(sig6(v), want);
        }
        let mut set = DeviceSet::default();
        set.insert(Device::Force);
        set.insert(Device::Supply);
        assert_eq!(set.to_string(), "[force, supply]");
        assert_eq!(
            serde_json::to_string(&set).unwrap(),
            r#"["force","supply"]"#
        );
    }

    #[test]
    fn the_stronger_trip_wins() {
        let s = Trip::new(Cause::Skipped, Action::Stop, 1);
        let e = Trip::new(Cause::NoFrames, Action::Estop, 1);
        let cause = |t: Option<Trip>| t.map(|t| t.cause);
        assert_eq!(
            cause(Trip::stronger(Some(s), Some(e))),
            Some(Cause::NoFrames)
        );
        assert_eq!(
            cause(Trip::stronger(Some(e), Some(s))),
            Some(Cause::NoFrames)
        );
        assert_eq!(cause(Trip::stronger(None, Some(s))), Some(Cause::Skipped));
    }
}
