//! What a description is made of: data types (CiA 301 §7.4.7), access types, object types,
//! one object as read, and why a file cannot be used.

/// A CiA 301 data type (the EDS `DataType` number). Every static type has its variant;
/// anything else (a complex type 0x0020.., a manufacturer type, a reserved code) is
/// `Other`, kept as opaque bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    Boolean,
    Integer8,
    Integer16,
    Integer32,
    Unsigned8,
    Unsigned16,
    Unsigned32,
    Real32,
    VisibleString,
    OctetString,
    UnicodeString,
    TimeOfDay,
    TimeDifference,
    Domain,
    Integer24,
    Real64,
    Integer40,
    Integer48,
    Integer56,
    Integer64,
    Unsigned24,
    Unsigned40,
    Unsigned48,
    Unsigned56,
    Unsigned64,
    Other(u16),
}

/// How a data type's value is written in a file and held in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// An integer of `bits` bits (BOOLEAN is a 1-bit unsigned integer held in one byte;
    /// TIME_OF_DAY and TIME_DIFFERENCE are held as their 48 bits).
    Int {
        signed: bool,
        bits: u32,
    },
    Real32,
    Real64,
    /// Text, as UTF-8 bytes (VISIBLE_STRING).
    Visible,
    /// Text, as UTF-16LE code units (UNICODE_STRING, CiA 301: an array of UNSIGNED16).
    Unicode,
    /// Opaque bytes, written as hex digits (OCTET_STRING, DOMAIN, anything unknown).
    Bytes,
}

const CODES: [(u16, DataType); 25] = [
    (0x0001, DataType::Boolean),
    (0x0002, DataType::Integer8),
    (0x0003, DataType::Integer16),
    (0x0004, DataType::Integer32),
    (0x0005, DataType::Unsigned8),
    (0x0006, DataType::Unsigned16),
    (0x0007, DataType::Unsigned32),
    (0x0008, DataType::Real32),
    (0x0009, DataType::VisibleString),
    (0x000A, DataType::OctetString),
    (0x000B, DataType::UnicodeString),
    (0x000C, DataType::TimeOfDay),
    (0x000D, DataType::TimeDifference),
    (0x000F, DataType::Domain),
    (0x0010, DataType::Integer24),
    (0x0011, DataType::Real64),
    (0x0012, DataType::Integer40),
    (0x0013, DataType::Integer48),
    (0x0014, DataType::Integer56),
    (0x0015, DataType::Integer64),
    (0x0016, DataType::Unsigned24),
    (0x0018, DataType::Unsigned40),
    (0x0019, DataType::Unsigned48),
    (0x001A, DataType::Unsigned56),
    (0x001B, DataType::Unsigned64),
];

impl DataType {
    /// A static CiA 301 type from its number (none for any other number).
    pub fn from_code(code: u16) -> Option<Self> {
        CODES.iter().find(|(c, _)| *c == code).map(|(_, t)| *t)
    }

    /// The type of `code`, `Other` when it is no static type.
    pub fn of(code: u16) -> Self {
        Self::from_code(code).unwrap_or(DataType::Other(code))
    }

    /// Its number, as the file writes it.
    pub fn code(self) -> u16 {
        match self {
            DataType::Other(c) => c,
            t => CODES.iter().find(|(_, x)| *x == t).map_or(0, |(c, _)| *c),
        }
    }

    /// How its values are written and held.
    pub fn kind(self) -> Kind {
        use DataType::*;
        let int = |signed, bits| Kind::Int { signed, bits };
        match self {
            Boolean => int(false, 1),
            Integer8 => int(true, 8),
            Integer16 => int(true, 16),
            Integer24 => int(true, 24),
            Integer32 => int(true, 32),
            Integer40 => int(true, 40),
            Integer48 => int(true, 48),
            Integer56 => int(true, 56),
            Integer64 => int(true, 64),
            Unsigned8 => int(false, 8),
            Unsigned16 => int(false, 16),
            Unsigned24 => int(false, 24),
            Unsigned32 => int(false, 32),
            Unsigned40 => int(false, 40),
            Unsigned48 | TimeOfDay | TimeDifference => int(false, 48),
            Unsigned56 => int(false, 56),
            Unsigned64 => int(false, 64),
            Real32 => Kind::Real32,
            Real64 => Kind::Real64,
            VisibleString => Kind::Visible,
            UnicodeString => Kind::Unicode,
            OctetString | Domain | Other(_) => Kind::Bytes,
        }
    }

