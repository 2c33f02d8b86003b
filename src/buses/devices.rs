//! `hivc-bench devices`: every configured node asked over SDO for its identity (0x1000,
//! 0x1018), name (0x1008), heartbeat (0x1017) and first TPDO mapping (0x1A00), with the NMT
//! state from the heartbeats seen meanwhile. On the in-process emulator or on SocketCAN.
//! Outside the real-time cycle; one transfer at a time.

use drivers::Bus;
use drivers::canopen::NmtState;
use drivers::nodes::Device;
use drivers::sdo::{SdoClient, SdoError, transfer};

use bench_config::BenchConfig;

/// What one node answered.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeReport {
    pub device: Device,
    pub node: u8,
    pub bus: usize,
    pub device_type: Result<u32, SdoError>,
    /// Vendor, product, revision, serial (0x1018:1..4; 2..4 are optional in CiA 301: none
    /// where the device has no such sub-index).
    pub identity: Result<[Option<u32>; 4], SdoError>,
    pub name: Option<String>,
    pub heartbeat_ms: Option<u16>,
    /// The objects mapped into TPDO1 (0x1A00:1..n), as index, sub-index, bits.
    pub tpdo1: Option<Vec<(u16, u8, u8)>>,
    pub nmt: Option<NmtState>,
}

/// CiA profile names by device-type profile number.
fn profile(t: u32) -> &'static str {
    match t & 0xFFFF {
        401 => "CiA 401 I/O",
        402 => "CiA 402 drive",
        404 => "CiA 404 measuring device",
        406 => "CiA 406 encoder",
        408 => "CiA 408 fluid power",
        _ => "other profile",
    }
}

fn u32_of(v: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    for (d, s) in b.iter_mut().zip(v) {
        *d = *s;
    }
    u32::from_le_bytes(b)
}

/// What a node says of what it is.
struct Identity {
    node: u8,
    bus: usize,
    device_type: Result<u32, SdoError>,
    /// Vendor, product, revision, serial (none: the sub-index does not exist).
    identity: Result<[Option<u32>; 4], SdoError>,
}

/// Whether an SDO error says the object or sub-index is not there (CiA 301 0x06020000,
/// 0x06090011): an optional entry the device does not have.
fn absent(e: &SdoError) -> bool {
    matches!(e, SdoError::Aborted { code, .. } if matches!(code.0, 0x0602_0000 | 0x0609_0011))
}

/// A session on the buses: uploads with one clock, heartbeats noted as they pass.
struct Scan<'a> {
    buses: &'a mut dyn Bus,
    timeout_ns: u64,
    nmt: [Option<NmtState>; 128],
}

