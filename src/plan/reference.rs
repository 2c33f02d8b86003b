//! The configuration reference, made from the code: every field of a profile, bench.toml and
//! plant.toml with its type, unit, default, range and meaning. The fields and their meaning
//! come from the serde types and their doc comments (schemars); the defaults from the shipped
//! files (what a bench without its own file gets) or the serde default; the ranges from the
//! validation itself (every `Checker::range`/`positive`/`int` the shipped files pass through).
//! `hivc-bench schema` prints it; docs/reference.md is its output, and a test fails when a
//! field has no doc comment or the page differs from what the code makes.

use std::collections::BTreeMap;

use serde_json::Value;

/// One documented field.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Dotted, `[]` for an array element (`runs[].disturbance.amplitude_mm`).
    pub path: String,
    pub kind: String,
    pub unit: String,
    pub default: String,
    pub range: String,
    pub meaning: String,
}

/// Units by field-name suffix, longest first.
const UNITS: [(&str, &str); 30] = [
    ("_m3_s_pa", "m³/(s·Pa)"),
    ("_v_per_m_s", "V/(m/s)"),
    ("_n_s_m", "N·s/m"),
    ("_v_per_n", "V/N"),
    ("_v_per_m", "V/m"),
    ("_m_per_v", "m/V"),
    ("_n_per_mm", "N/mm"),
    ("_rad_s", "rad/s"),
    ("_per_s", "1/s"),
    ("_n_s", "N/s"),
    ("_n_m", "N/m"),
    ("_m_s", "m/s"),
    ("_bps", "bit/s"),
    ("_pct", "%"),
    ("_kg", "kg"),
    ("_m2", "m²"),
    ("_m3", "m³"),
    ("_mm", "mm"),
    ("_ms", "ms"),
    ("_us", "µs"),
    ("_hz", "Hz"),
    ("_pa", "Pa"),
    ("_n", "N"),
    ("_m", "m"),
    ("_s", "s"),
    ("_v", "V"),
    ("_w", "W"),
    ("_a", "A"),
    ("_bytes", "B"),
    ("_db", "dB"),
];

/// A field's unit from its name (`force_abs_n` → N); empty when the name carries none.
pub fn unit(name: &str) -> &'static str {
    UNITS
        .iter()
        .find(|(s, _)| name.ends_with(s))
        .map_or("", |(_, u)| *u)
}

/// Follows a `$ref` into `$defs`.
fn resolve<'a>(root: &'a Value, s: &'a Value) -> &'a Value {
    match s["$ref"].as_str().and_then(|r| r.strip_prefix("#/$defs/")) {
        Some(name) => &root["$defs"][name],
        None => s,
    }
}

/// A schema's type in words.
fn kind(root: &Value, s: &Value) -> String {
    let s = resolve(root, s);
    if let Some(v) = s["enum"].as_array() {
        return v
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" | ");
    }
    if let Some(c) = s.get("const") {
        return c.to_string();
    }
    for key in ["oneOf", "anyOf"] {
        if let Some(v) = s[key].as_array() {
            let parts: Vec<String> = v.iter().map(|x| kind(root, x)).collect();
            return parts.join(" | ");
        }
    }
    match &s["type"] {
        Value::String(t) if t == "array" => format!("list of {}", kind(root, &s["items"])),
        Value::String(t)
            if t == "object" && s.get("additionalProperties").is_some_and(Value::is_object) =>
        {
            format!("table of {}", kind(root, &s["additionalProperties"]))
        }
        Value::String(t) => match t.as_str() {
            "number" => "number".into(),
            "integer" => "integer".into(),
            other => other.into(),
        },
        Value::Array(v) => v
            .iter()
            .filter_map(Value::as_str)
            .filter(|t| *t != "null")
            .collect::<Vec<_>>()
            .join(" | "),
        _ => "table".into(),
    }
}

