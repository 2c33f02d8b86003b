//! SDO abort codes (CiA 301 Table 22), their meaning, and which of them say "try again later".
//!
//! The list and the texts follow CiA 301 v4.2 Table 22 as CANopenNode quotes it
//! (CANopenNode/CANopenNode `301/CO_SDOserver.h`, `CO_SDO_abortCode_t`, and
//! `309/CO_gateway_ascii.c`, `errorDescsSDO`), checked code by code against python-canopen
//! 2.4.1 (`canopen/sdo/exceptions.py`, `SdoAbortedError.CODES`): both have the same 31 codes.
//! Where those two paraphrase (CANopenNode's "toggle bit not altered", python-canopen's
//! "SDO toggle bit error"), the text here is CiA's own wording, with a lower-case first letter
//! and no full stop, as it is quoted inside a sentence.

/// An SDO abort code (CiA 301 Table 22) with its meaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AbortCode(pub u32);

impl AbortCode {
    pub const TOGGLE: AbortCode = AbortCode(0x0503_0000);
    pub const TIMEOUT: AbortCode = AbortCode(0x0504_0000);
    pub const BAD_COMMAND: AbortCode = AbortCode(0x0504_0001);
    pub const BLOCK_SIZE: AbortCode = AbortCode(0x0504_0002);
    pub const SEQUENCE_NUMBER: AbortCode = AbortCode(0x0504_0003);
    pub const CRC: AbortCode = AbortCode(0x0504_0004);
    pub const OUT_OF_MEMORY: AbortCode = AbortCode(0x0504_0005);
    pub const UNSUPPORTED_ACCESS: AbortCode = AbortCode(0x0601_0000);
    pub const WRITE_ONLY: AbortCode = AbortCode(0x0601_0001);
    pub const READ_ONLY: AbortCode = AbortCode(0x0601_0002);
    pub const NO_OBJECT: AbortCode = AbortCode(0x0602_0000);
    pub const NOT_MAPPABLE: AbortCode = AbortCode(0x0604_0041);
    pub const PDO_TOO_LONG: AbortCode = AbortCode(0x0604_0042);
    pub const INCOMPATIBLE: AbortCode = AbortCode(0x0604_0043);
    pub const DEVICE_INCOMPATIBLE: AbortCode = AbortCode(0x0604_0047);
    pub const HARDWARE: AbortCode = AbortCode(0x0606_0000);
    pub const LENGTH_MISMATCH: AbortCode = AbortCode(0x0607_0010);
    pub const LENGTH_TOO_HIGH: AbortCode = AbortCode(0x0607_0012);
    pub const LENGTH_TOO_LOW: AbortCode = AbortCode(0x0607_0013);
    pub const NO_SUBINDEX: AbortCode = AbortCode(0x0609_0011);
    pub const INVALID_VALUE: AbortCode = AbortCode(0x0609_0030);
    pub const VALUE_TOO_HIGH: AbortCode = AbortCode(0x0609_0031);
    pub const VALUE_TOO_LOW: AbortCode = AbortCode(0x0609_0032);
    pub const MAX_BELOW_MIN: AbortCode = AbortCode(0x0609_0036);
    pub const NO_RESOURCE: AbortCode = AbortCode(0x060A_0023);
    pub const GENERAL: AbortCode = AbortCode(0x0800_0000);
    pub const NOT_STORED: AbortCode = AbortCode(0x0800_0020);
    pub const LOCAL_CONTROL: AbortCode = AbortCode(0x0800_0021);
    pub const DEVICE_STATE: AbortCode = AbortCode(0x0800_0022);
    pub const NO_DICTIONARY: AbortCode = AbortCode(0x0800_0023);
    pub const NO_DATA: AbortCode = AbortCode(0x0800_0024);

    /// Every code of CiA 301 Table 22, in the table's order.
    pub const TABLE_22: [AbortCode; 31] = [
        Self::TOGGLE,
        Self::TIMEOUT,
        Self::BAD_COMMAND,
        Self::BLOCK_SIZE,
        Self::SEQUENCE_NUMBER,
        Self::CRC,
        Self::OUT_OF_MEMORY,
        Self::UNSUPPORTED_ACCESS,
        Self::WRITE_ONLY,
        Self::READ_ONLY,
        Self::NO_OBJECT,
        Self::NOT_MAPPABLE,
        Self::PDO_TOO_LONG,
        Self::INCOMPATIBLE,
        Self::DEVICE_INCOMPATIBLE,
        Self::HARDWARE,
        Self::LENGTH_MISMATCH,
        Self::LENGTH_TOO_HIGH,
        Self::LENGTH_TOO_LOW,
        Self::NO_SUBINDEX,
        Self::INVALID_VALUE,
        Self::VALUE_TOO_HIGH,
        Self::VALUE_TOO_LOW,
        Self::MAX_BELOW_MIN,
        Self::NO_RESOURCE,
        Self::GENERAL,
        Self::NOT_STORED,
        Self::LOCAL_CONTROL,
        Self::DEVICE_STATE,
        Self::NO_DICTIONARY,
        Self::NO_DATA,
    ];

