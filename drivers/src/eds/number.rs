//! Values as CiA 306 writes them, into the bytes the device holds.
//!
//! Integers (CiA 306 §4.4.2): `0x`/`0X` is hex, a leading `0` octal (`010` is 8), anything
//! else decimal; a sign is allowed. A value may be an expression of such numbers and
//! `$NODEID` (any case, anywhere) joined by `+` and `-`, with spaces: `$NODEID+0x180`,
//! `0x180+$NODEID`, `$NodeID + 0x80`, `0x600-$NODEID`.
//!
//! The result must fit the object's type, else the file is refused (it is not cut):
//! * unsigned types: 0 ..= 2^n-1; `-1` for an UNSIGNED8 is out of range, as are `300`
//!   and, for an UNSIGNED32, `0x100000194`. CiA 306 gives an object's value, and an
//!   unsigned type has no negative values. (python-canopen 2.4.1 keeps any Python int as the
//!   default, eds.py L236-241, and fails only when it encodes it for an SDO write:
//!   `ValueError: Value does not fit in specified type`.)
//! * signed types: -2^(n-1) ..= 2^(n-1)-1, and a value written as one unsigned hex number
//!   is the type's bit pattern, two's complement: INTEGER16 `0xFFFF` is -1, INTEGER32
//!   `0x80000001` is -2147483647 (the writers of vendor files mean the bits; python-canopen
//!   does this only for LowLimit/HighLimit, L218-225, and reads `0xFFFF` as 65535).
//! * BOOLEAN: 0 or 1. TIME_OF_DAY, TIME_DIFFERENCE: their 48 bits as an unsigned number.
//!
//! REAL32/REAL64 are decimal numbers (`1`, `-0.5`, `1.6e3`), finite. VISIBLE_STRING is the
//! text itself (UTF-8); UNICODE_STRING the text as UTF-16LE. OCTET_STRING and DOMAIN are hex
//! digits, two per byte, spaces between bytes allowed (`C83DBB`, `01 AB`).

use super::types::{DataType, Kind};

/// A number's literal: `0x1F`, `017`, `42` (no sign).
fn literal(s: &str) -> Option<(i128, bool)> {
    let digits_ok = |d: &str, radix| !d.is_empty() && d.chars().all(|c| c.is_digit(radix));
    if let Some(h) = s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        return digits_ok(h, 16)
            .then(|| i128::from_str_radix(h, 16).ok())
            .flatten()
            .map(|v| (v, true));
    }
    if s.len() > 1 && s.starts_with('0') {
        return digits_ok(&s[1..], 8)
            .then(|| i128::from_str_radix(&s[1..], 8).ok())
            .flatten()
            .map(|v| (v, false));
    }
    digits_ok(s, 10)
        .then(|| s.parse::<i128>().ok())
        .flatten()
        .map(|v| (v, false))
}

/// An integer expression's value, and whether it is one unsigned hex literal (a bit
/// pattern for a signed type).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Int {
    pub value: i128,
    pub hex_pattern: bool,
    pub uses_node_id: bool,
}

/// Why an integer cannot be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum IntError {
    /// Not a number or an expression of numbers and `$NODEID`.
    Syntax,
    /// `$NODEID` with no node ID to put in.
    NoNodeId,
}

/// Evaluates `s`: terms (numbers, `$NODEID`) joined by `+`/`-`, an optional leading sign.
pub fn integer(s: &str, node: Option<u8>) -> Result<Int, IntError> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    let mut rest = s.as_str();
    let (mut value, mut terms, mut hex, mut uses_node_id) = (0i128, 0, false, false);
    let mut sign = 1;
    if let Some(r) = rest.strip_prefix('-') {
        (sign, rest) = (-1, r);
    } else if let Some(r) = rest.strip_prefix('+') {
        rest = r;
    }
    loop {
        let end = rest.find(['+', '-']).unwrap_or(rest.len());
        let term = &rest[..end];
        let v = if term.eq_ignore_ascii_case("$NODEID") {
            uses_node_id = true;
            i128::from(node.ok_or(IntError::NoNodeId)?)
        } else {
            let (v, h) = literal(term).ok_or(IntError::Syntax)?;
            hex = h && sign == 1;
            v
        };
        value = value.checked_add(sign * v).ok_or(IntError::Syntax)?;
        terms += 1;
        if end == rest.len() {
            break;
        }
        sign = if rest[end..].starts_with('-') { -1 } else { 1 };
        rest = &rest[end + 1..];
    }
    Ok(Int {
        value,
        hex_pattern: hex && terms == 1,
        uses_node_id,
    })
}

