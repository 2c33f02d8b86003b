//! SDO client and server fed arbitrary frames in an arbitrary transfer state (any command
//! byte, any length, any toggle, aborts, foreign IDs): none of it may panic, and a client is
//! idle again after its timeout.
#![no_main]

use drivers::Frame;
use drivers::sdo::{AbortCode, Dictionary, SdoClient, SdoServer};
use libfuzzer_sys::fuzz_target;

struct Od(Vec<u8>);

impl Dictionary for Od {
    fn read(&self, index: u16, _sub: u8) -> Result<Vec<u8>, AbortCode> {
        if index == 0x1000 { Err(AbortCode::NO_OBJECT) } else { Ok(self.0.clone()) }
    }
    fn write(&mut self, _index: u16, _sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        self.0 = data.to_vec();
        Ok(())
    }
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 2 {
        return;
    }
    let mut c = SdoClient::new(5, 1_000);
    let mut s = SdoServer::new(5);
    let mut od = Od(data.iter().copied().take(40).collect());
    let _ = match data[0] % 3 {
        0 => c.upload(0x2000, data[1], 0),
        1 => c.download(0x2000, data[1], &data[..(data[1] as usize).min(data.len())], 0),
        _ => c.upload(0x1000, 0, 0),
    };
    for chunk in data[2..].chunks(10) {
        if chunk.len() < 2 {
            break;
        }
        let id = 0x570 + u32::from(chunk[0]);
        let payload = &chunk[2..chunk.len().min(10)];
        let Ok(f) = Frame::classic(id, payload) else { continue };
        let _ = c.on_frame(&f, 0);
        let _ = s.on_frame(&f, &mut od);
    }
    let _ = c.on_time(10_000);
    assert!(c.idle());
});
