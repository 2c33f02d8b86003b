//! CANopen device descriptions (EDS/DCF, CiA 306: INI files, read with the `rust-ini`
//! crate): the device's identity and its objects with type, access and default value. The
//! emulator builds each device's object dictionary from the shipped EDS files; the boot-up
//! configuration checks a device against its EDS.

use std::collections::BTreeMap;
use std::path::Path;

/// CiA 301 basic data types (the ones a bench device uses).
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
    Integer64,
    Unsigned64,
    Real64,
}

impl DataType {
    /// From the EDS `DataType` number.
    pub fn from_code(code: u16) -> Option<Self> {
        Some(match code {
            0x0001 => DataType::Boolean,
            0x0002 => DataType::Integer8,
            0x0003 => DataType::Integer16,
            0x0004 => DataType::Integer32,
            0x0005 => DataType::Unsigned8,
            0x0006 => DataType::Unsigned16,
            0x0007 => DataType::Unsigned32,
            0x0008 => DataType::Real32,
            0x0009 => DataType::VisibleString,
            0x0011 => DataType::Real64,
            0x0015 => DataType::Integer64,
            0x001B => DataType::Unsigned64,
            _ => return None,
        })
    }

    /// Its size in bytes (none for a string: as long as its value).
    pub fn size(self) -> Option<usize> {
        Some(match self {
            DataType::Boolean | DataType::Integer8 | DataType::Unsigned8 => 1,
            DataType::Integer16 | DataType::Unsigned16 => 2,
            DataType::Integer32 | DataType::Unsigned32 | DataType::Real32 => 4,
            DataType::Integer64 | DataType::Unsigned64 | DataType::Real64 => 8,
            DataType::VisibleString => return None,
        })
    }
}

/// Who may read and write an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    ReadOnly,
    WriteOnly,
    ReadWrite,
    Const,
}

impl Access {
    fn parse(s: &str) -> Option<Self> {
        Some(match s.trim().to_ascii_lowercase().as_str() {
            "ro" => Access::ReadOnly,
            "wo" => Access::WriteOnly,
            "rw" | "rwr" | "rww" => Access::ReadWrite,
            "const" => Access::Const,
            _ => return None,
        })
    }

    pub fn readable(self) -> bool {
        self != Access::WriteOnly
    }

    pub fn writable(self) -> bool {
        matches!(self, Access::WriteOnly | Access::ReadWrite)
    }
}

/// One object (or sub-object) of a description.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDesc {
    pub name: String,
    pub data_type: DataType,
    pub access: Access,
    /// The default value as stored (little-endian bytes), `$NODEID` resolved.
    pub default: Vec<u8>,
    pub pdo_mapping: bool,
}

/// A device description.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceDescription {
    pub product_name: String,
    pub vendor_id: u32,
    pub product_code: u32,
    pub revision: u32,
    /// The variables by (index, sub-index); a VAR object is sub-index 0.
    pub objects: BTreeMap<(u16, u8), ObjectDesc>,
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

/// A number as an EDS writes it: decimal, `0x` hex, or `$NODEID+…`.
fn number(s: &str, node: u8) -> Option<u64> {
    let s = s.trim();
    let (base, rest) = match s.strip_prefix("$NODEID") {
        Some(r) => (node as u64, r.trim().strip_prefix('+').unwrap_or(r).trim()),
        None => (0, s),
    };
    if rest.is_empty() {
        return Some(base);
    }
    let v = match rest.strip_prefix("0x").or_else(|| rest.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16).ok()?,
        None => rest.parse::<i64>().ok().map(|v| v as u64)?,
    };
    Some(base.wrapping_add(v))
}

