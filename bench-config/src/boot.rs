//! What the boot writes into a device beyond the communication set-up (the per-device `sdo`
//! list: CiA 302's configuration of a device, as ros2_canopen's `sdo:`), and what an EMCY of
//! a device does. Validated here into bytes and actions; the boot and the loop use them.

use serde::{Deserialize, Serialize};

use crate::Action;
use crate::located::{Checker, FieldPath, num};

/// A CANopen data type a bench file can write (CiA 301 Table 44).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SdoType {
    Boolean,
    I8,
    I16,
    I32,
    U8,
    U16,
    U32,
    F32,
    /// VISIBLE_STRING: `value` is a string.
    String,
}

impl SdoType {
    /// The integer range a value of this type takes (none: not an integer type).
    fn range(self) -> Option<(f64, f64)> {
        Some(match self {
            SdoType::Boolean => (0.0, 1.0),
            SdoType::I8 => (i8::MIN as f64, i8::MAX as f64),
            SdoType::I16 => (i16::MIN as f64, i16::MAX as f64),
            SdoType::I32 => (i32::MIN as f64, i32::MAX as f64),
            SdoType::U8 => (0.0, u8::MAX as f64),
            SdoType::U16 => (0.0, u16::MAX as f64),
            SdoType::U32 => (0.0, u32::MAX as f64),
            SdoType::F32 | SdoType::String => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            SdoType::Boolean | SdoType::I8 | SdoType::U8 => 1,
            SdoType::I16 | SdoType::U16 => 2,
            SdoType::I32 | SdoType::U32 | SdoType::F32 => 4,
            SdoType::String => 0,
        }
    }
}

/// One object a bench file writes into a device at boot: `{ index = 0x6200, sub = 0,
/// type = "u16", value = 0 }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSdoWrite {
    /// Object index (write it in hex: `0x6200`).
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub sub: u8,
    /// The object's data type (as the device's EDS gives it).
    #[serde(rename = "type")]
    pub data_type: SdoType,
    /// The value: a number, a boolean, or a string for `string`.
    #[schemars(with = "serde_json::Value")]
    pub value: toml::Value,
}

/// A validated write: the object and its little-endian bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfiguredWrite {
    pub index: u16,
    pub sub: u8,
    pub bytes: Vec<u8>,
}

impl RawSdoWrite {
    /// The bytes to write, or why not (an error on `c` at `path`).
    pub fn validate(&self, path: &FieldPath, c: &mut Checker) -> Option<ConfiguredWrite> {
        let bytes = match (&self.value, self.data_type) {
            (toml::Value::String(s), SdoType::String) => {
                c.rule(path.key("value"), s.len() <= 255, || {
                    format!("{} bytes: at most 255", s.len())
                });
                Some(s.clone().into_bytes())
            }
            (toml::Value::Float(f), SdoType::F32) => f32_bytes(*f, path, c),
            (toml::Value::Integer(i), SdoType::F32) => f32_bytes(*i as f64, path, c),
            (toml::Value::Boolean(b), SdoType::Boolean) => Some(vec![u8::from(*b)]),
            (toml::Value::Integer(i), t) if t.range().is_some() => int_bytes(*i, t, path, c),
            (v, t) => {
                c.rule(path.key("value"), false, || {
                    format!("{v} is not a value of type {t:?}")
                });
                None
            }
        }?;
        Some(ConfiguredWrite {
            index: self.index,
            sub: self.sub,
            bytes,
        })
    }
}

fn f32_bytes(f: f64, path: &FieldPath, c: &mut Checker) -> Option<Vec<u8>> {
    let ok = f.is_finite() && f.abs() <= f32::MAX as f64;
    c.rule(path.key("value"), ok, || {
        format!("{} is not a finite REAL32", num(f))
    });
    ok.then(|| (f as f32).to_le_bytes().to_vec())
}

fn int_bytes(i: i64, t: SdoType, path: &FieldPath, c: &mut Checker) -> Option<Vec<u8>> {
    let (lo, hi) = t.range()?;
    let ok = (i as f64) >= lo && (i as f64) <= hi;
    c.rule(path.key("value"), ok, || {
        format!("{i} is outside {t:?}'s range [{}, {}]", num(lo), num(hi))
    });
    ok.then(|| i.to_le_bytes()[..t.size()].to_vec())
}

/// What an EMCY of a device does. An EMCY whose error register (0x1001) is 0, or whose error
/// code is listed in `warning_codes`, is a warning (the device reports something but no
/// error is pending); error code 0x0000 (error reset) only clears; every other EMCY is an
/// error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct EmcyPolicy {
    /// What an error EMCY does.
    pub error: Action,
    /// What a warning EMCY does.
    pub warning: Action,
    /// Error codes this device sends as warnings (`[0x8240]`).
    pub warning_codes: Vec<u16>,
}

impl Default for EmcyPolicy {
    fn default() -> Self {
        Self {
            error: Action::Estop,
            warning: Action::Indicate,
            warning_codes: Vec::new(),
        }
    }
}