    /// The meaning CiA 301 Table 22 gives the code ("unknown abort code" for any other).
    pub fn text(self) -> &'static str {
        match self.0 {
            0x0503_0000 => "toggle bit not alternated",
            0x0504_0000 => "SDO protocol timed out",
            0x0504_0001 => "client/server command specifier not valid or unknown",
            0x0504_0002 => "invalid block size (block mode only)",
            0x0504_0003 => "invalid sequence number (block mode only)",
            0x0504_0004 => "CRC error (block mode only)",
            0x0504_0005 => "out of memory",
            0x0601_0000 => "unsupported access to an object",
            0x0601_0001 => "attempt to read a write only object",
            0x0601_0002 => "attempt to write a read only object",
            0x0602_0000 => "object does not exist in the object dictionary",
            0x0604_0041 => "object cannot be mapped to the PDO",
            0x0604_0042 => {
                "the number and length of the objects to be mapped would exceed PDO length"
            }
            0x0604_0043 => "general parameter incompatibility reason",
            0x0604_0047 => "general internal incompatibility in the device",
            0x0606_0000 => "access failed due to an hardware error",
            0x0607_0010 => "data type does not match, length of service parameter does not match",
            0x0607_0012 => "data type does not match, length of service parameter too high",
            0x0607_0013 => "data type does not match, length of service parameter too low",
            0x0609_0011 => "sub-index does not exist",
            0x0609_0030 => "invalid value for parameter (download only)",
            0x0609_0031 => "value of parameter written too high (download only)",
            0x0609_0032 => "value of parameter written too low (download only)",
            0x0609_0036 => "maximum value is less than minimum value",
            0x060A_0023 => "resource not available: SDO connection",
            0x0800_0000 => "general error",
            0x0800_0020 => "data cannot be transferred or stored to the application",
            0x0800_0021 => {
                "data cannot be transferred or stored to the application because of local control"
            }
            0x0800_0022 => {
                "data cannot be transferred or stored to the application because of the present \
                 device state"
            }
            0x0800_0023 => {
                "object dictionary dynamic generation fails or no object dictionary is present"
            }
            0x0800_0024 => "no data available",
            _ => "unknown abort code",
        }
    }

    /// The device refused for now, not for good: the same request may succeed later, so it
    /// is worth asking again after a pause (`retry_delay_ns`). By the meanings CiA 301 gives:
    /// - 0x060A0023 *resource not available: SDO connection*: the server is busy with another
    ///   client's transfer; the connection is free again when that one ends.
    /// - 0x08000021 *… because of local control*: the device is operated locally (a panel,
    ///   its own application holds the object); remote access returns when that ends.
    /// - 0x08000022 *… because of the present device state*: refused in the state the device
    ///   is in (still booting, NMT or device-profile state); it may be accepted once the state
    ///   changes. A state only the client's own later writes change (the mapping of a PDO that
    ///   is still valid) is refused again: the retries are bounded for that.
    ///
    /// Not busy: 0x08000020 *data cannot be transferred or stored to the application* gives
    /// no reason, and CiA 301 has devices answer it to a wrong signature written to 1010h/1011h
    /// (store/restore parameters), which no retry cures; nor any other code (a request that is
    /// wrong stays wrong; a timeout, 0x05040000, is silence, not a refusal, and the callers
    /// retry that on their own terms).
    pub fn is_busy(self) -> bool {
        matches!(self.0, 0x060A_0023 | 0x0800_0021 | 0x0800_0022)
    }
}

/// The pause before asking a busy device again (`AbortCode::is_busy`): exponential backoff,
/// 10 ms before the first retry (`attempt` 0), then 20, 40, 80 … ms, never more than 500 ms.
pub fn retry_delay_ns(attempt: u32) -> u64 {
    const FIRST_NS: u64 = 10_000_000;
    const MAX_NS: u64 = 500_000_000;
    1u64.checked_shl(attempt)
        .and_then(|f| FIRST_NS.checked_mul(f))
        .map_or(MAX_NS, |d| d.min(MAX_NS))
}

impl std::fmt::Display for AbortCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "0x{:08X} ({})", self.0, self.text())
    }
}