/// The table inside an `anyOf [T, null]`, if `T` is a table.
fn optional_table<'a>(root: &'a Value, s: &'a Value) -> Option<&'a Value> {
    let v = s["anyOf"].as_array()?;
    let mut some = v.iter().filter(|x| x["type"] != "null");
    let t = some.next()?;
    (some.next().is_none() && v.len() == 2 && resolve(root, t)["properties"].is_object())
        .then_some(t)
}

/// Every leaf field under `s` at `path`, into `out` (a table's fields are walked; a tagged
/// enum's variants each add their own fields, named by their tag).
fn walk(root: &Value, s: &Value, path: &str, doc: &str, out: &mut Vec<Field>) {
    let s = resolve(root, s);
    // the field's own doc comment first, else its type's
    let own = Some(doc).filter(|d| !d.trim().is_empty());
    let meaning = own
        .or(s["description"].as_str())
        .unwrap_or("")
        .trim()
        .replace('\n', " ");
    // an optional table (`Option<T>`): its fields, under the option's own meaning
    if let Some(inner) = optional_table(root, s) {
        return walk(root, inner, path, &meaning, out);
    }
    if let Some(props) = s["properties"].as_object() {
        for (k, v) in props {
            let p = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            let inner = v["description"].as_str().unwrap_or("");
            walk(root, v, &p, inner, out);
        }
        return;
    }
    if let Some(variants) = s["oneOf"]
        .as_array()
        .filter(|v| v.iter().all(|x| resolve(root, x)["properties"].is_object()))
    {
        for v in variants {
            let tag = resolve(root, v)["properties"]["type"]["const"]
                .as_str()
                .unwrap_or("?");
            let p = format!("{path}{{type = \"{tag}\"}}");
            walk(root, v, &p, "", out);
        }
        return;
    }
    if s["type"] == "array" && resolve(root, &s["items"])["properties"].is_object() {
        walk(root, &s["items"], &format!("{path}[]"), &meaning, out);
        return;
    }
    let default = s
        .get("default")
        .filter(|d| !d.is_null())
        .map_or(String::new(), Value::to_string);
    let mut names = path.rsplit(['.', '}']);
    let name = names.next().unwrap_or(path);
    // a limit's `max`/`min` has the unit of its detector's name
    let unit_of = match name {
        "max" | "min" => names.next().unwrap_or(name),
        _ => name,
    };
    let meaning = match s.get("const") {
        Some(c) if name == "type" && meaning.is_empty() => {
            format!("selects this kind: `type = {c}`")
        }
        _ => meaning,
    };
    out.push(Field {
        path: path.into(),
        kind: kind(root, s),
        unit: unit(unit_of).into(),
        default,
        range: String::new(),
        meaning,
    });
}

/// The fields of `schema`, with defaults from `shipped` (a shipped file as JSON) where given
/// and ranges from `ranges` (dotted path → range text).
pub fn fields(
    schema: &Value,
    shipped: Option<&Value>,
    ranges: &BTreeMap<String, String>,
) -> Vec<Field> {
    let mut out = Vec::new();
    walk(schema, schema, "", "", &mut out);
    for f in &mut out {
        if let Some(v) = shipped.and_then(|s| lookup(s, &f.path)) {
            f.default = v.to_string();
        }
        let plain = strip_variants(&f.path);
        let tested = plain
            .strip_prefix("disturbance.")
            .map(|r| format!("tested.{r}"));
        if let Some(r) = [Some(f.path.clone()), Some(plain), tested]
            .into_iter()
            .flatten()
            .find_map(|p| ranges.get(&p))
        {
            f.range = r.clone();
        }
    }
    out
}

/// A path without its `{type = "…"}` variant marks (the validation does not name them).
fn strip_variants(p: &str) -> String {
    let mut out = String::new();
    let mut depth = 0;
    for ch in p.chars() {
        match ch {
            '{' => depth += 1,
            '}' => depth -= 1,
            c if depth == 0 => out.push(c),
            _ => {}
        }
    }
    out
}