/// `v` as the `bits`-bit integer type, little-endian in `bits/8` bytes (rounded up), or
/// why it does not fit.
fn fit(v: Int, signed: bool, bits: u32, t: DataType) -> Result<Vec<u8>, String> {
    let max_u = (1i128 << bits) - 1;
    let (lo, hi) = if signed {
        (-(1i128 << (bits - 1)), (1i128 << (bits - 1)) - 1)
    } else {
        (0, max_u)
    };
    let ok = (lo..=hi).contains(&v.value) || (signed && v.hex_pattern && v.value <= max_u);
    if !ok {
        let range = if signed {
            format!("{lo}..={hi}, or 0x0..=0x{max_u:X} as its bits")
        } else {
            format!("0..={hi}")
        };
        return Err(format!(
            "{} is out of {}'s range {range}",
            v.value,
            t.name()
        ));
    }
    let n = bits.div_ceil(8) as usize;
    Ok(((v.value & max_u) as u64).to_le_bytes()[..n].to_vec())
}

/// A decimal REAL.
fn real(s: &str) -> Option<f64> {
    let ok = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_digit() || matches!(c, '+' | '-' | '.' | 'e' | 'E'));
    let v: f64 = s.parse().ok().filter(|_| ok)?;
    v.is_finite().then_some(v)
}

/// Hex digits, two per byte, spaces between bytes allowed.
pub fn hex_bytes(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::new();
    for group in s.split_whitespace() {
        if group.len() % 2 != 0 || !group.chars().all(|c| c.is_ascii_hexdigit()) {
            return None;
        }
        for i in (0..group.len()).step_by(2) {
            out.push(u8::from_str_radix(&group[i..i + 2], 16).ok()?);
        }
    }
    Some(out)
}

/// Why a value cannot be stored.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ValueError {
    /// Not written as the type is (the message says how it should be).
    Syntax(String),
    /// Out of the type's range.
    Range(String),
    NoNodeId,
}

impl std::fmt::Display for ValueError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ValueError::Syntax(m) | ValueError::Range(m) => f.write_str(m),
            ValueError::NoNodeId => f.write_str("$NODEID needs a node ID"),
        }
    }
}

