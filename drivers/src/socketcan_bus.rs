//! SocketCAN backend on the `socketcan` crate: classic and FD sockets, kernel filters for the
//! bench's IDs, error frames counted and turned into a bus state, ENOBUFS as a counted overflow.

use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, CanFilter, CanFrame, CanSocket,
    EmbeddedFrame, Frame as _, Socket, SocketOptions, StandardId,
};

use crate::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use crate::frame::Frame;

// linux/can/error.h: error class bits in the ID of an error frame, and controller status bits.
const CAN_ERR_CRTL: u32 = 0x0000_0004;
const CAN_ERR_BUSOFF: u32 = 0x0000_0040;
const CAN_ERR_RESTARTED: u32 = 0x0000_0100;
const CAN_ERR_CRTL_RX_WARNING: u8 = 0x04;
const CAN_ERR_CRTL_TX_WARNING: u8 = 0x08;
const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;
const CAN_ERR_MASK_ALL: u32 = 0x1FFF_FFFF;

enum Sock {
    Classic(CanSocket),
    Fd(CanFdSocket),
}

/// One SocketCAN interface (e.g. `vcan0`, `can0`).
pub struct SocketCanBus {
    sock: Sock,
    iface: String,
    counters: BusCounters,
    state: BusState,
}

/// What the kernel filter should let through.
#[derive(Debug, Clone)]
pub enum RxFilter {
    /// Every frame (used by tools and by tests of the filter itself).
    All,
    /// Exactly these 11-bit IDs.
    Ids(Vec<u32>),
    /// (id, mask) pairs: a frame passes when `frame_id & mask == id & mask`.
    Masks(Vec<(u32, u32)>),
}

impl SocketCanBus {
    /// Opens `iface`; `fd` opens a CAN FD socket (the interface needs MTU 72).
    pub fn open(iface: &str, fd: bool, filter: &RxFilter) -> io::Result<Self> {
        let sock = if fd {
            Sock::Fd(CanFdSocket::open(iface)?)
        } else {
            Sock::Classic(CanSocket::open(iface)?)
        };
        let bus = Self {
            sock,
            iface: iface.to_string(),
            counters: BusCounters::default(),
            state: BusState::ErrorActive,
        };
        bus.with_opts(|s| {
            s.set_error_filter(CAN_ERR_MASK_ALL)?;
            s.set_recv_timestamp(true)?;
            match filter {
                RxFilter::All => s.set_filter_accept_all(),
                RxFilter::Ids(ids) => {
                    let filters: Vec<CanFilter> = ids
                        .iter()
                        .map(|&id| CanFilter::new(id, 0x7FF | 0x4000_0000))
                        .collect();
                    s.set_filters(&filters)
                }
                RxFilter::Masks(m) => {
                    let filters: Vec<CanFilter> = m
                        .iter()
                        .map(|&(id, mask)| CanFilter::new(id, mask | 0x4000_0000))
                        .collect();
                    s.set_filters(&filters)
                }
            }
        })?;
        match &bus.sock {
            Sock::Classic(s) => s.set_nonblocking(true)?,
            Sock::Fd(s) => s.set_nonblocking(true)?,
        }
        Ok(bus)
    }

    fn with_opts<R>(&self, f: impl FnOnce(&dyn SocketOpts) -> io::Result<R>) -> io::Result<R> {
        match &self.sock {
            Sock::Classic(s) => f(s),
            Sock::Fd(s) => f(s),
        }
    }