    /// Its size in bytes (none for a string, a DOMAIN or an unknown type: as long as its
    /// value).
    pub fn size(self) -> Option<usize> {
        match self.kind() {
            Kind::Int { bits, .. } => Some(bits.div_ceil(8) as usize),
            Kind::Real32 => Some(4),
            Kind::Real64 => Some(8),
            Kind::Visible | Kind::Unicode | Kind::Bytes => None,
        }
    }

    /// The CiA 301 name (`UNSIGNED8`; `0x0040` for an unknown type).
    pub fn name(self) -> String {
        use DataType::*;
        let s = match self {
            Boolean => "BOOLEAN",
            Integer8 => "INTEGER8",
            Integer16 => "INTEGER16",
            Integer24 => "INTEGER24",
            Integer32 => "INTEGER32",
            Integer40 => "INTEGER40",
            Integer48 => "INTEGER48",
            Integer56 => "INTEGER56",
            Integer64 => "INTEGER64",
            Unsigned8 => "UNSIGNED8",
            Unsigned16 => "UNSIGNED16",
            Unsigned24 => "UNSIGNED24",
            Unsigned32 => "UNSIGNED32",
            Unsigned40 => "UNSIGNED40",
            Unsigned48 => "UNSIGNED48",
            Unsigned56 => "UNSIGNED56",
            Unsigned64 => "UNSIGNED64",
            Real32 => "REAL32",
            Real64 => "REAL64",
            VisibleString => "VISIBLE_STRING",
            OctetString => "OCTET_STRING",
            UnicodeString => "UNICODE_STRING",
            TimeOfDay => "TIME_OF_DAY",
            TimeDifference => "TIME_DIFFERENCE",
            Domain => "DOMAIN",
            Other(c) => return format!("0x{c:04X}"),
        };
        s.to_string()
    }
}

/// Who may read and write an object (CiA 306 `AccessType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    WriteOnly,
    ReadWrite,
    /// `rwr`: read-write, mapped (if at all) into a TPDO.
    ReadWriteRead,
    /// `rww`: read-write, mapped (if at all) into an RPDO.
    ReadWriteWrite,
    Const,
}

impl Access {
    /// `ro`, `wo`, `rw`, `rwr`, `rww`, `const`, in any case.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s.trim().to_ascii_lowercase().as_str() {
            "ro" => Access::ReadOnly,
            "wo" => Access::WriteOnly,
            "rw" => Access::ReadWrite,
            "rwr" => Access::ReadWriteRead,
            "rww" => Access::ReadWriteWrite,
            "const" => Access::Const,
            _ => return None,
        })
    }

    /// As CiA 306 writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Access::ReadOnly => "ro",
            Access::WriteOnly => "wo",
            Access::ReadWrite => "rw",
            Access::ReadWriteRead => "rwr",
            Access::ReadWriteWrite => "rww",
            Access::Const => "const",
        }
    }

    pub fn readable(self) -> bool {
        self != Access::WriteOnly
    }

    pub fn writable(self) -> bool {
        !matches!(self, Access::ReadOnly | Access::Const)
    }
}

/// CiA 301 object codes (the EDS `ObjectType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectType {
    Null,
    Domain,
    DefType,
    DefStruct,
    Var,
    Array,
    Record,
}

impl ObjectType {
    pub fn from_code(code: u64) -> Option<Self> {
        Some(match code {
            0x0 => ObjectType::Null,
            0x2 => ObjectType::Domain,
            0x5 => ObjectType::DefType,
            0x6 => ObjectType::DefStruct,
            0x7 => ObjectType::Var,
            0x8 => ObjectType::Array,
            0x9 => ObjectType::Record,
            _ => return None,
        })
    }

