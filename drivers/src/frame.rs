//! A CAN or CAN FD frame as a plain `Copy` value: no allocation, fits in the real-time cycle.

/// Largest payload of a CAN FD frame.
pub const MAX_FD_LEN: usize = 64;
/// Largest payload of a classic CAN frame.
pub const MAX_CLASSIC_LEN: usize = 8;

/// The valid CAN FD payload lengths (DLC 9..15 map to 12..64 bytes).
pub const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// A data frame. `fd` marks a CAN FD frame; `brs` its bit-rate switch.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    pub id: u32,
    pub extended: bool,
    pub fd: bool,
    pub brs: bool,
    len: u8,
    data: [u8; MAX_FD_LEN],
}

/// Why a frame could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("CAN ID 0x{0:X} does not fit the identifier format")]
    IdTooLarge(u32),
    #[error("payload of {0} bytes is too long for this frame type")]
    TooLong(usize),
    #[error("{0} bytes is not a valid CAN FD length")]
    BadFdLength(usize),
}

impl Frame {
    /// A classic CAN frame with an 11-bit identifier.
    pub fn classic(id: u32, payload: &[u8]) -> Result<Self, FrameError> {
        if id > 0x7FF {
            return Err(FrameError::IdTooLarge(id));
        }
        if payload.len() > MAX_CLASSIC_LEN {
            return Err(FrameError::TooLong(payload.len()));
        }
        Ok(Self::raw(id, false, false, false, payload))
    }

    /// A CAN FD frame with an 11-bit identifier and bit-rate switch.
    pub fn fd(id: u32, payload: &[u8]) -> Result<Self, FrameError> {
        if id > 0x7FF {
            return Err(FrameError::IdTooLarge(id));
        }
        if payload.len() > MAX_FD_LEN {
            return Err(FrameError::TooLong(payload.len()));
        }
        if !FD_LENGTHS.contains(&payload.len()) {
            return Err(FrameError::BadFdLength(payload.len()));
        }
        Ok(Self::raw(id, false, true, true, payload))
    }

    /// Any frame the backends can hand in (used when converting received frames).
    pub(crate) fn raw(id: u32, extended: bool, fd: bool, brs: bool, payload: &[u8]) -> Self {
        let len = payload.len().min(MAX_FD_LEN);
        let mut data = [0u8; MAX_FD_LEN];
        data[..len].copy_from_slice(&payload[..len]);
        Self {
            id,
            extended,
            fd,
            brs,
            len: len as u8,
            data,
        }
    }

    /// The payload.
    pub fn data(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    /// Payload length in bytes.
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// True for a frame without payload.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:03X}{}[{}]",
            self.id,
            if self.fd { "##" } else { "#" },
            self.len
        )?;
        for b in self.data() {
            write!(f, " {b:02X}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_frames_refuse_long_payloads_and_ids() {
        assert_eq!(
            Frame::classic(0x800, &[]),
            Err(FrameError::IdTooLarge(0x800))
        );
        assert_eq!(Frame::classic(0x10, &[0; 9]), Err(FrameError::TooLong(9)));
        let f = Frame::classic(0x123, &[1, 2, 3]).unwrap();
        assert_eq!(f.data(), &[1, 2, 3]);
        assert!(!f.fd);
    }

    #[test]
    fn fd_frames_need_a_valid_fd_length() {
        assert_eq!(Frame::fd(0x10, &[0; 9]), Err(FrameError::BadFdLength(9)));
        assert_eq!(Frame::fd(0x10, &[0; 12]).unwrap().len(), 12);
        assert_eq!(Frame::fd(0x10, &[0; 65]), Err(FrameError::TooLong(65)));
    }
}
