//! One section's fields: the numbers, names, types and values of one variable.

use super::ini::Section;
use super::number::{self, ValueError};
use super::types::{Access, DataType, EdsError, Kind, ObjectDesc, ObjectType};

/// The file's name and the node ID for `$NODEID`.
pub struct Ctx<'a> {
    pub file: &'a str,
    pub node: Option<u8>,
    /// Where the node ID comes from, for the error when there is none.
    pub no_node_hint: &'a str,
}

impl Ctx<'_> {
    pub fn err(&self, sec: &Section, key: &str, message: String) -> EdsError {
        EdsError::Field {
            file: self.file.into(),
            section: sec.name.clone(),
            key: key.into(),
            message,
        }
    }
}

/// A number without `$NODEID` (DataType, ObjectType, PDOMapping, …), if the key is there
/// and not empty.
pub fn plain(ctx: &Ctx, sec: &Section, key: &str) -> Result<Option<u64>, EdsError> {
    let Some(text) = sec.get(key).filter(|t| !t.is_empty()) else {
        return Ok(None);
    };
    match number::integer(text, None) {
        Ok(v) if (0..=i128::from(u64::MAX)).contains(&v.value) && !v.uses_node_id => {
            Ok(Some(v.value as u64))
        }
        _ => Err(ctx.err(sec, key, format!("`{text}` is not a number"))),
    }
}

/// A plain number that must be at most `max`.
pub fn plain_max(ctx: &Ctx, sec: &Section, key: &str, max: u64) -> Result<Option<u64>, EdsError> {
    match plain(ctx, sec, key)? {
        Some(v) if v > max => Err(ctx.err(sec, key, format!("{v} is over {max}"))),
        v => Ok(v),
    }
}

pub fn object_type(ctx: &Ctx, sec: &Section) -> Result<ObjectType, EdsError> {
    let Some(code) = plain(ctx, sec, "ObjectType")? else {
        return Ok(ObjectType::Var);
    };
    ObjectType::from_code(code).ok_or_else(|| {
        ctx.err(
            sec,
            "ObjectType",
            format!("0x{code:X} is none of 0x0 NULL, 0x2 DOMAIN, 0x5 DEFTYPE, 0x6 DEFSTRUCT, 0x7 VAR, 0x8 ARRAY, 0x9 RECORD"),
        )
    })
}

pub fn name(ctx: &Ctx, sec: &Section) -> Result<String, EdsError> {
    sec.get("ParameterName")
        .map(str::to_string)
        .ok_or_else(|| ctx.err(sec, "ParameterName", "missing".into()))
}

/// `value` of `key` as `t`, or why it cannot be used.
pub fn value_of(
    ctx: &Ctx,
    sec: &Section,
    key: &str,
    t: DataType,
    text: &str,
) -> Result<Vec<u8>, EdsError> {
    number::encode(t, text, ctx.node).map_err(|e| {
        let why = match e {
            ValueError::Syntax(m) | ValueError::Range(m) => m,
            ValueError::NoNodeId => format!("`{text}` needs a node ID: {}", ctx.no_node_hint),
        };
        ctx.err(sec, key, why)
    })
}

/// The default: its bytes (zeros when none), whether the file gives one, its text.
fn default_of(
    ctx: &Ctx,
    sec: &Section,
    t: DataType,
) -> Result<(Vec<u8>, bool, Option<String>), EdsError> {
    let text = sec.get("DefaultValue").map(str::to_string);
    let none = vec![0; t.size().unwrap_or(0)];
    let Some(s) = text.as_deref() else {
        return Ok((none, false, None));
    };
    let kind = t.kind();
    if s.is_empty() {
        let text_type = matches!(kind, Kind::Visible | Kind::Unicode | Kind::Bytes);
        return Ok((none, text_type, text));
    }
    if kind == Kind::Bytes && matches!(t, DataType::Domain | DataType::Other(_)) {
        return Ok(match number::hex_bytes(s) {
            Some(b) => (b, true, text),
            None => (none, false, text),
        });
    }
    let bytes = value_of(ctx, sec, "DefaultValue", t, s)?;
    Ok((bytes, true, text))
}

/// The variable of `sec` (a VAR, DOMAIN or DEFTYPE object, or a member).
pub fn variable(ctx: &Ctx, sec: &Section, ot: ObjectType) -> Result<ObjectDesc, EdsError> {
    let name = name(ctx, sec)?;
    let code = match plain_max(ctx, sec, "DataType", 0xFFFF)? {
        Some(c) => c as u16,
        None if ot == ObjectType::Domain => 0x000F,
        None => return Err(ctx.err(sec, "DataType", "missing".into())),
    };
    let data_type = DataType::of(code);
    let access_text = sec
        .get("AccessType")
        .ok_or_else(|| ctx.err(sec, "AccessType", "missing".into()))?;
    let access = Access::parse(access_text).ok_or_else(|| {
        ctx.err(
            sec,
            "AccessType",
            format!("`{access_text}` is not ro, wo, rw, rwr, rww or const"),
        )
    })?;
    let pdo_mapping = plain_max(ctx, sec, "PDOMapping", 1)? == Some(1);
    let (default, default_given, default_text) = default_of(ctx, sec, data_type)?;
    let value = match sec.get("ParameterValue") {
        Some(t) if !t.is_empty() => Some(value_of(ctx, sec, "ParameterValue", data_type, t)?),
        _ => None,
    };
    Ok(ObjectDesc {
        name,
        data_type,
        access,
        default,
        pdo_mapping,
        object_type: ot,
        default_given,
        default_text,
        value,
    })
}