/// The default value's bytes for `t`.
fn encode(t: DataType, text: &str, node: u8) -> Option<Vec<u8>> {
    Some(match t {
        DataType::VisibleString => text.as_bytes().to_vec(),
        DataType::Real32 => {
            let v: f32 = if text.trim().is_empty() {
                0.0
            } else {
                text.trim().parse().ok()?
            };
            v.to_le_bytes().to_vec()
        }
        DataType::Real64 => {
            let v: f64 = if text.trim().is_empty() {
                0.0
            } else {
                text.trim().parse().ok()?
            };
            v.to_le_bytes().to_vec()
        }
        _ => {
            let v = if text.trim().is_empty() {
                0
            } else {
                number(text, node)?
            };
            let n = t.size().unwrap_or(4);
            v.to_le_bytes()[..n].to_vec()
        }
    })
}

/// The sections of an INI text by lower-case name (CiA 306 names are case-insensitive).
fn sections(ini: &ini::Ini) -> BTreeMap<String, BTreeMap<String, String>> {
    let mut out = BTreeMap::new();
    for (name, props) in ini.iter() {
        let Some(name) = name else { continue };
        let p: BTreeMap<String, String> = props
            .iter()
            .map(|(k, v)| (k.to_ascii_lowercase(), v.to_string()))
            .collect();
        out.insert(name.to_ascii_lowercase(), p);
    }
    out
}

impl DeviceDescription {
    /// Parses an EDS text for the device at `node` (for `$NODEID` defaults); `file` names it
    /// in errors.
    pub fn parse(text: &str, file: &str, node: u8) -> Result<Self, EdsError> {
        let ini = ini::Ini::load_from_str(text).map_err(|e| EdsError::Parse {
            file: file.into(),
            message: e.to_string(),
        })?;
        let secs = sections(&ini);
        let info = secs.get("deviceinfo").ok_or_else(|| EdsError::Parse {
            file: file.into(),
            message: "no [DeviceInfo] section".into(),
        })?;
        let num = |k: &str| info.get(k).and_then(|v| number(v, node)).unwrap_or(0) as u32;
        let mut d = DeviceDescription {
            product_name: info.get("productname").cloned().unwrap_or_default(),
            vendor_id: num("vendornumber"),
            product_code: num("productnumber"),
            revision: num("revisionnumber"),
            objects: BTreeMap::new(),
        };
        for (name, props) in &secs {
            let Some((index, sub)) = object_key(name) else {
                continue;
            };
            if !props.contains_key("datatype") {
                continue; // a RECORD/ARRAY header: its sub-objects carry the values
            }
            let field = |key: &str, message: String| EdsError::Field {
                file: file.into(),
                section: name.clone(),
                key: key.into(),
                message,
            };
            let get = |k: &str| props.get(k).map(String::as_str).unwrap_or("");
            let code = number(get("datatype"), node).ok_or_else(|| {
                field("DataType", format!("`{}` is not a number", get("datatype")))
            })?;
            let data_type = DataType::from_code(code as u16).ok_or_else(|| {
                field("DataType", format!("0x{code:04X} is not a supported type"))
            })?;
            let access = Access::parse(get("accesstype")).ok_or_else(|| {
                field(
                    "AccessType",
                    format!("`{}` is not ro, wo, rw or const", get("accesstype")),
                )
            })?;
            let default = encode(data_type, get("defaultvalue"), node).ok_or_else(|| {
                field(
                    "DefaultValue",
                    format!("`{}` does not fit {data_type:?}", get("defaultvalue")),
                )
            })?;
            let obj = ObjectDesc {
                name: get("parametername").to_string(),
                data_type,
                access,
                default,
                pdo_mapping: get("pdomapping").trim() == "1",
            };
            d.objects.insert((index, sub), obj);
        }
        Ok(d)
    }

