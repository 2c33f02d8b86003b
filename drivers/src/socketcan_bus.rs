//! SocketCAN backend on the `socketcan` crate: classic and FD sockets, kernel filters for the
//! bench's IDs, error frames counted and turned into a bus state, ENOBUFS as a counted overflow.

use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::time::UNIX_EPOCH;

use socketcan::errors::{CanError, ControllerProblems, ErrorCause};
use socketcan::frame::CanErrorFrame;
use socketcan::id::ERR_MASK_ALL;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, CanFilter, CanFrame, CanSocket,
    EmbeddedFrame, Frame as _, Socket, SocketOptions, StandardId,
};

use crate::bus::{Bus, BusCounters, BusError, BusState, RxFrame, TxError};
use crate::frame::Frame;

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
            s.set_error_filter(ERR_MASK_ALL)?;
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
                CanAnyFrame::Error(e) => self.on_error_frame(e),
            }
        }
    }

    /// An error frame, decoded by socketcan: bus-off, restart and the controller's
    /// error-passive / warning / active transitions set the bus state.
    fn on_error_frame(&mut self, e: CanErrorFrame) {
        self.counters.error_frames += 1;
        for cause in CanError::from(e).causes() {
            match cause {
                ErrorCause::BusOff => {
                    if self.state != BusState::BusOff {
                        self.counters.bus_off_events += 1;
                    }
                    self.state = BusState::BusOff;
                }
                ErrorCause::Restarted => self.state = BusState::ErrorActive,
                ErrorCause::Controller(p) if self.state != BusState::BusOff => {
                    self.state = error_state_from_ctrl(self.state, *p)
                }
                _ => {}
            }
        }
    }
}

