//! CANopen device descriptions, EDS and DCF files (CiA 306), as vendors write them: the
//! device's identity, its objects with type, access, PDO mapping, default value and (DCF)
//! the value it is to be configured with. The emulator builds each device's object
//! dictionary from the shipped EDS files; the boot-up checks a device against its EDS and
//! writes a DCF's values.
//!
//! The rules, and where they differ from python-canopen, are written where they are kept:
//! `ini` (the INI layer: comments, case, what is refused), `number` (integers, `$NODEID`,
//! ranges, reals, strings, bytes), `objects` (object types, members, DOMAIN defaults),
//! `compact` (`CompactSubObj`), `fields` (one section's keys). Here: `[DeviceInfo]`
//! (needed), `[DeviceComissioning]` (a DCF's NodeID and Baudrate, CiA 306's spelling),
//! `[DummyUsage]` (the data types the device accepts as dummy mapping entries: no
//! objects). A text that is not UTF-8 is read with U+FFFD for its bad bytes (`load`).

mod compact;
mod fields;
mod ini;
mod number;
mod objects;
mod types;

use std::collections::BTreeMap;
use std::path::Path;

pub use number::{ValueError, encode};
pub use types::{Access, Container, DataType, EdsError, Kind, ObjectDesc, ObjectType, Value};

/// A device description.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceDescription {
    pub product_name: String,
    pub vendor_id: u32,
    pub product_code: u32,
    pub revision: u32,
    /// The variables by (index, sub-index); a VAR object is sub-index 0. The members of a
    /// `CompactSubObj` array are here as if written out.
    pub objects: BTreeMap<(u16, u8), ObjectDesc>,
    /// The ARRAY, RECORD and DEFSTRUCT objects by index (their members are in `objects`).
    pub containers: BTreeMap<u16, Container>,
    /// `[DummyUsage]`: the data types (0x0001..) the device accepts as dummy mapping
    /// entries.
    pub dummy_usage: Vec<u16>,
    /// `[DeviceComissioning] NodeID` (a DCF).
    pub node_id_from_file: Option<u8>,
    /// `[DeviceComissioning] Baudrate`, kbit/s (a DCF).
    pub baudrate_kbit: Option<u32>,
    /// The node ID `$NODEID` stood for: the caller's, else the file's.
    pub node_id: Option<u8>,
}

/// A value the device is to be configured with (DCF `ParameterValue`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfiguredValue {
    pub index: u16,
    pub sub: u8,
    pub data_type: DataType,
    pub bytes: Vec<u8>,
}

const NO_NODE: &str = "no node ID was given and the file has no [DeviceComissioning] NodeID";

impl DeviceDescription {
    /// Parses an EDS or DCF text for the device at `node` (for `$NODEID`); `file` names it
    /// in errors.
    pub fn parse(text: &str, file: &str, node: u8) -> Result<Self, EdsError> {
        Self::read(text, file, Some(node))
    }