impl Scan<'_> {
    fn upload(&mut self, node: u8, bus: usize, index: u16, sub: u8) -> Result<Vec<u8>, SdoError> {
        // the buses' deadlines are CLOCK_MONOTONIC nanoseconds
        let now = drivers::socketcan_bus::monotonic_ns;
        let mut client = SdoClient::new(node, self.timeout_ns);
        let first = client.upload(index, sub, now())?;
        let nmt = &mut self.nmt;
        transfer(self.buses, bus, &mut client, first, &now, &mut |_, f| {
            let hb_node = f.id.wrapping_sub(0x700);
            if f.id > 0x700 && hb_node < 128 && f.len() == 1 {
                nmt[hb_node as usize] = NmtState::from_u8(f.data()[0]);
            }
        })
    }

    /// Device type (0x1000) and identity (0x1018:1..4) of device `d`.
    fn identity(&mut self, cfg: &BenchConfig, d: Device) -> Identity {
        let node = cfg.nodes().of(d);
        let bus = cfg.bus().map.fit(self.buses.bus_count()).of(d);
        let device_type = self.upload(node, bus, 0x1000, 0).map(|v| u32_of(&v));
        let identity = (|| {
            let mut id = [None; 4];
            for (k, v) in id.iter_mut().enumerate() {
                match self.upload(node, bus, 0x1018, k as u8 + 1) {
                    Ok(bytes) => *v = Some(u32_of(&bytes)),
                    Err(e) if k > 0 && absent(&e) => {}
                    Err(e) => return Err(e),
                }
            }
            Ok(id)
        })();
        Identity {
            node,
            bus,
            device_type,
            identity,
        }
    }

    fn node(&mut self, cfg: &BenchConfig, d: Device) -> NodeReport {
        let Identity {
            node,
            bus,
            device_type,
            identity,
        } = self.identity(cfg, d);
        let present = device_type.is_ok();
        let name = present
            .then(|| self.upload(node, bus, 0x1008, 0).ok())
            .flatten()
            .map(|v| String::from_utf8_lossy(&v).into_owned());
        let heartbeat_ms = present
            .then(|| self.upload(node, bus, 0x1017, 0).ok())
            .flatten()
            .map(|v| u32_of(&v) as u16);
        let tpdo1 = present.then(|| self.mapping(node, bus)).flatten();
        NodeReport {
            device: d,
            node,
            bus,
            device_type,
            identity,
            name,
            heartbeat_ms,
            tpdo1,
            nmt: self.nmt[node as usize & 0x7F],
        }
    }

    fn mapping(&mut self, node: u8, bus: usize) -> Option<Vec<(u16, u8, u8)>> {
        let n = *self.upload(node, bus, 0x1A00, 0).ok()?.first()?;
        (1..=n)
            .map(|k| {
                let m = u32_of(&self.upload(node, bus, 0x1A00, k).ok()?);
                Some(((m >> 16) as u16, (m >> 8) as u8, m as u8))
            })
            .collect()
    }
}

/// Why a campaign does not start: a device is not the one configured, or is not there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceError {
    #[error("{0}")]
    Eds(#[from] drivers::eds::EdsError),
    #[error(
        "node {node} ({device}) on bus {bus} did not answer: {error} (asked {tries} times); is it powered, on that bus, with node ID {node} and the bus's bitrate?"
    )]
    Missing {
        device: &'static str,
        node: u8,
        bus: usize,
        tries: u32,
        error: SdoError,
    },
    #[error("node {node} ({device}) on bus {bus} answered but refused: {error}")]
    Refused {
        device: &'static str,
        node: u8,
        bus: usize,
        error: SdoError,
    },
    #[error(
        "node {node} ({device}) is not the device {eds} describes:\n  the device: {found}\n  expected:   {expected}"
    )]
    Mismatch {
        device: &'static str,
        node: u8,
        eds: String,
        found: String,
        expected: String,
    },
}

fn hex_or_none(v: Option<u32>) -> String {
    v.map_or("(none)".into(), |v| format!("0x{v:08X}"))
}

/// Device type and identity as one line.
fn identity_text(t: u32, id: [Option<u32>; 4], serial: bool) -> String {
    let serial = if serial {
        format!(", serial {}", hex_or_none(id[3]))
    } else {
        String::new()
    };
    format!(
        "device type 0x{t:08X} ({}), vendor {}, product {}, revision {}{serial}",
        profile(t),
        hex_or_none(id[0]),
        hex_or_none(id[1]),
        hex_or_none(id[2]),
    )
}

/// Whether the device's answers are the ones its EDS (and the bench) expect: a field is
/// compared only where the EDS gives a non-zero value (CiA 302, and Lely, skip a zero).
fn matches_eds(
    t: u32,
    id: [Option<u32>; 4],
    eds: &drivers::eds::DeviceDescription,
    serial: Option<u32>,
) -> bool {
    let want = [eds.vendor_id, eds.product_code, eds.revision];
    let type_ok = eds.device_type().is_none_or(|w| w == 0 || w == t);
    let ids_ok = want
        .iter()
        .zip(id)
        .all(|(&w, got)| w == 0 || got == Some(w));
    type_ok && ids_ok && serial.is_none_or(|s| id[3] == Some(s))
}