/// The controller state after a controller-status error frame.
fn error_state_from_ctrl(now: BusState, p: ControllerProblems) -> BusState {
    if p.intersects(ControllerProblems::RX_PASSIVE | ControllerProblems::TX_PASSIVE) {
        BusState::ErrorPassive
    } else if p.intersects(ControllerProblems::RX_WARNING | ControllerProblems::TX_WARNING) {
        BusState::ErrorWarning
    } else if p.contains(ControllerProblems::ACTIVE) {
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

/// Waits until one of `fds` is readable or the absolute CLOCK_MONOTONIC deadline (ns)
/// passes; false on the deadline. The loop's own clock, so a receive window is measured from
/// the cycle's start, not from when it woke; nanosecond resolution (ppoll), so a
/// sub-millisecond window is not rounded up.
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

impl SocketCanBus {
    /// Queues a frame without blocking; a full queue is a counted overflow.
    pub fn send(&mut self, frame: &Frame) -> Result<(), TxError> {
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

    /// The counters so far.
    pub fn counters(&self) -> BusCounters {
        self.counters
    }

    /// The controller's error state.
    pub fn state(&self) -> BusState {
        self.state
    }
}

/// One socket is a node on one bus.
impl Bus for SocketCanBus {
    fn bus_count(&self) -> usize {
        1
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        if bus != 0 {
            return Err(TxError::Unsupported);
        }
        SocketCanBus::send(self, frame)
    }

    fn recv_until(&mut self, deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        loop {
            if let Some(f) = self.try_recv()? {
                return Ok(Some((0, f)));
            }
            if !wait_readable_ns(&[self.raw_fd()], deadline_ns)? {
                return Ok(None);
            }
        }
    }

    fn counters(&self, _bus: usize) -> BusCounters {
        self.counters
    }

    fn state(&self, _bus: usize) -> BusState {
        self.state
    }
}

/// One or two interfaces, one socket each: the controller's buses on a real bench.
pub struct SocketCanBuses {
    buses: Vec<SocketCanBus>,
    next: usize,
}

impl SocketCanBuses {
    /// Opens every interface (at most two) with the same filter.
    pub fn open(
        ifaces: &[String],
        fd: bool,
        filter: &RxFilter,
    ) -> Result<Self, (String, io::Error)> {
        let buses = ifaces
            .iter()
            .take(2)
            .map(|i| SocketCanBus::open(i, fd, filter).map_err(|e| (i.clone(), e)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { buses, next: 0 })
    }

    /// The interface names, comma-separated.
    pub fn describe(&self) -> String {
        self.buses
            .iter()
            .map(|b| b.iface().to_string())
            .collect::<Vec<_>>()
            .join(",")
    }
}

impl Bus for SocketCanBuses {
    fn bus_count(&self) -> usize {
        self.buses.len()
    }

    fn send(&mut self, bus: usize, frame: &Frame) -> Result<(), TxError> {
        match self.buses.get_mut(bus) {
            Some(b) => b.send(frame),
            None => Err(TxError::Unsupported),
        }
    }

    /// Round-robin over the buses so one busy bus cannot starve the other; ppoll on both.
    fn recv_until(&mut self, deadline_ns: u64) -> Result<Option<(usize, RxFrame)>, BusError> {
        let n = self.buses.len();
        let mut fds = [0; 2];
        loop {
            for k in 0..n {
                let b = (self.next + k) % n;
                if let Some(f) = self.buses[b].try_recv()? {
                    self.next = (b + 1) % n;
                    return Ok(Some((b, f)));
                }
            }
            for (fd, bus) in fds.iter_mut().zip(&self.buses) {
                *fd = bus.raw_fd();
            }
            if !wait_readable_ns(&fds[..n], deadline_ns)? {
                return Ok(None);
            }
        }
    }

    fn counters(&self, bus: usize) -> BusCounters {
        self.buses.get(bus).map(|b| b.counters).unwrap_or_default()
    }

    fn state(&self, bus: usize) -> BusState {
        self.buses.get(bus).map_or(BusState::BusOff, |b| b.state)
    }
}

/// A frame of ours as socketcan's (classic or FD), for other socket types (tokio's).
pub fn to_socketcan(frame: &Frame) -> Result<CanAnyFrame, TxError> {
    let id = StandardId::new(frame.id as u16).ok_or(TxError::Unsupported)?;
    if frame.fd {
        let mut f = CanFdFrame::new(id, frame.data()).ok_or(TxError::Unsupported)?;
        f.set_brs(frame.brs);
        Ok(CanAnyFrame::Fd(f))
    } else {
        let f = CanDataFrame::new(id, frame.data()).ok_or(TxError::Unsupported)?;
        Ok(CanAnyFrame::Normal(f))
    }
}

/// A data frame of socketcan's as ours (remote and error frames are not).
pub fn from_socketcan(f: &CanAnyFrame) -> Option<Frame> {
    match f {
        CanAnyFrame::Normal(f) => Some(Frame::raw(
            f.raw_id(),
            f.is_extended(),
            false,
            false,
            f.data(),
        )),
        CanAnyFrame::Fd(f) => Some(Frame::raw(
            f.raw_id(),
            f.is_extended(),
            true,
            f.is_brs(),
            f.data(),
        )),
        _ => None,
    }
}

/// The kernel filter for exactly these 11-bit IDs (for other socket types).
pub fn id_filters(ids: &[u32]) -> Vec<CanFilter> {
    ids.iter()
        .map(|&id| CanFilter::new(id, 0x7FF | 0x4000_0000))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_status_bits_map_to_bus_states() {
        use BusState::*;
        use ControllerProblems as P;
        assert_eq!(
            error_state_from_ctrl(ErrorActive, P::RX_PASSIVE),
            ErrorPassive
        );
        assert_eq!(
            error_state_from_ctrl(ErrorActive, P::TX_WARNING),
            ErrorWarning
        );
        assert_eq!(error_state_from_ctrl(ErrorPassive, P::ACTIVE), ErrorActive);
        assert_eq!(
            error_state_from_ctrl(ErrorWarning, P::empty()),
            ErrorWarning
        );
    }
}