/// How an EMCY is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EmcyClass {
    /// Error code 0x0000: the device's errors are gone.
    Reset,
    Warning,
    Error,
}

impl EmcyPolicy {
    /// The class of an EMCY with `error_code` and `error_register`.
    pub fn classify(&self, error_code: u16, error_register: u8) -> EmcyClass {
        if error_code == 0 {
            EmcyClass::Reset
        } else if error_register == 0 || self.warning_codes.contains(&error_code) {
            EmcyClass::Warning
        } else {
            EmcyClass::Error
        }
    }

    /// What `class` does on this device (a reset does nothing).
    pub fn action(&self, class: EmcyClass) -> Option<Action> {
        match class {
            EmcyClass::Reset => None,
            EmcyClass::Warning => Some(self.warning),
            EmcyClass::Error => Some(self.error),
        }
    }

    pub fn validate(&self, path: &FieldPath, c: &mut Checker) {
        c.rule(
            path.key("warning_codes"),
            self.warning_codes.len() <= 16,
            || "at most 16 codes".into(),
        );
    }
}

/// A device's EMCY policy, fixed-size for the loop (the warning codes cut to 16).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EmcyRule {
    pub error: Action,
    pub warning: Action,
    pub warning_codes: [u16; 16],
    pub warning_count: u8,
}

impl From<&EmcyPolicy> for EmcyRule {
    fn from(p: &EmcyPolicy) -> Self {
        let mut codes = [0u16; 16];
        for (d, s) in codes.iter_mut().zip(&p.warning_codes) {
            *d = *s;
        }
        Self {
            error: p.error,
            warning: p.warning,
            warning_codes: codes,
            warning_count: p.warning_codes.len().min(16) as u8,
        }
    }
}

impl EmcyRule {
    /// The class of an EMCY (as `EmcyPolicy::classify`, without allocating).
    pub fn classify(&self, error_code: u16, error_register: u8) -> EmcyClass {
        let listed = self.warning_codes[..self.warning_count as usize].contains(&error_code);
        if error_code == 0 {
            EmcyClass::Reset
        } else if error_register == 0 || listed {
            EmcyClass::Warning
        } else {
            EmcyClass::Error
        }
    }

    pub fn action(&self, class: EmcyClass) -> Option<Action> {
        match class {
            EmcyClass::Reset => None,
            EmcyClass::Warning => Some(self.warning),
            EmcyClass::Error => Some(self.error),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(t: SdoType, v: toml::Value) -> Result<ConfiguredWrite, String> {
        let mut c = Checker::default();
        let w = RawSdoWrite {
            index: 0x6200,
            sub: 0,
            data_type: t,
            value: v,
        };
        let r = w.validate(&"devices.sdo.force[0]".into(), &mut c);
        match (r, c.ok()) {
            (Some(w), true) => Ok(w),
            _ => Err(format!("{:?}", c.finish(()).unwrap_err())),
        }
    }

    #[test]
    fn writes_become_little_endian_bytes_in_their_types_range() {
        use toml::Value::*;
        assert_eq!(
            write(SdoType::U16, Integer(1000)).unwrap().bytes,
            [0xE8, 0x03]
        );
        assert_eq!(write(SdoType::I8, Integer(-1)).unwrap().bytes, [0xFF]);
        assert_eq!(
            write(SdoType::U32, Integer(0x8000_0180)).unwrap().bytes,
            [0x80, 0x01, 0, 0x80]
        );
        assert_eq!(
            write(SdoType::F32, Float(1.5)).unwrap().bytes,
            1.5f32.to_le_bytes()
        );
        assert_eq!(
            write(SdoType::String, String("ab".into())).unwrap().bytes,
            b"ab"
        );
        let e = write(SdoType::U8, Integer(300)).unwrap_err();
        assert!(e.contains("300 is outside U8's range [0, 255]"), "{e}");
        assert!(write(SdoType::I16, Integer(40000)).is_err());
        assert!(write(SdoType::U16, String("1".into())).is_err());
        assert!(write(SdoType::F32, Float(f64::NAN)).is_err());
    }

    #[test]
    fn an_emcy_without_an_error_bit_is_a_warning() {
        let p = EmcyPolicy {
            warning_codes: vec![0x8240],
            ..Default::default()
        };
        assert_eq!(p.classify(0x0000, 0x00), EmcyClass::Reset);
        assert_eq!(p.classify(0x5000, 0x01), EmcyClass::Error);
        assert_eq!(p.classify(0x4210, 0x00), EmcyClass::Warning);
        assert_eq!(p.classify(0x8240, 0x11), EmcyClass::Warning);
        assert_eq!(p.action(EmcyClass::Error), Some(Action::Estop));
        assert_eq!(p.action(EmcyClass::Warning), Some(Action::Indicate));
        let r = EmcyRule::from(&p);
        for (code, reg) in [(0, 0), (0x5000, 1), (0x4210, 0), (0x8240, 0x11)] {
            assert_eq!(r.classify(code, reg), p.classify(code, reg));
        }
    }
}
