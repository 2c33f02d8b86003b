//! A SocketCAN interface's bitrate and controller state, read over netlink (`socketcan`'s
//! `CanInterface`), and the check of the bitrate against the bench configuration: a bus at
//! another bitrate sees nothing but error frames, so a mismatch is refused before anything
//! is sent. Virtual interfaces (vcan) have no bit timing and pass.

/// The controller state as the kernel reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerState {
    ErrorActive,
    ErrorWarning,
    ErrorPassive,
    BusOff,
    Stopped,
    Sleeping,
}

impl std::fmt::Display for ControllerState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ControllerState::ErrorActive => "error-active",
            ControllerState::ErrorWarning => "error-warning",
            ControllerState::ErrorPassive => "error-passive",
            ControllerState::BusOff => "bus-off",
            ControllerState::Stopped => "stopped",
            ControllerState::Sleeping => "sleeping",
        })
    }
}

/// What netlink says of one interface.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InterfaceInfo {
    pub name: String,
    pub up: bool,
    /// None: the interface has no bit timing (virtual).
    pub bitrate_bps: Option<u32>,
    pub state: Option<ControllerState>,
}

impl std::fmt::Display for InterfaceInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.name, if self.up { "up" } else { "down" })?;
        match self.bitrate_bps {
            Some(b) => write!(f, ", {b} bit/s")?,
            None => write!(f, ", no bit timing (virtual)")?,
        }
        if let Some(s) = self.state {
            write!(f, ", {s}")?;
        }
        Ok(())
    }
}

/// Why a bus is not used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InterfaceError {
    #[error("{name}: cannot read its state over netlink: {error}")]
    Netlink { name: String, error: String },
    #[error("{name} is down: `ip link set {name} up type can bitrate {want}`")]
    Down { name: String, want: u32 },
    #[error(
        "{name} runs at {got} bit/s, the bench configuration says bus.bitrate_bps = {want}: `ip link set {name} down; ip link set {name} up type can bitrate {want}`, or correct bitrate_bps"
    )]
    Bitrate { name: String, got: u32, want: u32 },
    #[error(
        "{name} is bus-off: check wiring, termination and every node's bitrate, then `ip link set {name} type can restart`"
    )]
    BusOff { name: String },
}

/// Reads one interface's state.
pub fn read(name: &str) -> Result<InterfaceInfo, InterfaceError> {
    use socketcan::nl::{CanInterface, CanState};
    let err = |e: &dyn std::fmt::Display| InterfaceError::Netlink {
        name: name.to_string(),
        error: e.to_string(),
    };
    let iface = CanInterface::open(name).map_err(|e| err(&e))?;
    let details = iface.details().map_err(|e| err(&e))?;
    let state = details.can.state.map(|s| match s {
        CanState::ErrorActive => ControllerState::ErrorActive,
        CanState::ErrorWarning => ControllerState::ErrorWarning,
        CanState::ErrorPassive => ControllerState::ErrorPassive,
        CanState::BusOff => ControllerState::BusOff,
        CanState::Stopped => ControllerState::Stopped,
        CanState::Sleeping => ControllerState::Sleeping,
    });
    Ok(InterfaceInfo {
        name: name.to_string(),
        up: details.is_up,
        bitrate_bps: details.can.bit_timing.map(|t| t.bitrate),
        state,
    })
}

/// The interface may carry the bench (pure): up, at the configured bitrate, not bus-off.
pub fn check(info: &InterfaceInfo, want_bps: u32) -> Result<(), InterfaceError> {
    let name = info.name.clone();
    if !info.up {
        return Err(InterfaceError::Down {
            name,
            want: want_bps,
        });
    }
    if let Some(got) = info.bitrate_bps
        && got != want_bps
    {
        return Err(InterfaceError::Bitrate {
            name,
            got,
            want: want_bps,
        });
    }
    if info.state == Some(ControllerState::BusOff) {
        return Err(InterfaceError::BusOff { name });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(bitrate_bps: Option<u32>, state: Option<ControllerState>) -> InterfaceInfo {
        InterfaceInfo {
            name: "can0".into(),
            up: true,
            bitrate_bps,
            state,
        }
    }

    #[test]
    fn a_bitrate_mismatch_is_refused_with_the_command_that_fixes_it() {
        let e = check(&info(Some(500_000), None), 1_000_000).unwrap_err();
        assert_eq!(
            e,
            InterfaceError::Bitrate {
                name: "can0".into(),
                got: 500_000,
                want: 1_000_000
            }
        );
        assert!(
            e.to_string()
                .contains("ip link set can0 up type can bitrate 1000000"),
            "{e}"
        );
        assert_eq!(
            check(
                &info(Some(1_000_000), Some(ControllerState::ErrorActive)),
                1_000_000
            ),
            Ok(())
        );
        // vcan: no bit timing, nothing to compare
        assert_eq!(check(&info(None, None), 1_000_000), Ok(()));
    }

    #[test]
    fn bus_off_and_down_are_refused_error_passive_is_reported_only() {
        let e = check(
            &info(Some(1_000_000), Some(ControllerState::BusOff)),
            1_000_000,
        );
        assert!(matches!(e, Err(InterfaceError::BusOff { .. })));
        assert_eq!(
            check(
                &info(Some(1_000_000), Some(ControllerState::ErrorPassive)),
                1_000_000
            ),
            Ok(())
        );
        let mut down = info(None, None);
        down.up = false;
        assert!(matches!(
            check(&down, 1_000_000),
            Err(InterfaceError::Down { .. })
        ));
        let shown = info(Some(250_000), Some(ControllerState::ErrorPassive)).to_string();
        assert_eq!(shown, "can0: up, 250000 bit/s, error-passive");
    }

    #[test]
    fn a_missing_interface_is_a_netlink_error_naming_it() {
        let e = read("hivc-no-such-if0").unwrap_err();
        assert!(
            e.to_string().starts_with("hivc-no-such-if0: cannot read"),
            "{e}"
        );
    }
}
