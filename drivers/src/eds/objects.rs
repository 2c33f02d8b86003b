//! The object sections of a description into variables and their containers.
//!
//! * `[xxxx]` (4 hex digits) is an object; `ObjectType` is VAR when missing (CiA 306
//!   §4.6.3.2). VAR, DOMAIN and DEFTYPE objects are one variable (sub-index 0); ARRAY,
//!   RECORD and DEFSTRUCT objects are a container whose members are `[xxxxsubN]` sections
//!   (N hex, `sub`/`Sub`/`SUB`); NULL objects hold nothing.
//! * A variable needs `ParameterName`, `DataType` (a DOMAIN object may leave it out: DOMAIN)
//!   and `AccessType`; `PDOMapping` is 0 or 1 (`0x0`, `0x1` too), 0 when missing. A
//!   container needs only `ParameterName` (a `DataType` without `AccessType` is fine).
//! * `CompactSubObj=N` on an ARRAY (CiA 306 §4.5.2.3; lely-core also reads it on a RECORD
//!   whose members share one type, and its dcfgen writes PDO mappings so) stands for sub 0, UNSIGNED8, `ro`,
//!   default N, named `NrOfObjects`, and subs 1..N with the section's DataType, AccessType,
//!   PDOMapping, DefaultValue and ParameterValue, named `<ParameterName>k` unless
//!   `[xxxxName]` names them (`NrOfEntries`, then `k=name`, k decimal); `[xxxxValue]`
//!   (same layout) gives their values (ParameterValue). This is how lely-core reads the
//!   standard (src/co/dcf.c, co_obj_parse_cfg, co_obj_parse_names, co_obj_parse_values).
//! * `DefaultValue` and `ParameterValue` are read as `number.rs` says; an empty one is no
//!   value. A DOMAIN (or unknown type) default that is not hex (objdictgen's `@ABCD`) is
//!   kept as its text, with no bytes: nothing is written from a default. A ParameterValue
//!   must be usable: the boot writes it.

use std::collections::BTreeMap;

use super::fields::{Ctx, name, object_type, plain_max, variable};
use super::ini::{Section, Sections};
use super::types::{Container, DataType, EdsError, ObjectDesc, ObjectType};

/// What the object sections hold.
#[derive(Debug, Default)]
pub struct Objects {
    pub variables: BTreeMap<(u16, u8), ObjectDesc>,
    pub containers: BTreeMap<u16, Container>,
}

/// What a section name says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SectionKind {
    Object(u16),
    Member(u16, u8),
    Names(u16),
    Values(u16),
    Other,
}

/// Sections that begin with 4 hex digits are object sections, and must be well formed.
pub fn classify(name: &str) -> Result<SectionKind, String> {
    let hex4 = name.len() >= 4
        && name.is_char_boundary(4)
        && name[..4].chars().all(|c| c.is_ascii_hexdigit());
    if !hex4 {
        return Ok(SectionKind::Other);
    }
    let index = u16::from_str_radix(&name[..4], 16).map_err(|e| e.to_string())?;
    let rest = name[4..].to_ascii_lowercase();
    Ok(match rest.as_str() {
        "" => SectionKind::Object(index),
        "name" => SectionKind::Names(index),
        "value" => SectionKind::Values(index),
        // CiA 306's other per-object sections: links to other objects, a DCF's names of a
        // compact array's members; nothing the bench uses
        "objectlinks" | "denotation" => SectionKind::Other,
        r => {
            let sub = r
                .strip_prefix("sub")
                .filter(|s| !s.is_empty() && s.chars().all(|c| c.is_ascii_hexdigit()))
                .and_then(|s| u8::from_str_radix(s, 16).ok())
                .ok_or_else(|| {
                    format!(
                        "[{name}] is no object section (XXXX, XXXXsubNN, XXXXName, XXXXValue, XXXXObjectLinks or XXXXDenotation; hex)"
                    )
                })?;
            SectionKind::Member(index, sub)
        }
    })
}

/// The object sections of `secs` (their members and compact arrays included).
pub fn build(ctx: &Ctx, secs: &Sections) -> Result<Objects, EdsError> {
    let mut out = Objects::default();
    let kinds: Vec<(&Section, SectionKind)> = secs
        .values()
        .map(|s| {
            classify(&s.name)
                .map(|k| (s, k))
                .map_err(|m| EdsError::Parse {
                    file: ctx.file.into(),
                    message: format!("line {}: {m}", s.line),
                })
        })
        .collect::<Result<_, _>>()?;
    for (sec, kind) in &kinds {
        if let SectionKind::Object(index) = kind {
            object(ctx, secs, sec, *index, &mut out)?;
        }
    }
    for (sec, kind) in &kinds {
        match *kind {
            SectionKind::Member(index, sub) => member(ctx, sec, index, sub, &mut out)?,
            SectionKind::Names(index) | SectionKind::Values(index) => {
                if out.containers.get(&index).and_then(|c| c.compact).is_none() {
                    let m = format!("[{index:04X}] has no CompactSubObj");
                    return Err(ctx.err(sec, "NrOfEntries", m));
                }
            }
            SectionKind::Object(_) | SectionKind::Other => {}
        }
    }
    Ok(out)
}

/// One `[xxxx]` section.
fn object(
    ctx: &Ctx,
    secs: &Sections,
    sec: &Section,
    index: u16,
    out: &mut Objects,
) -> Result<(), EdsError> {
    let ot = object_type(ctx, sec)?;
    if ot == ObjectType::Null {
        return Ok(());
    }
    if !ot.has_members() {
        out.variables.insert((index, 0), variable(ctx, sec, ot)?);
        return Ok(());
    }
    let compact = plain_max(ctx, sec, "CompactSubObj", 0xFF)?.filter(|n| *n > 0);
    if compact.is_some() && ot == ObjectType::DefStruct {
        let m = "is for ARRAY and RECORD objects, this is a DEFSTRUCT".to_string();
        return Err(ctx.err(sec, "CompactSubObj", m));
    }
    let data_type = plain_max(ctx, sec, "DataType", 0xFFFF)?.map(|c| DataType::of(c as u16));
    let container = Container {
        name: name(ctx, sec)?,
        object_type: ot,
        data_type,
        compact: compact.map(|n| n as u8),
    };
    if let Some(n) = container.compact {
        for (sub, o) in super::compact::members(ctx, secs, sec, index, n)? {
            out.variables.insert((index, sub), o);
        }
    }
    out.containers.insert(index, container);
    Ok(())
}

/// One `[xxxxsubN]` section.
fn member(
    ctx: &Ctx,
    sec: &Section,
    index: u16,
    sub: u8,
    out: &mut Objects,
) -> Result<(), EdsError> {
    let Some(parent) = out.containers.get(&index) else {
        let m = match out.variables.get(&(index, 0)) {
            Some(o) => format!(
                "[{index:04X}] is a {}: it has no members",
                o.object_type.name()
            ),
            None => format!("there is no [{index:04X}] section"),
        };
        return Err(ctx.err(sec, "ParameterName", m));
    };
    if parent.compact.is_some() {
        let m = format!("[{index:04X}] has CompactSubObj: its members are not written out");
        return Err(ctx.err(sec, "ParameterName", m));
    }
    let ot = object_type(ctx, sec)?;
    if !matches!(ot, ObjectType::Var | ObjectType::Domain) {
        let m = format!("a member is a VAR or DOMAIN, not a {}", ot.name());
        return Err(ctx.err(sec, "ObjectType", m));
    }
    out.variables.insert((index, sub), variable(ctx, sec, ot)?);
    Ok(())
}