/// Before a campaign: every node answers (with retries) and is the device its EDS describes
/// (device type, vendor, product, revision; the serial number when the bench gives one).
///
/// Every node is first sent NMT enter-pre-operational: CiA 301 devices answer SDO in
/// pre-operational and operational only, and the last campaign left them stopped.
pub fn verify(cfg: &BenchConfig, buses: &mut dyn Bus) -> Result<(), DeviceError> {
    pre_operational(buses);
    Device::ALL
        .into_iter()
        .try_for_each(|d| verify_node(cfg, buses, d))
}

/// NMT enter-pre-operational to every node on every bus (SDO works there, PDOs stop).
pub fn pre_operational(buses: &mut dyn Bus) {
    for b in 0..buses.bus_count() {
        let _ = buses.send(
            b,
            &drivers::canopen::nmt_frame(drivers::canopen::NmtCommand::PreOperational, 0),
        );
    }
}

/// Device `d`'s description: the EDS file the bench names (relative to the bench file), or
/// the shipped one of its emulated device, built in.
pub fn description(
    cfg: &BenchConfig,
    d: Device,
) -> Result<(String, drivers::eds::DeviceDescription), drivers::eds::EdsError> {
    let node = cfg.nodes().of(d);
    match cfg.devices().eds_for(d) {
        Some(p) => {
            let path = cfg.dir().join(p);
            let desc = load_eds(&path, Some(node))?;
            Ok((path.display().to_string(), desc))
        }
        None => {
            let (name, text) = vcan_sim::od::eds_text(d);
            let desc = drivers::eds::DeviceDescription::parse_static(text, name, node)?;
            Ok((format!("(built-in {name})"), desc))
        }
    }
}

/// One node of `verify`, with its own SDO timeout.
pub fn verify_node(cfg: &BenchConfig, buses: &mut dyn Bus, d: Device) -> Result<(), DeviceError> {
    let dv = cfg.devices();
    let timeout_ms = (dv.sdo_timeout_for(d) * 1e3).round().max(1.0) as u64;
    {
        let node = cfg.nodes().of(d);
        let (path, eds) = description(cfg, d)?;
        let mut tries = 0;
        let r = loop {
            tries += 1;
            let mut s = Scan {
                buses: &mut *buses,
                timeout_ns: timeout_ms * 1_000_000,
                nmt: [None; 128],
            };
            // only what is compared: a boot-up before every run asks nothing more
            let r = s.identity(cfg, d);
            let timed_out = matches!(r.device_type, Err(SdoError::Timeout { .. }));
            if !timed_out || tries > dv.sdo_retries {
                break r;
            }
        };
        let (t, id) = match (r.device_type, r.identity) {
            (Ok(t), Ok(id)) => (t, id),
            (Err(error), _) | (_, Err(error)) => {
                let (device, bus) = (d.name(), r.bus);
                return Err(match error {
                    SdoError::Timeout { .. } => DeviceError::Missing {
                        device,
                        node,
                        bus,
                        tries,
                        error,
                    },
                    _ => DeviceError::Refused {
                        device,
                        node,
                        bus,
                        error,
                    },
                });
            }
        };
        let serial = dv.serial.get(d.name()).copied();
        if !matches_eds(t, id, &eds, serial) {
            let want_t = eds.device_type().filter(|&w| w != 0).unwrap_or(t);
            let nz = |v: u32| (v != 0).then_some(v);
            return Err(DeviceError::Mismatch {
                device: d.name(),
                node,
                eds: path,
                found: identity_text(t, id, serial.is_some()),
                expected: identity_text(
                    want_t,
                    [
                        nz(eds.vendor_id),
                        nz(eds.product_code),
                        nz(eds.revision),
                        serial,
                    ],
                    serial.is_some(),
                ),
            });
        }
    }
    Ok(())
}