    pub fn code(self) -> u8 {
        match self {
            ObjectType::Null => 0x0,
            ObjectType::Domain => 0x2,
            ObjectType::DefType => 0x5,
            ObjectType::DefStruct => 0x6,
            ObjectType::Var => 0x7,
            ObjectType::Array => 0x8,
            ObjectType::Record => 0x9,
        }
    }

    /// The CiA 301 name (`VAR`, `ARRAY`, …).
    pub fn name(self) -> &'static str {
        match self {
            ObjectType::Null => "NULL",
            ObjectType::Domain => "DOMAIN",
            ObjectType::DefType => "DEFTYPE",
            ObjectType::DefStruct => "DEFSTRUCT",
            ObjectType::Var => "VAR",
            ObjectType::Array => "ARRAY",
            ObjectType::Record => "RECORD",
        }
    }

    /// An object with sub-objects (its section holds no value).
    pub fn has_members(self) -> bool {
        matches!(
            self,
            ObjectType::Array | ObjectType::Record | ObjectType::DefStruct
        )
    }
}

/// One variable of a description: a VAR, DOMAIN or DEFTYPE object (sub-index 0), or a
/// member of an ARRAY, RECORD or DEFSTRUCT.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDesc {
    pub name: String,
    pub data_type: DataType,
    pub access: Access,
    /// The default value as stored (little-endian bytes), `$NODEID` resolved; zeros of the
    /// type's size (empty for a string or DOMAIN) when the file gives none.
    pub default: Vec<u8>,
    pub pdo_mapping: bool,
    /// The object type of its own section (VAR for a member made from `CompactSubObj`).
    pub object_type: ObjectType,
    /// The file gives a default: `DefaultValue` is there and not empty for a number, and
    /// is hex for a DOMAIN or unknown type.
    pub default_given: bool,
    /// `DefaultValue` as written, if there.
    pub default_text: Option<String>,
    /// The value the device is to be configured with (a DCF's `ParameterValue`, or a
    /// compact array's `[xxxxValue]` entry), `$NODEID` resolved.
    pub value: Option<Vec<u8>>,
}

/// An ARRAY, RECORD or DEFSTRUCT object's own entries (its members are variables).
#[derive(Debug, Clone, PartialEq)]
pub struct Container {
    pub name: String,
    pub object_type: ObjectType,
    /// The members' type, if the section gives one (an ARRAY's).
    pub data_type: Option<DataType>,
    /// `CompactSubObj`, when not 0.
    pub compact: Option<u8>,
}

/// A value as the file meant it, from its bytes and type (for printing).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Unsigned(u64),
    Signed(i64),
    Real32(f32),
    Real64(f64),
    Text(String),
    Bytes(Vec<u8>),
}

impl DataType {
    /// What `bytes` (held as this type) mean.
    pub fn decode(self, bytes: &[u8]) -> Value {
        let mut b = [0u8; 8];
        for (d, s) in b.iter_mut().zip(bytes) {
            *d = *s;
        }
        let raw = u64::from_le_bytes(b);
        match self.kind() {
            Kind::Int { signed: false, .. } => Value::Unsigned(raw),
            Kind::Int { signed: true, bits } => {
                let shift = 64 - bits;
                Value::Signed(((raw << shift) as i64) >> shift)
            }
            Kind::Real32 => Value::Real32(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Kind::Real64 => Value::Real64(f64::from_le_bytes(b)),
            Kind::Visible => Value::Text(String::from_utf8_lossy(bytes).into_owned()),
            Kind::Unicode => {
                let units: Vec<u16> = bytes
                    .chunks(2)
                    .map(|c| u16::from_le_bytes([c[0], *c.get(1).unwrap_or(&0)]))
                    .collect();
                Value::Text(String::from_utf16_lossy(&units))
            }
            Kind::Bytes => Value::Bytes(bytes.to_vec()),
        }
    }
}

/// Why a description cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EdsError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: [{section}] {key}: {message}")]
    Field {
        file: String,
        section: String,
        key: String,
        message: String,
    },
}
