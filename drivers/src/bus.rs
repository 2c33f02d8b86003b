//! The one bus abstraction: a node's view of its buses (one or two), with non-blocking
//! send, receive from any of them until an absolute deadline, counters and error state.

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

/// The buses one node is on, as that node sees them.
pub trait Bus {
    /// How many buses (a single socket: 1).
    fn bus_count(&self) -> usize;

    /// Queues a frame on bus `bus` without blocking. A full queue is a counted
    /// `TxError::Overflow`; a bus that does not exist is `TxError::Unsupported`.
    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError>;

    /// The next data frame from any bus, waiting at most until `deadline_ns`
    /// (CLOCK_MONOTONIC nanoseconds); `Ok(None)` when it passed. Error frames are consumed
    /// here: counted and reflected in `state()`.
    fn recv_until(&mut self, deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError>;

    /// The counters of bus `bus` so far.
    fn counters(&self, bus: usize) -> BusCounters;

    /// The error state of bus `bus`.
    fn state(&self, bus: usize) -> BusState;
}