/// Asks every configured node on `buses`; `timeout_ms` per SDO answer.
pub fn scan(cfg: &BenchConfig, buses: &mut dyn Bus, timeout_ms: u64) -> Vec<NodeReport> {
    pre_operational(buses);
    let mut s = Scan {
        buses,
        timeout_ns: timeout_ms * 1_000_000,
        nmt: [None; 128],
    };
    Device::ALL.iter().map(|&d| s.node(cfg, d)).collect()
}

/// The operator's table.
pub fn describe(reports: &[NodeReport]) -> String {
    let mut s = String::from(
        "device      node bus  type        profile                   vendor      product     revision    serial      hb ms  NMT             name / TPDO1 mapping\n",
    );
    for r in reports {
        let nmt = r.nmt.map_or("-".to_string(), |n| format!("{n:?}"));
        match (&r.device_type, &r.identity) {
            (Ok(t), Ok(id)) => {
                let map = r.tpdo1.as_ref().map_or(String::new(), |m| {
                    m.iter()
                        .map(|(i, s, b)| format!("{i:04X}:{s:02X}/{b}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                });
                s += &format!(
                    "{:<11} {:>4} {:>3}  0x{t:08X}  {:<24}  {:<10}  {:<10}  {:<10}  {:<10}  {:>5}  {:<14}  {} [{}]\n",
                    r.device.name(),
                    r.node,
                    r.bus,
                    profile(*t),
                    hex_or_none(id[0]),
                    hex_or_none(id[1]),
                    hex_or_none(id[2]),
                    hex_or_none(id[3]),
                    r.heartbeat_ms.map_or("-".into(), |h| h.to_string()),
                    nmt,
                    r.name.clone().unwrap_or_default(),
                    map
                );
            }
            (Err(e), _) | (_, Err(e)) => {
                s += &format!("{:<11} {:>4} {:>3}  {e}\n", r.device.name(), r.node, r.bus);
            }
        }
    }
    s
}

/// Reads an EDS/DCF through the file module (a regular file of at most 16 MiB: a FIFO or
/// `/dev/zero` is refused, not read) and parses it for the device at `node`.
pub fn load_eds(
    path: &std::path::Path,
    node: Option<u8>,
) -> Result<drivers::eds::DeviceDescription, drivers::eds::EdsError> {
    let bytes = bench_config::fsio::read(path, bench_config::fsio::Kind::Eds).map_err(|e| {
        drivers::eds::EdsError::Parse {
            file: path.display().to_string(),
            message: e.reason(),
        }
    })?;
    drivers::eds::DeviceDescription::from_bytes(&bytes, path, node)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn silent() -> drivers::mem_bus::SilentBuses {
        drivers::mem_bus::SilentBuses { buses: 2 }
    }

    #[test]
    fn a_node_that_does_not_answer_is_a_timeout_naming_node_and_object() {
        let cfg = BenchConfig::shipped();
        let r = scan(&cfg, &mut silent(), 5);
        assert_eq!(r.len(), 6);
        assert!(
            r.iter()
                .all(|n| matches!(n.device_type, Err(SdoError::Timeout { .. })))
        );
        let text = describe(&r);
        assert!(
            text.contains(
                "valve_t       16   0  node 16: SDO upload of 0x1000:00: no answer within 5 ms"
            ),
            "{text}"
        );
    }

    #[test]
    fn a_missing_node_is_asked_again_then_refused_with_a_hint() {
        let cfg = BenchConfig::shipped();
        let e = verify(&cfg, &mut silent()).unwrap_err();
        let DeviceError::Missing {
            device,
            node,
            tries,
            ..
        } = &e
        else {
            panic!("{e}")
        };
        assert_eq!((*device, *node, *tries), ("valve_t", 16, 3));
        assert!(e.to_string().contains("asked 3 times"), "{e}");
        assert!(e.to_string().contains("with node ID 16"), "{e}");
    }
}