    /// `parse` of a description built into the program, each (text, node) parsed once per
    /// process: a campaign boots its devices and builds its emulator for every run, and
    /// parsing the shipped EDS files again each time was a tenth of a short campaign.
    pub fn parse_static(text: &'static str, file: &str, node: u8) -> Result<Self, EdsError> {
        type Key = (usize, usize, u8);
        type Cache = std::sync::Mutex<std::collections::HashMap<Key, DeviceDescription>>;
        static CACHE: std::sync::OnceLock<Cache> = std::sync::OnceLock::new();
        let cache = CACHE.get_or_init(Default::default);
        let key = (text.as_ptr() as usize, text.len(), node);
        if let Some(d) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(d);
        }
        let d = Self::parse(text, file, node)?;
        if let Ok(mut c) = cache.lock() {
            c.insert(key, d.clone());
        }
        Ok(d)
    }

    /// Parses a text; `$NODEID` is `node`, else the file's `[DeviceComissioning] NodeID`
    /// (a value that uses it with neither is refused).
    pub fn read(text: &str, file: &str, node: Option<u8>) -> Result<Self, EdsError> {
        let secs = ini::read(text).map_err(|(line, m)| EdsError::Parse {
            file: file.into(),
            message: format!("line {line}: {m}"),
        })?;
        let info = secs.get("deviceinfo").ok_or_else(|| EdsError::Parse {
            file: file.into(),
            message: "no [DeviceInfo] section".into(),
        })?;
        let ctx = fields::Ctx {
            file,
            node: None,
            no_node_hint: NO_NODE,
        };
        let id = |k: &str| fields::plain_max(&ctx, info, k, u32::MAX.into());
        let (vendor_id, product_code, revision) = (
            id("VendorNumber")?,
            id("ProductNumber")?,
            id("RevisionNumber")?,
        );
        let (node_id_from_file, baudrate_kbit) = commissioning(&ctx, &secs)?;
        let node_id = node.or(node_id_from_file);
        let ctx = fields::Ctx {
            node: node_id,
            ..ctx
        };
        let objs = objects::build(&ctx, &secs)?;
        Ok(DeviceDescription {
            product_name: info.get("ProductName").unwrap_or_default().to_string(),
            vendor_id: vendor_id.unwrap_or(0) as u32,
            product_code: product_code.unwrap_or(0) as u32,
            revision: revision.unwrap_or(0) as u32,
            objects: objs.variables,
            containers: objs.containers,
            dummy_usage: dummy_usage(&ctx, &secs)?,
            node_id_from_file,
            baudrate_kbit,
            node_id,
        })
    }

    /// Parses the bytes of file `path` (read by the caller's file module; a non-UTF-8
    /// byte, as in a code-page vendor file, reads as U+FFFD).
    pub fn from_bytes(bytes: &[u8], path: &Path, node: Option<u8>) -> Result<Self, EdsError> {
        Self::read(
            &String::from_utf8_lossy(bytes),
            &path.display().to_string(),
            node,
        )
    }

    /// The device type (0x1000), if the description has it.
    pub fn device_type(&self) -> Option<u32> {
        let v = &self.objects.get(&(0x1000, 0))?.default;
        Some(u32::from_le_bytes(v.get(..4)?.try_into().ok()?))
    }

    /// Every object with a value to configure (DCF `ParameterValue`, `[xxxxValue]`), in
    /// index and sub-index order.
    pub fn configured_values(&self) -> Vec<ConfiguredValue> {
        self.objects
            .iter()
            .filter_map(|(&(index, sub), o)| {
                Some(ConfiguredValue {
                    index,
                    sub,
                    data_type: o.data_type,
                    bytes: o.value.clone()?,
                })
            })
            .collect()
    }
}

/// `[DeviceComissioning]` NodeID (1..=127) and Baudrate (kbit/s), if there.
fn commissioning(
    ctx: &fields::Ctx,
    secs: &ini::Sections,
) -> Result<(Option<u8>, Option<u32>), EdsError> {
    let Some(sec) = secs.get("devicecomissioning") else {
        return Ok((None, None));
    };
    let node = fields::plain_max(ctx, sec, "NodeID", 127)?;
    if node == Some(0) {
        return Err(ctx.err(sec, "NodeID", "0 is no node ID (1..=127)".into()));
    }
    let rate = fields::plain_max(ctx, sec, "Baudrate", u32::MAX.into())?;
    Ok((node.map(|n| n as u8), rate.map(|r| r as u32)))
}

/// The `DummyXXXX=1` entries of `[DummyUsage]`.
fn dummy_usage(ctx: &fields::Ctx, secs: &ini::Sections) -> Result<Vec<u16>, EdsError> {
    let Some(sec) = secs.get("dummyusage") else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for e in sec.entries.values() {
        let code = e
            .key
            .get(..5)
            .filter(|p| p.eq_ignore_ascii_case("dummy") && e.key.len() == 9)
            .and_then(|_| u16::from_str_radix(&e.key[5..], 16).ok())
            .ok_or_else(|| ctx.err(sec, &e.key, "is no DummyXXXX key".into()))?;
        if fields::plain_max(ctx, sec, &e.key, 1)? == Some(1) {
            out.push(code);
        }
    }
    out.sort_unstable();
    Ok(out)
}

#[cfg(test)]
mod tests;
