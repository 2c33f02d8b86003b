//! Any frame the bus can carry: decoded by the controller's router (in both shipped PDO
//! layouts and in a mapping built from the input), the devices' router and every signal of
//! the CAN map. None of it may panic.
#![no_main]

use drivers::Frame;
use drivers::can_map::MESSAGES;
use drivers::nodes::{Device, NodeIds};
use drivers::pdo::{Kind, MappedObject, PdoLayout, Preset};
use drivers::devices::SpoolScale;
use drivers::nodes::PerDevice;
use drivers::router::{ControllerRouter, DeviceRouter};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let id = u32::from(u16::from_le_bytes([data[0], data[1]]) & 0x7FF);
    let fd = data[2] & 0x80 != 0;
    let sync = (data[2] & 0x7F) % 240 + 1;
    let payload = &data[3..];
    let frame = if fd {
        let n = drivers::frame::FD_LENGTHS.iter().copied().filter(|&n| n <= payload.len()).max().unwrap_or(0);
        Frame::fd(id, &payload[..n])
    } else {
        Frame::classic(id, &payload[..payload.len().min(8)])
    };
    let Ok(frame) = frame else { return };
    let nodes = NodeIds::default();
    let _ = ControllerRouter::hivc(nodes).decode(&frame, sync);
    let cia = PerDevice::from_fn(|d| PdoLayout::preset(Preset::Cia, Kind::of(d)));
    // an odd spool scaling from the input, as a device could report it (0x6311:1)
    let reference = i16::from_le_bytes([data[1], data[2]]);
    let spool = [SpoolScale { reference, ..SpoolScale::default() }; 2];
    let _ = ControllerRouter { nodes, layouts: cia, spool }.decode(&frame, sync);
    // a mapping from the input's first bytes (any that builds)
    let objects: Vec<MappedObject> = payload
        .chunks_exact(4)
        .take(8)
        .map(|c| MappedObject::from_entry(u32::from_le_bytes([c[0], c[1], c[2], c[3]])))
        .collect();
    for d in Device::ALL {
        if let Ok(l) = PdoLayout::build(Kind::of(d), &objects, false) {
            let mut layouts = PerDevice::from_fn(PdoLayout::hivc);
            layouts[d] = l;
            let _ = ControllerRouter { nodes, layouts, spool }.decode(&frame, sync);
        }
    }
    let _ = DeviceRouter { nodes: NodeIds::default(), spool }.decode(&frame);
    for m in MESSAGES {
        for s in m.signals {
            let _ = s.decode(frame.data());
        }
    }
});