    /// Limits the socket's send buffer (the kernel's minimum applies): a full buffer makes
    /// sends fail with a counted overflow instead of queueing without bound.
    pub fn set_send_buffer(&self, bytes: usize) -> io::Result<()> {
        let sock = match &self.sock {
            Sock::Classic(s) => s.as_raw_socket(),
            Sock::Fd(s) => s.as_raw_socket(),
        };
        sock.set_send_buffer_size(bytes)
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// The socket's file descriptor, for polling several buses at once.
    pub fn raw_fd(&self) -> RawFd {
        match &self.sock {
            Sock::Classic(s) => s.as_raw_fd(),
            Sock::Fd(s) => s.as_raw_fd(),
        }
    }

    /// The next data frame if one is queued; error frames are consumed and counted.
    pub fn try_recv(&mut self) -> Result<Option<RxFrame>, BusError> {
        loop {
            let got = match &self.sock {
                Sock::Classic(s) => s
                    .read_frame_with_timestamp()
                    .map(|(f, t)| (CanAnyFrame::from(f), t)),
                Sock::Fd(s) => s.read_frame_with_timestamp(),
            };
            let (frame, ts) = match got {
                Ok(x) => x,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::InvalidData => {
                    // No timestamp control message: read without it is not possible after the
                    // frame is consumed, so count the frame as lost.
                    self.counters.rx_overrun += 1;
                    continue;
                }
                Err(e) => return Err(BusError::Io(e.raw_os_error().unwrap_or(0))),
            };
            let timestamp_ns = ts
                .duration_since(UNIX_EPOCH)
                .ok()
                .map(|d| d.as_nanos() as u64);
            match frame {
                CanAnyFrame::Normal(f) => {
                    self.counters.rx_frames += 1;
                    self.counters.bits += crate::busload::classic_frame_bits(f.data().len());
                    let frame = Frame::raw(f.raw_id(), f.is_extended(), false, false, f.data());
                    return Ok(Some(RxFrame {
                        frame,
                        timestamp_ns,
                    }));
                }
                CanAnyFrame::Fd(f) => {
                    self.counters.rx_frames += 1;
                    self.counters.bits += crate::busload::classic_frame_bits(f.data().len());
                    let frame = Frame::raw(f.raw_id(), f.is_extended(), true, f.is_brs(), f.data());
                    return Ok(Some(RxFrame {
                        frame,
                        timestamp_ns,
                    }));
                }
                CanAnyFrame::Remote(_) => {
                    // The bench uses no remote frames: counted as received, never passed on.
                    self.counters.rx_frames += 1;
                }
                CanAnyFrame::Error(e) => self.on_error_frame(e.error_bits(), e.data()),
            }
        }
    }

    fn on_error_frame(&mut self, class: u32, data: &[u8]) {
        self.counters.error_frames += 1;
        if class & CAN_ERR_BUSOFF != 0 {
            if self.state != BusState::BusOff {
                self.counters.bus_off_events += 1;
            }
            self.state = BusState::BusOff;
        }
        if class & CAN_ERR_RESTARTED != 0 {
            self.state = BusState::ErrorActive;
        }
        if class & CAN_ERR_CRTL != 0 {
            let ctrl = data.get(1).copied().unwrap_or(0);
            self.state = error_state_from_ctrl(self.state, ctrl);
        }
    }
}

/// The controller state after a `CAN_ERR_CRTL` error frame with status byte `ctrl`.
fn error_state_from_ctrl(now: BusState, ctrl: u8) -> BusState {
    if ctrl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE) != 0 {
        BusState::ErrorPassive
    } else if ctrl & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING) != 0 {
        BusState::ErrorWarning
    } else if ctrl & CAN_ERR_CRTL_ACTIVE != 0 {
        BusState::ErrorActive
    } else {
        now
    }
}

impl AsRawFd for SocketCanBus {
    fn as_raw_fd(&self) -> RawFd {
        self.raw_fd()
    }
}

/// The subset of `SocketOptions` the backend uses, object-safe for both socket types.
trait SocketOpts {
    fn set_error_filter(&self, mask: u32) -> io::Result<()>;
    fn set_recv_timestamp(&self, on: bool) -> io::Result<()>;
    fn set_filter_accept_all(&self) -> io::Result<()>;
    fn set_filters(&self, filters: &[CanFilter]) -> io::Result<()>;
}

impl<T: SocketOptions> SocketOpts for T {
    fn set_error_filter(&self, mask: u32) -> io::Result<()> {
        SocketOptions::set_error_filter(self, mask)
    }
    fn set_recv_timestamp(&self, on: bool) -> io::Result<()> {
        SocketOptions::set_recv_timestamp(self, on)
    }
    fn set_filter_accept_all(&self) -> io::Result<()> {
        SocketOptions::set_filter_accept_all(self)
    }
    fn set_filters(&self, filters: &[CanFilter]) -> io::Result<()> {
        SocketOptions::set_filters(self, filters)
    }
}

/// Waits until one of `fds` is readable or `deadline` passes. Returns false on the deadline.
/// Nanosecond resolution (ppoll), so a sub-millisecond window is not rounded up.
pub fn wait_readable(fds: &[RawFd], deadline: Instant) -> Result<bool, BusError> {
    wait(fds, || {
        deadline
            .saturating_duration_since(Instant::now())
            .as_nanos() as u64
    })
}