/// The bytes `text` stands for as type `t` (a text that is not empty).
pub fn encode(t: DataType, text: &str, node: Option<u8>) -> Result<Vec<u8>, ValueError> {
    let text = text.trim();
    match t.kind() {
        Kind::Int { signed, bits } => {
            let v = integer(text, node).map_err(|e| match e {
                IntError::NoNodeId => ValueError::NoNodeId,
                IntError::Syntax => ValueError::Syntax(format!(
                    "`{text}` is no integer (0x hex, 0 octal, decimal, +/- $NODEID)"
                )),
            })?;
            fit(v, signed, bits, t).map_err(ValueError::Range)
        }
        Kind::Real32 | Kind::Real64 => {
            let v = real(text).ok_or_else(|| {
                ValueError::Syntax(format!("`{text}` is no decimal {} number", t.name()))
            })?;
            Ok(if t.kind() == Kind::Real32 {
                (v as f32).to_le_bytes().to_vec()
            } else {
                v.to_le_bytes().to_vec()
            })
        }
        Kind::Visible => Ok(text.as_bytes().to_vec()),
        Kind::Unicode => Ok(text.encode_utf16().flat_map(u16::to_le_bytes).collect()),
        Kind::Bytes => hex_bytes(text).ok_or_else(|| {
            ValueError::Syntax(format!(
                "`{text}` is no {} in hex digits, two per byte",
                t.name()
            ))
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn int(s: &str, node: Option<u8>) -> i128 {
        integer(s, node).unwrap().value
    }

    #[test]
    fn bases_signs_and_node_id_expressions() {
        assert_eq!(int("0x1F", None), 31);
        assert_eq!(int("0X1f", None), 31);
        assert_eq!(int("010", None), 8, "a leading 0 is octal");
        assert_eq!(int("0", None), 0);
        assert_eq!(int("00", None), 0);
        assert_eq!(int("42", None), 42);
        assert_eq!(int("-5", None), -5);
        assert_eq!(int("+5", None), 5);
        assert_eq!(int("-0x10", None), -16);
        assert_eq!(int("$NODEID+0x180", Some(5)), 0x185);
        assert_eq!(int("0x180+$NODEID", Some(5)), 0x185);
        assert_eq!(int("$NodeID + 0x80", Some(5)), 0x85);
        assert_eq!(int("1280+$nodeid", Some(5)), 1285);
        assert_eq!(int("0x600-$NODEID", Some(5)), 0x5FB);
        assert_eq!(int("$NODEID", Some(5)), 5);
        assert_eq!(int("$NODEID+0x40000180", Some(2)), 0x4000_0182);
        for bad in [
            "08", "0x", "1_000", "0b101", "0o17", "1.5", "", "+", "5+", "$NODE", "0x1G",
        ] {
            assert_eq!(integer(bad, Some(1)), Err(IntError::Syntax), "{bad}");
        }
        assert_eq!(integer("$NODEID+1", None), Err(IntError::NoNodeId));
        assert!(integer("0x10", None).unwrap().hex_pattern);
        assert!(!integer("-0x10", None).unwrap().hex_pattern);
        assert!(!integer("0x10+$NODEID", Some(1)).unwrap().hex_pattern);
        assert!(integer("0x10+$NODEID", Some(1)).unwrap().uses_node_id);
    }

    #[test]
    fn integers_fit_their_type_or_are_refused() {
        let e = |t, s: &str| encode(t, s, Some(5));
        assert_eq!(e(DataType::Unsigned8, "255"), Ok(vec![255]));
        assert_eq!(
            e(DataType::Unsigned8, "300"),
            Err(ValueError::Range(
                "300 is out of UNSIGNED8's range 0..=255".into()
            ))
        );
        assert_eq!(
            e(DataType::Unsigned32, "0x100000194"),
            Err(ValueError::Range(
                "4294967700 is out of UNSIGNED32's range 0..=4294967295".into()
            ))
        );
        assert!(matches!(
            e(DataType::Unsigned16, "-1"),
            Err(ValueError::Range(_))
        ));
        assert_eq!(e(DataType::Integer16, "0xFFFF"), Ok(vec![0xFF, 0xFF]));
        assert_eq!(
            e(DataType::Integer32, "0x80000001"),
            Ok((-2147483647i32).to_le_bytes().to_vec())
        );
        assert_eq!(e(DataType::Integer8, "-128"), Ok(vec![0x80]));
        assert!(matches!(
            e(DataType::Integer8, "128"),
            Err(ValueError::Range(_))
        ));
        assert!(matches!(
            e(DataType::Integer8, "0x100"),
            Err(ValueError::Range(_))
        ));
        assert!(matches!(
            e(DataType::Integer16, "65535"),
            Err(ValueError::Range(_))
        ));
        assert_eq!(e(DataType::Integer24, "-1"), Ok(vec![0xFF; 3]));
        assert_eq!(
            e(DataType::Unsigned56, "0x01020304050607"),
            Ok(vec![7, 6, 5, 4, 3, 2, 1])
        );
        assert_eq!(
            e(DataType::Unsigned64, "0xFFFFFFFFFFFFFFFF"),
            Ok(vec![0xFF; 8])
        );
        assert_eq!(
            e(DataType::Integer64, "-64"),
            Ok((-64i64).to_le_bytes().to_vec())
        );
        assert_eq!(e(DataType::Boolean, "1"), Ok(vec![1]));
        assert!(matches!(
            e(DataType::Boolean, "2"),
            Err(ValueError::Range(_))
        ));
        assert_eq!(
            e(DataType::TimeOfDay, "0x10"),
            Ok(vec![0x10, 0, 0, 0, 0, 0])
        );
        assert_eq!(
            e(DataType::Unsigned32, "$NODEID+0x180"),
            Ok(0x185u32.to_le_bytes().to_vec())
        );
        assert_eq!(
            encode(DataType::Unsigned32, "$NODEID", None),
            Err(ValueError::NoNodeId)
        );
    }

    #[test]
    fn reals_strings_and_bytes() {
        let e = |t, s: &str| encode(t, s, None);
        assert_eq!(
            e(DataType::Real32, "1.6"),
            Ok(1.6f32.to_le_bytes().to_vec())
        );
        assert_eq!(
            e(DataType::Real64, "-2e3"),
            Ok((-2000f64).to_le_bytes().to_vec())
        );
        for bad in ["0x3F800000", "NaN", "inf", "1,5"] {
            assert!(
                matches!(e(DataType::Real32, bad), Err(ValueError::Syntax(_))),
                "{bad}"
            );
        }
        assert_eq!(
            e(DataType::VisibleString, "a € b"),
            Ok("a € b".as_bytes().to_vec())
        );
        assert_eq!(
            e(DataType::UnicodeString, "a✓"),
            Ok(vec![0x61, 0, 0x13, 0x27])
        );
        assert_eq!(
            e(DataType::OctetString, "C83DBB"),
            Ok(vec![0xC8, 0x3D, 0xBB])
        );
        assert_eq!(e(DataType::Domain, "01 ab"), Ok(vec![1, 0xAB]));
        assert!(matches!(
            e(DataType::Domain, "@ABCD"),
            Err(ValueError::Syntax(_))
        ));
        assert!(matches!(
            e(DataType::OctetString, "ABC"),
            Err(ValueError::Syntax(_))
        ));
        assert_eq!(e(DataType::Other(0x40), "00ff"), Ok(vec![0, 0xFF]));
    }
}
