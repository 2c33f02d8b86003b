use std::collections::BTreeMap;

use proptest::prelude::*;

use super::*;

/// A small dictionary: read-write objects, one read-only, one write-only.
#[derive(Default)]
struct Od {
    objects: BTreeMap<(u16, u8), Vec<u8>>,
}

impl Dictionary for Od {
    fn read(&self, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode> {
        if (index, sub) == (0x2000, 0) {
            return Err(AbortCode::WRITE_ONLY);
        }
        self.objects
            .get(&(index, sub))
            .cloned()
            .ok_or(AbortCode::NO_OBJECT)
    }
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        if index == 0x1000 {
            return Err(AbortCode::READ_ONLY);
        }
        self.objects.insert((index, sub), data.to_vec());
        Ok(())
    }
}

fn od() -> Od {
    let mut o = Od::default();
    o.objects
        .insert((0x1000, 0), 0x0001_0198u32.to_le_bytes().to_vec());
    o.objects
        .insert((0x1008, 0), b"HIVC load cell, emulated".to_vec());
    o
}

/// Plays a transfer between a client and a server until it ends; the result and the number
/// of frames exchanged.
fn exchange(
    c: &mut SdoClient,
    s: &mut SdoServer,
    d: &mut Od,
    first: Frame,
) -> (Result<Vec<u8>, SdoError>, usize) {
    let mut to_server = Some(first);
    let mut frames = 1;
    for _ in 0..10_000 {
        let req = to_server
            .take()
            .expect("the client always has something to say");
        let Some(answer) = s.on_frame(&req, d) else {
            panic!("the server did not answer {req:?}");
        };
        frames += 1;
        for e in c.on_frame(&answer, 0) {
            match e {
                Event::Send(f) => {
                    frames += 1;
                    to_server = Some(f);
                }
                Event::Done(r) => return (r, frames),
            }
        }
    }
    panic!("the transfer did not end");
}

#[test]
fn expedited_upload_and_download() {
    let (mut c, mut s, mut d) = (SdoClient::new(32, 1_000_000_000), SdoServer::new(32), od());
    let f = c.upload(0x1000, 0, 0).unwrap();
    assert_eq!(f.id, 0x620);
    assert_eq!(f.data(), &[0x40, 0x00, 0x10, 0, 0, 0, 0, 0]);
    let (r, n) = exchange(&mut c, &mut s, &mut d, f);
    assert_eq!(r.unwrap(), 0x0001_0198u32.to_le_bytes());
    assert_eq!(n, 2);
    assert!(c.idle());
    let f = c.download(0x1017, 0, &100u16.to_le_bytes(), 0).unwrap();
    assert_eq!(f.data()[0], 0x2B, "expedited, 2 bytes");
    let (r, n) = exchange(&mut c, &mut s, &mut d, f);
    assert_eq!(r.unwrap(), Vec::<u8>::new());
    assert_eq!(n, 2);
    assert_eq!(d.objects[&(0x1017, 0)], 100u16.to_le_bytes());
}

#[test]
fn segmented_upload_and_download_of_every_length() {
    for len in [0usize, 5, 7, 8, 13, 14, 15, 100, 777] {
        let (mut c, mut s, mut d) = (SdoClient::new(5, 1_000_000_000), SdoServer::new(5), od());
        let data: Vec<u8> = (0..len).map(|i| (i * 7 + 3) as u8).collect();
        let f = c.download(0x2100, 3, &data, 0).unwrap();
        let (r, _) = exchange(&mut c, &mut s, &mut d, f);
        assert_eq!(r.unwrap(), Vec::<u8>::new(), "{len}");
        assert_eq!(d.objects[&(0x2100, 3)], data, "{len}");
        let f = c.upload(0x2100, 3, 0).unwrap();
        let (r, n) = exchange(&mut c, &mut s, &mut d, f);
        // 1..=4 bytes go expedited; the rest in 7-byte segments, each one request + answer
        assert_eq!(r.unwrap(), data, "{len}");
        if len > 4 {
            assert_eq!(n, 2 + 2 * len.div_ceil(7).max(1), "{len}");
        }
    }
    let (mut c, mut s, mut d) = (SdoClient::new(32, 1_000_000_000), SdoServer::new(32), od());
    let f = c.upload(0x1008, 0, 0).unwrap();
    let (r, _) = exchange(&mut c, &mut s, &mut d, f);
    assert_eq!(r.unwrap(), b"HIVC load cell, emulated");
}