/// `wait_readable` with an absolute CLOCK_MONOTONIC deadline in nanoseconds: the loop's own
/// clock, so the receive window is measured from the cycle's start, not from when it woke.
pub fn wait_readable_ns(fds: &[RawFd], deadline_ns: u64) -> Result<bool, BusError> {
    wait(fds, || deadline_ns.saturating_sub(monotonic_ns()))
}

/// CLOCK_MONOTONIC in nanoseconds.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn wait(fds: &[RawFd], left_ns: impl Fn() -> u64) -> Result<bool, BusError> {
    let mut pfds = [libc::pollfd {
        fd: -1,
        events: libc::POLLIN,
        revents: 0,
    }; 4];
    let n = fds.len().min(pfds.len());
    for (p, &fd) in pfds.iter_mut().zip(fds) {
        p.fd = fd;
    }
    loop {
        let left = left_ns();
        if left == 0 {
            return Ok(false);
        }
        let ts = libc::timespec {
            tv_sec: (left / 1_000_000_000) as libc::time_t,
            tv_nsec: (left % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: pfds is a valid array of n pollfd structs, ts a valid timespec, no sigmask.
        let r = unsafe { libc::ppoll(pfds.as_mut_ptr(), n as libc::nfds_t, &ts, std::ptr::null()) };
        if r > 0 {
            return Ok(true);
        }
        if r < 0 {
            let err = io::Error::last_os_error();
            if err.kind() != io::ErrorKind::Interrupted {
                return Err(BusError::Io(err.raw_os_error().unwrap_or(0)));
            }
        }
    }
}

impl Bus for SocketCanBus {
    fn send(&mut self, frame: &Frame) -> Result<(), TxError> {
        if self.state == BusState::BusOff {
            return Err(TxError::BusOff);
        }
        let id = StandardId::new(frame.id as u16).ok_or(TxError::Unsupported)?;
        let res = match (&self.sock, frame.fd) {
            (Sock::Classic(s), false) => {
                let f = CanDataFrame::new(id, frame.data()).ok_or(TxError::Unsupported)?;
                s.write_frame(&CanFrame::from(f))
            }
            (Sock::Classic(_), true) => return Err(TxError::Unsupported),
            (Sock::Fd(s), false) => {
                let f = CanDataFrame::new(id, frame.data()).ok_or(TxError::Unsupported)?;
                s.write_frame(&f)
            }
            (Sock::Fd(s), true) => {
                let mut f = CanFdFrame::new(id, frame.data()).ok_or(TxError::Unsupported)?;
                f.set_brs(frame.brs);
                s.write_frame(&f)
            }
        };
        match res {
            Ok(()) => {
                self.counters.tx_frames += 1;
                self.counters.bits += crate::busload::classic_frame_bits(frame.len());
                Ok(())
            }
            Err(e)
                if e.raw_os_error() == Some(libc::ENOBUFS)
                    || e.kind() == io::ErrorKind::WouldBlock =>
            {
                self.counters.tx_overflow += 1;
                Err(TxError::Overflow)
            }
            Err(e) => Err(TxError::Io(e.raw_os_error().unwrap_or(0))),
        }
    }

    fn recv_until(&mut self, deadline: Instant) -> Result<Option<RxFrame>, BusError> {
        loop {
            if let Some(f) = self.try_recv()? {
                return Ok(Some(f));
            }
            if !wait_readable(&[self.raw_fd()], deadline)? {
                return Ok(None);
            }
        }
    }

    fn counters(&self) -> BusCounters {
        self.counters
    }

    fn state(&self) -> BusState {
        self.state
    }

    fn fd_capable(&self) -> bool {
        matches!(self.sock, Sock::Fd(_))
    }
}

/// Nanoseconds since the Unix epoch, for comparing with RX timestamps.
pub fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_status_bits_map_to_bus_states() {
        use BusState::*;
        assert_eq!(
            error_state_from_ctrl(ErrorActive, CAN_ERR_CRTL_RX_PASSIVE),
            ErrorPassive
        );
        assert_eq!(
            error_state_from_ctrl(ErrorActive, CAN_ERR_CRTL_TX_WARNING),
            ErrorWarning
        );
        assert_eq!(
            error_state_from_ctrl(ErrorPassive, CAN_ERR_CRTL_ACTIVE),
            ErrorActive
        );
        assert_eq!(error_state_from_ctrl(ErrorWarning, 0), ErrorWarning);
    }
}
