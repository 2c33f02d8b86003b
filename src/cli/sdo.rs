//! `sdo read|write NODE INDEX SUB` and `nmt COMMAND [NODE]`: a quick look at, or a change to,
//! one device outside a campaign, with the boot's SDO client, its timeouts and its error
//! texts (`drivers::sdo`). A node is a configured device's name or a number (1..=127); an
//! object's type comes from the device's EDS where it has the object, else from `--type`.

use drivers::eds::{DataType, DeviceDescription};
use drivers::nodes::Device;
use drivers::sdo::{SdoClient, transfer};

use super::args::{NmtWord, RigArgs};
use super::error::CliError;
use crate::output::terminal::say;
use crate::plan::inputs::Source;

/// A node as given: a configured device (its node ID, bus and EDS) or a bare number.
struct Node {
    id: u8,
    bus: usize,
    device: Option<Device>,
}

fn number(s: &str, what: &str, max: u64) -> Result<u64, CliError> {
    let t = s.trim();
    let v = match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(h) => u64::from_str_radix(h, 16),
        None => t.parse(),
    };
    v.ok()
        .filter(|v| *v <= max)
        .ok_or_else(|| CliError::Input(format!("{what} `{s}`: need 0..={max} (decimal or 0x hex)")))
}

fn node(cfg: &bench_config::BenchConfig, s: &str, buses: usize) -> Result<Node, CliError> {
    let map = cfg.bus().map.fit(buses);
    if let Some(d) = Device::ALL.into_iter().find(|d| d.name() == s) {
        return Ok(Node {
            id: cfg.nodes().of(d),
            bus: map.of(d),
            device: Some(d),
        });
    }
    let id = number(s, "node", 127).map_err(|_| {
        let names: Vec<&str> = Device::ALL.iter().map(|d| d.name()).collect();
        CliError::Input(format!(
            "node `{s}`: a number 1..=127 or one of {}",
            names.join(", ")
        ))
    })? as u8;
    if id == 0 {
        return Err(CliError::Input(
            "node 0: SDO needs one node (1..=127)".into(),
        ));
    }
    // a number that is a configured device's is that device (its bus, its EDS)
    let device = Device::ALL.into_iter().find(|d| cfg.nodes().of(*d) == id);
    Ok(Node {
        id,
        bus: device.map_or(0, |d| map.of(d)),
        device,
    })
}

/// `--type`'s names: CiA 301's (`UNSIGNED32`, any case) or short ones (`u32`, `i16`, `f32`,
/// `str`, `hex`).
fn data_type(s: &str) -> Option<DataType> {
    let short = match s.to_ascii_lowercase().as_str() {
        "bool" => "BOOLEAN",
        "u8" => "UNSIGNED8",
        "u16" => "UNSIGNED16",
        "u32" => "UNSIGNED32",
        "u64" => "UNSIGNED64",
        "i8" => "INTEGER8",
        "i16" => "INTEGER16",
        "i32" => "INTEGER32",
        "i64" => "INTEGER64",
        "f32" => "REAL32",
        "f64" => "REAL64",
        "str" => "VISIBLE_STRING",
        "hex" => "OCTET_STRING",
        _ => s,
    };
    (1..=0x1Bu16)
        .filter_map(DataType::from_code)
        .find(|t| t.name().eq_ignore_ascii_case(short))
}

/// The object's name and type in the device's EDS, if it has one.
fn described(
    cfg: &bench_config::BenchConfig,
    n: &Node,
    index: u16,
    sub: u8,
) -> Option<(String, DataType)> {
    let (_, desc): (String, DeviceDescription) =
        crate::buses::devices::description(cfg, n.device?).ok()?;
    desc.objects
        .get(&(index, sub))
        .map(|o| (o.name.clone(), o.data_type))
}

