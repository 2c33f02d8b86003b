//! An ARRAY written with `CompactSubObj=N` (CiA 306 §4.5.2.3), its `[xxxxName]` and
//! `[xxxxValue]` sections: see `objects.rs`.

use std::collections::BTreeMap;

use super::fields::{Ctx, value_of, variable};
use super::ini::{Section, Sections};
use super::number;
use super::types::{Access, DataType, EdsError, ObjectDesc, ObjectType};

/// Sub 0: the number of members, UNSIGNED8, read-only.
fn count(n: u8) -> ObjectDesc {
    ObjectDesc {
        name: "NrOfObjects".into(),
        data_type: DataType::Unsigned8,
        access: Access::ReadOnly,
        default: vec![n],
        pdo_mapping: false,
        object_type: ObjectType::Var,
        default_given: true,
        default_text: None,
        value: None,
    }
}

/// The entries `k=text` of a `[xxxxName]`/`[xxxxValue]` section, checked: `NrOfEntries` is
/// their number, every other key is a decimal sub-index 1..=`n`. Empty texts are left out.
fn entries<'a>(
    ctx: &Ctx,
    sec: Option<&'a Section>,
    n: u8,
) -> Result<BTreeMap<u8, &'a str>, EdsError> {
    let mut out = BTreeMap::new();
    let Some(sec) = sec else { return Ok(out) };
    let said = sec
        .get("NrOfEntries")
        .ok_or_else(|| ctx.err(sec, "NrOfEntries", "missing".into()))?;
    let said = number::integer(said, None)
        .ok()
        .filter(|v| !v.uses_node_id)
        .map(|v| v.value)
        .ok_or_else(|| ctx.err(sec, "NrOfEntries", format!("`{said}` is not a number")))?;
    let mut listed = 0;
    for e in sec.entries.values() {
        if e.key.eq_ignore_ascii_case("NrOfEntries") {
            continue;
        }
        let k = e
            .key
            .parse::<u8>()
            .ok()
            .filter(|k| (1..=n).contains(k) && e.key.chars().all(|c| c.is_ascii_digit()))
            .ok_or_else(|| {
                let m = format!("is no sub-index 1..={n} (decimal) of the CompactSubObj array");
                ctx.err(sec, &e.key, m)
            })?;
        listed += 1;
        if !e.value.is_empty() {
            out.insert(k, e.value.as_str());
        }
    }
    if said != listed {
        let m = format!("says {said}, the section lists {listed}");
        return Err(ctx.err(sec, "NrOfEntries", m));
    }
    Ok(out)
}

/// The members of the compact array `sec` (object `index`, `n` members after sub 0).
pub fn members(
    ctx: &Ctx,
    secs: &Sections,
    sec: &Section,
    index: u16,
    n: u8,
) -> Result<Vec<(u8, ObjectDesc)>, EdsError> {
    let template = variable(ctx, sec, ObjectType::Var)?;
    let names_sec = secs.get(&format!("{index:04x}name"));
    let values_sec = secs.get(&format!("{index:04x}value"));
    let names = entries(ctx, names_sec, n)?;
    let values = entries(ctx, values_sec, n)?;
    let mut out = vec![(0, count(n))];
    for k in 1..=n {
        let mut o = template.clone();
        o.name = match names.get(&k) {
            Some(name) => name.to_string(),
            None => format!("{}{k}", template.name),
        };
        if let (Some(text), Some(vsec)) = (values.get(&k), values_sec) {
            o.value = Some(value_of(ctx, vsec, &k.to_string(), o.data_type, text)?);
        }
        out.push((k, o));
    }
    Ok(out)
}