#[test]
fn aborts_come_back_with_their_code_and_text() {
    let (mut c, mut s, mut d) = (SdoClient::new(16, 1_000_000_000), SdoServer::new(16), od());
    let f = c.download(0x1000, 0, &[1, 2, 3, 4], 0).unwrap();
    let (r, _) = exchange(&mut c, &mut s, &mut d, f);
    let e = r.unwrap_err();
    assert_eq!(
        e.to_string(),
        "node 16: SDO download of 0x1000:00 aborted by the device: 0x06010002 (attempt to write a read-only object)"
    );
    let f = c.upload(0x6000, 1, 0).unwrap();
    let (r, _) = exchange(&mut c, &mut s, &mut d, f);
    assert!(matches!(
        r,
        Err(SdoError::Aborted {
            code: AbortCode::NO_OBJECT,
            ..
        })
    ));
    assert!(c.idle());
    assert_eq!(AbortCode(0x1234_5678).text(), "unknown abort code");
}

#[test]
fn a_silent_device_times_out_and_is_told() {
    let mut c = SdoClient::new(48, 50_000_000);
    c.upload(0x1018, 1, 1_000).unwrap();
    assert!(c.on_time(50_000_999).is_empty(), "not yet");
    let ev = c.on_time(50_001_000);
    let Event::Send(abort) = &ev[0] else {
        panic!("{ev:?}")
    };
    assert_eq!(abort.id, 0x630);
    assert_eq!(abort.data(), &[0x80, 0x18, 0x10, 1, 0x00, 0x00, 0x04, 0x05]);
    assert_eq!(
        ev[1],
        Event::Done(Err(SdoError::Timeout {
            node: 48,
            dir: Direction::Upload,
            index: 0x1018,
            sub: 1,
            timeout_ms: 50
        }))
    );
    assert!(c.idle());
}

#[test]
fn one_transfer_at_a_time_and_foreign_frames_are_ignored() {
    let mut c = SdoClient::new(17, 1_000_000_000);
    c.upload(0x1000, 0, 0).unwrap();
    assert_eq!(c.upload(0x1001, 0, 0), Err(SdoError::Busy { node: 17 }));
    assert_eq!(
        c.download(0x1001, 0, &[1], 0),
        Err(SdoError::Busy { node: 17 })
    );
    // another node's answer, a PDO, are not ours
    let other = Frame::classic(0x590, &[0x43, 0, 0x10, 0, 1, 2, 3, 4]).unwrap();
    assert!(c.on_frame(&other, 0).is_empty());
    assert!(!c.idle());
    let too_big = vec![0; MAX_OBJECT_BYTES + 1];
    let mut c = SdoClient::new(17, 1);
    assert!(matches!(
        c.download(0x2000, 0, &too_big, 0),
        Err(SdoError::TooLong { .. })
    ));
    assert!(c.idle());
}

#[test]
fn a_toggle_error_aborts_the_transfer() {
    let (mut c, mut s, mut d) = (SdoClient::new(5, 1_000_000_000), SdoServer::new(5), od());
    let f = c.upload(0x1008, 0, 0).unwrap();
    let init = s.on_frame(&f, &mut d).unwrap();
    let ev = c.on_frame(&init, 0);
    let Event::Send(req) = &ev[0] else { panic!() };
    let seg = s.on_frame(req, &mut d).unwrap();
    // the device repeats its first segment where the second was due
    let ev = c.on_frame(&seg, 0);
    let Event::Send(req2) = &ev[0] else { panic!() };
    let _ = s.on_frame(req2, &mut d);
    let ev = c.on_frame(&seg, 0);
    assert!(
        matches!(
            &ev[1],
            Event::Done(Err(SdoError::Protocol {
                code: AbortCode::TOGGLE,
                ..
            }))
        ),
        "{ev:?}"
    );
    let Event::Send(abort) = &ev[0] else { panic!() };
    assert_eq!(abort.data()[0], 0x80);
}

proptest! {
    /// Whatever arrives (any ID, any bytes, any length), client and server neither panic
    /// nor leave a transfer half-open after a timeout.
    #[test]
    fn arbitrary_frames_never_panic(
        frames in prop::collection::vec((0x570u32..0x640, prop::collection::vec(any::<u8>(), 0..=8)), 1..60),
        upload in any::<bool>(),
        len in 0usize..40,
    ) {
        let (mut c, mut s, mut d) = (SdoClient::new(5, 1000), SdoServer::new(5), od());
        let data = vec![0xA5; len];
        let _ = if upload { c.upload(0x1008, 0, 0) } else { c.download(0x2200, 0, &data, 0) };
        for (id, bytes) in &frames {
            let f = Frame::classic(*id, bytes).unwrap();
            let _ = c.on_frame(&f, 0);
            let _ = s.on_frame(&f, &mut d);
        }
        let _ = c.on_time(10_000);
        prop_assert!(c.idle());
    }
}
