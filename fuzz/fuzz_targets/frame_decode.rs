//! Any frame the bus can carry: decoded by the controller's and the devices' routers and by
//! every signal of the CAN map. None of it may panic.
#![no_main]

use drivers::Frame;
use drivers::can_map::MESSAGES;
use drivers::nodes::NodeIds;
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
    let _ = ControllerRouter { nodes: NodeIds::default() }.decode(&frame, sync);
    let _ = DeviceRouter { nodes: NodeIds::default() }.decode(&frame);
    for m in MESSAGES {
        for s in m.signals {
            let _ = s.decode(frame.data());
        }
    }
});