fn shown(t: DataType, bytes: &[u8]) -> String {
    use drivers::eds::Value;
    match t.decode(bytes) {
        Value::Unsigned(v) => format!("{v} (0x{v:X})"),
        Value::Signed(v) => v.to_string(),
        Value::Real32(v) => v.to_string(),
        Value::Real64(v) => v.to_string(),
        Value::Text(s) => format!("{s:?}"),
        Value::Bytes(b) => hex(&b),
    }
}

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The bench's buses, the node and the SDO timeout (the device's own, else `timeout_ms`).
fn open(
    rig: &RigArgs,
    who: &str,
    timeout_ms: Option<u64>,
) -> Result<(bench_config::BenchConfig, Box<dyn drivers::Bus>, Node, u64), CliError> {
    let cfg = Source::rig_bench(&rig.bench)
        .bench(rig.bus.as_deref())
        .map_err(CliError::input)?;
    let plant = Source::rig_plant(&rig.plant)
        .plant(cfg.period_s())
        .map_err(CliError::input)?;
    let buses = crate::buses::open::open_buses(&cfg, plant).map_err(CliError::input)?;
    let n = node(&cfg, who, buses.bus_count())?;
    let device_ms = n
        .device
        .map(|d| (cfg.devices().sdo_timeout_for(d) * 1e3).round().max(1.0) as u64);
    let ms = timeout_ms.or(device_ms).unwrap_or(100);
    if !(1..=60_000).contains(&ms) {
        return Err(CliError::Input(format!(
            "--sdo-timeout-ms {ms}: need 1 to 60000"
        )));
    }
    Ok((cfg, buses, n, ms * 1_000_000))
}

fn label(n: &Node, index: u16, sub: u8) -> String {
    let who = n
        .device
        .map_or(String::new(), |d| format!(" ({})", d.name()));
    format!("node {}{who} 0x{index:04X}:{sub:02X}", n.id)
}

/// `sdo read` or `sdo write`.
pub fn dispatch(op: super::args::SdoOp) -> Result<(), CliError> {
    use super::args::SdoOp;
    match op {
        SdoOp::Read {
            node,
            index,
            sub,
            rig,
            sdo_timeout_ms,
        } => read(&rig, &node, &index, &sub, sdo_timeout_ms),
        SdoOp::Write {
            node,
            index,
            sub,
            value,
            type_name,
            rig,
            sdo_timeout_ms,
        } => write(
            &rig,
            &node,
            &index,
            &sub,
            &value,
            type_name.as_deref(),
            sdo_timeout_ms,
        ),
    }
}

/// `sdo read`.
pub fn read(
    rig: &RigArgs,
    who: &str,
    index: &str,
    sub: &str,
    timeout_ms: Option<u64>,
) -> Result<(), CliError> {
    let (index, sub) = (
        number(index, "index", 0xFFFF)? as u16,
        number(sub, "sub-index", 0xFF)? as u8,
    );
    let (cfg, mut buses, n, timeout_ns) = open(rig, who, timeout_ms)?;
    let now = drivers::socketcan_bus::monotonic_ns;
    let mut client = SdoClient::new(n.id, timeout_ns);
    let first = client
        .upload(index, sub, now())
        .map_err(CliError::aborted)?;
    let bytes = transfer(
        buses.as_mut(),
        n.bus,
        &mut client,
        first,
        &now,
        &mut |_, _| {},
    )
    .map_err(CliError::aborted)?;
    let value = match described(&cfg, &n, index, sub) {
        Some((name, t)) => format!(
            "{} = {} [{}, {} bytes]",
            name,
            shown(t, &bytes),
            t.name(),
            bytes.len()
        ),
        None if (1..=4).contains(&bytes.len()) => {
            let mut b = [0u8; 4];
            b[..bytes.len()].copy_from_slice(&bytes);
            let v = u32::from_le_bytes(b);
            format!(
                "{} ({v}, 0x{v:X} as unsigned) [{} bytes, no EDS entry]",
                hex(&bytes),
                bytes.len()
            )
        }
        None => format!("{} [{} bytes, no EDS entry]", hex(&bytes), bytes.len()),
    };
    say(&format!("{}: {value}\n", label(&n, index, sub)));
    Ok(())
}