/// `a.b.c` in a JSON document (no arrays or variants).
fn lookup<'a>(v: &'a Value, path: &str) -> Option<&'a Value> {
    if path.contains("[]") || strip_variants(path) != path {
        return None;
    }
    path.split('.')
        .try_fold(v, |v, k| v.get(k))
        .filter(|v| !v.is_object())
}

/// The ranges a validation checked, by dotted path with array indices as `[]`.
pub fn ranges(checked: &[(bench_config::located::FieldPath, String)]) -> BTreeMap<String, String> {
    use bench_config::located::Seg;
    checked
        .iter()
        .map(|(p, r)| {
            let mut s = String::new();
            for seg in &p.0 {
                match seg {
                    Seg::Key(k) if s.is_empty() => s += k,
                    Seg::Key(k) => {
                        s += ".";
                        s += k;
                    }
                    Seg::Index(_) => s += "[]",
                }
            }
            (s, r.clone())
        })
        .collect()
}

/// The fields without a meaning (a doc comment missing on the type).
pub fn undocumented(f: &[Field]) -> Vec<&str> {
    f.iter()
        .filter(|f| f.meaning.is_empty())
        .map(|f| f.path.as_str())
        .collect()
}

/// One document's fields as a Markdown table.
pub fn markdown(title: &str, intro: &str, f: &[Field]) -> String {
    let cell = |s: &str| s.replace('|', "\\|");
    let mut out = format!(
        "## {title}\n\n{intro}\n\n| field | type | unit | default | range | meaning |\n|---|---|---|---|---|---|\n"
    );
    for x in f {
        out += &format!(
            "| `{}` | {} | {} | {} | {} | {} |\n",
            x.path,
            cell(&x.kind),
            x.unit,
            cell(&x.default),
            cell(&x.range),
            cell(&x.meaning)
        );
    }
    out + "\n"
}

/// A profile that uses every kind of run, disturbance, set-point, fault and limit, so that
/// validating it records every range a profile's fields are checked against.
pub const REFERENCE_PROFILE: &str = include_str!("../../docs/reference-profile.toml");

/// The three documents: profile, bench.toml and plant.toml, as (title, intro, fields).
pub fn documents() -> Vec<(&'static str, &'static str, Vec<Field>)> {
    use bench_config::RawBench;
    use bench_config::located::record_checks;
    let json = |v: schemars::Schema| serde_json::to_value(v).unwrap_or_default();
    let shipped_bench = serde_json::to_value(RawBench::shipped()).unwrap_or_default();
    let (cfg, bench_checked) = record_checks(|| RawBench::shipped().validate());
    let bench = fields(
        &json(schemars::schema_for!(RawBench)),
        Some(&shipped_bench),
        &ranges(&bench_checked),
    );
    let shipped_plant: Value = toml::from_str::<toml::Value>(vcan_sim::params::DEFAULT_PLANT_TOML)
        .ok()
        .and_then(|v| serde_json::to_value(v).ok())
        .unwrap_or_default();
    let (_, plant_checked) = record_checks(|| vcan_sim::PlantParams::default().validate());
    let plant = fields(
        &json(vcan_sim::params::plant_schema()),
        Some(&shipped_plant),
        &ranges(&plant_checked),
    );
    let profile_checked = match &cfg {
        Ok(cfg) => {
            let p = std::path::Path::new("reference.toml");
            record_checks(|| crate::plan::profile::parse(REFERENCE_PROFILE, p, cfg)).1
        }
        Err(_) => Vec::new(),
    };
    let profile = fields(
        &json(crate::plan::profile::schema()),
        None,
        &ranges(&profile_checked),
    );
    vec![
        ("Profile", PROFILE_INTRO, profile),
        ("bench.toml", BENCH_INTRO, bench),
        ("plant.toml", PLANT_INTRO, plant),
    ]
}

