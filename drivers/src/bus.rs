//! The one bus abstraction: non-blocking send, receive with a deadline, counters.

use std::time::Instant;

use crate::frame::Frame;

/// A received frame with its timestamp where the backend has one (ns, backend clock).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxFrame {
    pub frame: Frame,
    pub timestamp_ns: Option<u64>,
}

/// Error state of the CAN controller, as the backend reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BusState {
    #[default]
    ErrorActive,
    ErrorWarning,
    ErrorPassive,
    BusOff,
}

/// Frame counters of one bus. Plain integers, copied out for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct BusCounters {
    pub tx_frames: u64,
    pub rx_frames: u64,
    /// Sends refused because the transmit queue was full (ENOBUFS).
    pub tx_overflow: u64,
    /// Error frames received from the controller.
    pub error_frames: u64,
    /// Frames lost before this node read them (receive queue overrun).
    pub rx_overrun: u64,
    /// Times the controller entered bus-off.
    pub bus_off_events: u64,
    /// Worst-case bits (with stuffing, `busload::classic_frame_bits`) of every frame this node
    /// sent or received: the bus load this node sees, over time.
    pub bits: u64,
}

/// A send that did not reach the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TxError {
    #[error("transmit queue full")]
    Overflow,
    #[error("frame type not supported on this bus (FD frame on a classic bus)")]
    Unsupported,
    #[error("bus is off")]
    BusOff,
    #[error("bus I/O error (errno {0})")]
    Io(i32),
}

/// A receive that failed for a reason other than the deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BusError {
    #[error("bus I/O error (errno {0})")]
    Io(i32),
    #[error("the bus peer is gone")]
    Disconnected,
}

/// One CAN bus as seen by one node.
pub trait Bus {
    /// Queues a frame without blocking. A full queue is a counted `TxError::Overflow`.
    fn send(&mut self, frame: &Frame) -> Result<(), TxError>;

    /// The next data frame, waiting at most until `deadline`; `Ok(None)` when it passed.
    /// Error frames are consumed here: counted and reflected in `state()`.
    fn recv_until(&mut self, deadline: Instant) -> Result<Option<RxFrame>, BusError>;

    /// The counters so far.
    fn counters(&self) -> BusCounters;

    /// The controller's error state.
    fn state(&self) -> BusState;

    /// Whether FD frames may be sent.
    fn fd_capable(&self) -> bool;
}