    /// Reads and parses `path`.
    pub fn load(path: &Path, node: u8) -> Result<Self, EdsError> {
        let text = std::fs::read_to_string(path).map_err(|e| EdsError::Parse {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &path.display().to_string(), node)
    }

    /// The device type (0x1000), if the description has it.
    pub fn device_type(&self) -> Option<u32> {
        let v = &self.objects.get(&(0x1000, 0))?.default;
        Some(u32::from_le_bytes(v.get(..4)?.try_into().ok()?))
    }
}

/// `1018` → (0x1018, 0); `1018sub2` → (0x1018, 2); anything else (DeviceInfo, …) → none.
fn object_key(name: &str) -> Option<(u16, u8)> {
    let (idx, sub) = match name.split_once("sub") {
        Some((i, s)) => (i, u8::from_str_radix(s, 16).ok()?),
        None => (name, 0),
    };
    if idx.len() != 4 {
        return None;
    }
    Some((u16::from_str_radix(idx, 16).ok()?, sub))
}

#[cfg(test)]
mod tests {
    use super::*;

    const EDS: &str = "[DeviceInfo]\nVendorName=test\nVendorNumber=0x00000ABC\nProductName=probe\nProductNumber=0x408\nRevisionNumber=0x00010002\n\n\
[1000]\nParameterName=Device type\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00000198\nPDOMapping=0\n\n\
[1017]\nParameterName=Producer heartbeat time\nObjectType=0x7\nDataType=0x0006\nAccessType=rw\nDefaultValue=100\n\n\
[1400]\nParameterName=RPDO1 communication\nObjectType=0x9\nSubNumber=2\n\n\
[1400sub1]\nParameterName=COB-ID\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=$NODEID+0x200\n\n\
[1400Sub2]\nParameterName=Transmission type\nObjectType=0x7\nDataType=0x0005\nAccessType=rw\nDefaultValue=1\n\n\
[1008]\nParameterName=Manufacturer device name\nObjectType=0x7\nDataType=0x0009\nAccessType=const\nDefaultValue=probe one\n\n\
[6300]\nParameterName=Spool set-point\nObjectType=0x7\nDataType=0x0003\nAccessType=rww\nDefaultValue=-5\nPDOMapping=1\n";

    #[test]
    fn identity_objects_types_and_node_id_defaults() {
        let d = DeviceDescription::parse(EDS, "t.eds", 0x10).unwrap();
        assert_eq!(
            (d.vendor_id, d.product_code, d.revision),
            (0xABC, 0x408, 0x0001_0002)
        );
        assert_eq!(d.product_name, "probe");
        assert_eq!(d.device_type(), Some(0x198));
        assert_eq!(d.objects[&(0x1400, 1)].default, 0x210u32.to_le_bytes());
        assert_eq!(d.objects[&(0x1400, 2)].default, [1]);
        assert_eq!(d.objects[&(0x1017, 0)].default, 100u16.to_le_bytes());
        assert_eq!(d.objects[&(0x1008, 0)].default, b"probe one");
        assert_eq!(d.objects[&(0x1008, 0)].access, Access::Const);
        let sp = &d.objects[&(0x6300, 0)];
        assert_eq!(
            (sp.data_type, sp.access, sp.pdo_mapping),
            (DataType::Integer16, Access::ReadWrite, true)
        );
        assert_eq!(sp.default, (-5i16).to_le_bytes());
        assert!(
            !d.objects.contains_key(&(0x1400, 0)),
            "a record header is no variable"
        );
    }

    #[test]
    fn bad_descriptions_name_their_section_and_key() {
        let e = DeviceDescription::parse(
            &EDS.replace("AccessType=rww", "AccessType=maybe"),
            "t.eds",
            1,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.eds: [6300] AccessType: `maybe` is not ro, wo, rw or const"
        );
        let e = DeviceDescription::parse(
            &EDS.replace("DataType=0x0003", "DataType=0x0042"),
            "t.eds",
            1,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.eds: [6300] DataType: 0x0042 is not a supported type"
        );
        let e = DeviceDescription::parse("[1000]\nDataType=7\n", "x.eds", 1).unwrap_err();
        assert_eq!(e.to_string(), "x.eds: no [DeviceInfo] section");
        assert!(DeviceDescription::parse("[DeviceInfo\nx", "y.eds", 1).is_err());
    }
}