/// The reference page (docs/reference.md is this text).
pub fn reference() -> String {
    let mut out = String::from(HEAD);
    for (title, intro, f) in documents() {
        out += &markdown(title, intro, &f);
    }
    out
}

const HEAD: &str = "# Configuration reference\n\nMade by `hivc-bench schema` from the code: fields and meanings from the serde types and their doc comments, units from the field names, defaults from the shipped files (bench.toml, plant.toml) or the serde defaults (profile), ranges from the validation the shipped files and a reference profile pass through (a rule that is not a plain range, such as `p_0 < p_s`, is in the meaning or in the README). A test fails when a field has no meaning or this page differs from what the code makes: regenerate it with `cargo run --release -- schema > docs/reference.md`.\n\n";

const PROFILE_INTRO: &str = "A campaign: `[[runs]]` one by one, `[[matrix]]` expanded to every combination, `[[paper]]` the published values to print beside the results, `[limits]` narrowing the bench's. `disturbance{type = \"…\"}` rows are the fields of each disturbance kind. A fault is this table or the `vcan-sim --fault` text `kind[:device]@at_s[+duration_s][*value]`.";

const BENCH_INTRO: &str = "The bench: buses and nodes, the loop, timeouts, controller gains, the compensators, the sequence, limits, caps, devices, PDO layout and tare. Defaults are the shipped bench-profiles/bench.toml, built into the binary.";

const PLANT_INTRO: &str = "The emulated plant (vcan-sim and the in-process bench): per side valve, cylinder and friction (`disturbance` defaults to a copy of `tested`), fluid, coupling, sensors, integrator. Defaults are the shipped bench-profiles/plant.toml; sources [P]/[A]/[C] in docs/model.md.";

#[cfg(test)]
mod tests {
    use super::*;

    /// Every field of the three documents has a meaning, and every key of the shipped
    /// bench.toml and plant.toml is a documented field (the reference misses nothing).
    #[test]
    fn every_field_is_documented_and_every_shipped_key_is_in_the_reference() {
        let docs = documents();
        for (title, _, f) in &docs {
            assert!(f.len() > 20, "{title}: {} fields", f.len());
            let missing = undocumented(f);
            assert!(
                missing.is_empty(),
                "{title}: fields without a doc comment: {missing:?}"
            );
        }
        for (i, text) in [
            (1, bench_config::DEFAULT_BENCH_TOML),
            (2, vcan_sim::params::DEFAULT_PLANT_TOML),
        ] {
            let v: toml::Table = toml::from_str(text).unwrap();
            let mut keys = Vec::new();
            leaf_keys(&v, "", &mut keys);
            let known: Vec<&str> = docs[i].2.iter().map(|f| f.path.as_str()).collect();
            for k in keys {
                // a bench's `[limits]` entries are tables of max/min/action
                let as_limit = format!("{k}.max");
                assert!(
                    known.contains(&k.as_str()) || known.contains(&as_limit.as_str()),
                    "{}: `{k}` is not in the reference",
                    docs[i].0
                );
            }
        }
    }

    fn leaf_keys(t: &toml::Table, at: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let p = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}.{k}")
            };
            match v {
                toml::Value::Table(inner) if !p.starts_with("limits.") => leaf_keys(inner, &p, out),
                _ => out.push(p),
            }
        }
    }

    #[test]
    fn units_come_from_the_name_suffix() {
        assert_eq!(unit("force_abs_n"), "N");
        assert_eq!(unit("c_ip_m3_s_pa"), "m³/(s·Pa)");
        assert_eq!(unit("kp_v_per_m"), "V/m");
        assert_eq!(unit("b_n_s_m"), "N·s/m");
        assert_eq!(unit("rate_hz"), "Hz");
        assert_eq!(unit("kp"), "");
    }
}