/// `sdo write`.
pub fn write(
    rig: &RigArgs,
    who: &str,
    index: &str,
    sub: &str,
    value: &str,
    type_name: Option<&str>,
    timeout_ms: Option<u64>,
) -> Result<(), CliError> {
    let (index, sub) = (
        number(index, "index", 0xFFFF)? as u16,
        number(sub, "sub-index", 0xFF)? as u8,
    );
    let (cfg, mut buses, n, timeout_ns) = open(rig, who, timeout_ms)?;
    let t = match type_name {
        Some(s) => data_type(s).ok_or_else(|| {
            CliError::Input(format!(
                "--type {s}: u8, u16, u32, u64, i8, i16, i32, i64, f32, f64, bool, str, hex or a CiA 301 name (UNSIGNED32)"
            ))
        })?,
        None => described(&cfg, &n, index, sub).map(|d| d.1).ok_or_else(|| {
            CliError::Input(format!(
                "{}: not in the device's EDS; give its type with --type (u32, i16, f32, str, hex, …)",
                label(&n, index, sub)
            ))
        })?,
    };
    let bytes = drivers::eds::encode(t, value, Some(n.id))
        .map_err(|e| CliError::Input(format!("value `{value}` as {}: {e}", t.name())))?;
    let now = drivers::socketcan_bus::monotonic_ns;
    let mut client = SdoClient::new(n.id, timeout_ns);
    // a value too long to carry is the user's, not the device's: nothing was sent
    let first = client
        .download(index, sub, &bytes, now())
        .map_err(CliError::input)?;
    transfer(
        buses.as_mut(),
        n.bus,
        &mut client,
        first,
        &now,
        &mut |_, _| {},
    )
    .map_err(CliError::aborted)?;
    say(&format!(
        "{}: wrote {} ({}, {} bytes: {})\n",
        label(&n, index, sub),
        value,
        t.name(),
        bytes.len(),
        hex(&bytes)
    ));
    Ok(())
}

/// `nmt`: sends the command to one node (or every node, 0) on every bus, then listens for a
/// second and says the heartbeats and boot-ups it saw.
pub fn nmt(rig: &RigArgs, word: NmtWord, who: Option<&str>) -> Result<(), CliError> {
    use drivers::canopen::{NmtCommand, NmtState, nmt_frame};
    let cmd = match word {
        NmtWord::Start => NmtCommand::Start,
        NmtWord::Stop => NmtCommand::Stop,
        NmtWord::Preop => NmtCommand::PreOperational,
        NmtWord::Reset => NmtCommand::ResetNode,
        NmtWord::ResetComm => NmtCommand::ResetCommunication,
    };
    // `all` or 0 (NMT's own broadcast address): every node
    let target = who.filter(|w| *w != "all" && *w != "0");
    let (_, mut buses, n, _) = open(rig, target.unwrap_or("1"), None)?;
    let id = if target.is_some() { n.id } else { 0 };
    for b in 0..buses.bus_count() {
        buses
            .send(b, &nmt_frame(cmd, id))
            .map_err(|e| CliError::Aborted(format!("NMT on bus {b}: {e}")))?;
    }
    let to = if id == 0 {
        "every node".to_string()
    } else {
        format!("node {id}")
    };
    let name = match word {
        NmtWord::Start => "start",
        NmtWord::Stop => "stop",
        NmtWord::Preop => "preop",
        NmtWord::Reset => "reset",
        NmtWord::ResetComm => "reset-comm",
    };
    let mut out = format!("sent nmt {name} to {to}\n");
    let mut seen = std::collections::BTreeMap::new();
    let until = drivers::socketcan_bus::monotonic_ns() + 1_000_000_000;
    while let Ok(Some((_, rx))) = buses.recv_until(until) {
        let f = rx.frame;
        let node = f.id.wrapping_sub(0x700);
        if f.id > 0x700 && node < 128 && f.len() == 1 && (id == 0 || node == id as u32) {
            seen.insert(node, NmtState::from_u8(f.data()[0]));
        }
        if drivers::socketcan_bus::monotonic_ns() >= until {
            break;
        }
    }
    for (node, state) in &seen {
        out += &format!(
            "  node {node}: {}\n",
            state.map_or("an unknown state".to_string(), |s| format!("{s:?}")
                .to_lowercase())
        );
    }
    if seen.is_empty() {
        out += "  no heartbeat or boot-up within 1 s (heartbeats off, 0x1017 = 0?)\n";
    }
    say(&out);
    Ok(())
}
