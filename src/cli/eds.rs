//! `eds`: an EDS or DCF file's object dictionary as hivc-bench reads it (index, sub-index,
//! name, object type, data type, access, PDO-mappable, default and the DCF value), as a
//! table or as JSON (for comparing with other tools). A file that cannot be used is bad
//! input: the error names the file, section, key and why.

use std::path::Path;

use drivers::eds::{Container, DataType, DeviceDescription, ObjectDesc, Value};
use serde::Serialize;

use super::error::CliError;
use crate::output::terminal::say;

/// One row: an ARRAY/RECORD/DEFSTRUCT object (`subindex` none) or a variable.
#[derive(Serialize)]
struct Row {
    index: u16,
    subindex: Option<u8>,
    name: String,
    object_type: &'static str,
    parent_object_type: Option<&'static str>,
    data_type: Option<u16>,
    access: Option<&'static str>,
    pdo_mappable: Option<bool>,
    default: Option<Shown>,
    value: Option<Shown>,
    default_raw: Option<String>,
    compact_sub_obj: Option<u8>,
}

/// A value in JSON: integers as numbers, REAL32 as the shortest text of the f32, strings
/// as strings, bytes (OCTET_STRING, DOMAIN, unknown types) as lower-case hex.
#[derive(Serialize)]
#[serde(untagged)]
enum Shown {
    Unsigned(u64),
    Signed(i64),
    Real32(f32),
    Real64(f64),
    Text(String),
}

fn shown(t: DataType, bytes: &[u8]) -> Shown {
    match t.decode(bytes) {
        Value::Unsigned(v) => Shown::Unsigned(v),
        Value::Signed(v) => Shown::Signed(v),
        Value::Real32(v) => Shown::Real32(v),
        Value::Real64(v) => Shown::Real64(v),
        Value::Text(s) => Shown::Text(s),
        Value::Bytes(b) => Shown::Text(b.iter().map(|x| format!("{x:02x}")).collect()),
    }
}

/// The whole file as JSON.
#[derive(Serialize)]
struct Dump {
    file: String,
    product_name: String,
    vendor_id: u32,
    product_code: u32,
    revision: u32,
    node_id: Option<u8>,
    node_id_from_file: Option<u8>,
    baudrate_kbit: Option<u32>,
    dummy_usage: Vec<u16>,
    entries: Vec<Row>,
}

fn header_row(index: u16, c: &Container) -> Row {
    Row {
        index,
        subindex: None,
        name: c.name.clone(),
        object_type: c.object_type.name(),
        parent_object_type: None,
        data_type: None,
        access: None,
        pdo_mappable: None,
        default: None,
        value: None,
        default_raw: None,
        compact_sub_obj: c.compact,
    }
}

fn variable_row(d: &DeviceDescription, (index, sub): (u16, u8), o: &ObjectDesc) -> Row {
    let parent = d.containers.get(&index);
    Row {
        index,
        subindex: Some(sub),
        name: o.name.clone(),
        object_type: o.object_type.name(),
        parent_object_type: parent.map(|c| c.object_type.name()),
        data_type: Some(o.data_type.code()),
        access: Some(o.access.as_str()),
        pdo_mappable: Some(o.pdo_mapping),
        default: o.default_given.then(|| shown(o.data_type, &o.default)),
        value: o.value.as_deref().map(|v| shown(o.data_type, v)),
        default_raw: o.default_text.clone(),
        compact_sub_obj: None,
    }
}

/// Every object in index order, a container before its members.
fn rows(d: &DeviceDescription) -> Vec<Row> {
    let mut out: Vec<Row> = d
        .containers
        .iter()
        .map(|(i, c)| header_row(*i, c))
        .collect();
    out.extend(d.objects.iter().map(|(k, o)| variable_row(d, *k, o)));
    out.sort_by_key(|r| (r.index, r.subindex.map_or(-1, i32::from)));
    out
}

/// A value for the table: unsigned values of 32 bits and more (COB-IDs, mappings, device
/// types) in hex.
fn text_of(v: &Option<Shown>, t: Option<DataType>) -> String {
    let wide = t.and_then(DataType::size).is_some_and(|n| n >= 4);
    match v {
        None => String::new(),
        Some(Shown::Unsigned(x)) if wide => format!("0x{x:X}"),
        Some(Shown::Unsigned(x)) => x.to_string(),
        Some(Shown::Signed(x)) => x.to_string(),
        Some(Shown::Real32(x)) => x.to_string(),
        Some(Shown::Real64(x)) => x.to_string(),
        Some(Shown::Text(s)) => format!("{s:?}"),
    }
}

/// The table's cells of one row.
fn cells(r: &Row) -> [String; 8] {
    let at = r.subindex.map_or(format!("{:04X}", r.index), |k| {
        format!("{:04X}:{k:02X}", r.index)
    });
    let t = r.data_type.map(DataType::of);
    let pdo = r.pdo_mappable.map_or("", |p| if p { "yes" } else { "-" });
    [
        at,
        r.object_type.to_string(),
        t.map_or(String::new(), DataType::name),
        r.access.unwrap_or("").to_string(),
        pdo.to_string(),
        text_of(&r.default, t),
        text_of(&r.value, t),
        r.name.clone(),
    ]
}

fn table(d: &DeviceDescription, file: &Path, rows: &[Row]) -> String {
    let node = d.node_id.map_or("none".into(), |n| n.to_string());
    let mut s = format!(
        "{}: {} (vendor 0x{:08X}, product 0x{:08X}, revision 0x{:08X}); node ID {node}; {} variables, {} to configure\n",
        file.display(),
        d.product_name,
        d.vendor_id,
        d.product_code,
        d.revision,
        d.objects.len(),
        d.configured_values().len(),
    );
    let head = [
        "index",
        "object",
        "data type",
        "access",
        "PDO",
        "default",
        "value",
        "name",
    ]
    .map(String::from);
    let all: Vec<[String; 8]> = std::iter::once(head)
        .chain(rows.iter().map(cells))
        .collect();
    let mut width = [0usize; 8];
    for r in &all {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count()).min(40);
        }
    }
    for r in &all {
        let line: Vec<String> = r
            .iter()
            .zip(width)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        s += line.join(" ").trim_end();
        s += "\n";
    }
    s
}

/// Prints what `file` holds for the device at `node` (else the file's NodeID).
pub fn eds(file: &Path, node: Option<u8>, json: bool) -> Result<(), CliError> {
    let d = crate::buses::devices::load_eds(file, node).map_err(CliError::input)?;
    let rows = rows(&d);
    let text = if json {
        let dump = Dump {
            file: file.display().to_string(),
            product_name: d.product_name.clone(),
            vendor_id: d.vendor_id,
            product_code: d.product_code,
            revision: d.revision,
            node_id: d.node_id,
            node_id_from_file: d.node_id_from_file,
            baudrate_kbit: d.baudrate_kbit,
            dummy_usage: d.dummy_usage.clone(),
            entries: rows,
        };
        serde_json::to_string_pretty(&dump).map_err(CliError::input)? + "\n"
    } else {
        table(&d, file, &rows)
    };
    say(&text);
    Ok(())
}
