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
        "node 16: SDO download of 0x1000:00: the device answered SDO abort 0x06010002 (attempt to write a read only object)"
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

/// A request frame to node `node`'s server.
fn rx(node: u8, b: [u8; 8]) -> Frame {
    Frame::classic(SDO_RX_BASE + node as u32, &b).unwrap()
}

/// An answer frame from node `node`'s server.
fn tx(node: u8, b: [u8; 8]) -> Frame {
    Frame::classic(SDO_TX_BASE + node as u32, &b).unwrap()
}

/// The abort code of an abort frame, with its multiplexer.
fn abort_of(f: &Frame) -> Option<(u16, u8, u32)> {
    let d = f.data();
    (d[0] == 0x80).then(|| {
        (
            u16::from_le_bytes([d[1], d[2]]),
            d[3],
            u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
        )
    })
}

/// python-canopen's `sdo.open(index, sub, 'wb', size=None)`: a segmented download whose
/// initiate indicates no size (e = 0, s = 0); it is as long as its segments up to c = 1.
#[test]
fn a_segmented_download_without_a_size_takes_what_the_segments_carry() {
    for reserved in [[0u8; 4], [0xFF, 0xFF, 0, 0]] {
        let (mut s, mut d) = (SdoServer::new(5), od());
        // bytes 4..8 are reserved when s = 0: never a size
        let b = [0x20, 0x01, 0x21, 0x02, reserved[0], reserved[1], 0, 0];
        let a = s.on_frame(&rx(5, b), &mut d).unwrap();
        assert_eq!(a.data(), &[0x60, 0x01, 0x21, 0x02, 0, 0, 0, 0]);
        let a = s.on_frame(
            &rx(5, [0x00, b't', b'w', b'e', b'l', b'v', b'e', b' ']),
            &mut d,
        );
        assert_eq!(a.unwrap().data(), &[0x20, 0, 0, 0, 0, 0, 0, 0]);
        // toggle 1, n = 2 unused bytes, c = 1
        let a = s.on_frame(&rx(5, [0x15, b'b', b'y', b't', b'e', b's', 0, 0]), &mut d);
        assert_eq!(a.unwrap().data(), &[0x30, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(d.objects[&(0x2101, 2)], b"twelve bytes");
        // python-canopen ends an unsized download with an empty segment (n = 7, c = 1)
        s.on_frame(&rx(5, [0x20, 0x02, 0x21, 0x00, 0, 0, 0, 0]), &mut d);
        s.on_frame(&rx(5, [0x00, 1, 2, 3, 4, 5, 6, 7]), &mut d);
        let a = s
            .on_frame(&rx(5, [0x1F, 0, 0, 0, 0, 0, 0, 0]), &mut d)
            .unwrap();
        assert_eq!(a.data()[0], 0x30);
        assert_eq!(d.objects[&(0x2102, 0)], [1, 2, 3, 4, 5, 6, 7]);
    }
    // unsized, but more than a transfer here carries: out of memory
    let (mut s, mut d) = (SdoServer::new(5), od());
    s.on_frame(&rx(5, [0x20, 0x03, 0x21, 0, 0, 0, 0, 0]), &mut d);
    let mut last = None;
    for i in 0..=MAX_OBJECT_BYTES / 7 {
        last = s.on_frame(&rx(5, [((i % 2) as u8) << 4, 1, 2, 3, 4, 5, 6, 7]), &mut d);
    }
    assert_eq!(abort_of(&last.unwrap()), Some((0x2103, 0, 0x0504_0005)));
}

/// s = 1: what arrives must be the size the initiate indicated, else 0x06070010.
#[test]
fn a_segmented_download_must_carry_the_size_it_indicates() {
    let seg = |t: u8, n: usize, c: bool| {
        rx(
            5,
            [
                (t << 4) | (((7 - n) as u8) << 1) | c as u8,
                9,
                9,
                9,
                9,
                9,
                9,
                9,
            ],
        )
    };
    // 10 indicated: 7 + 3 is right, 7 + 7 too much, 7 (then c = 1) too little
    for (second, ok) in [(Some(3), true), (Some(7), false), (None, false)] {
        let (mut s, mut d) = (SdoServer::new(5), od());
        let a = s
            .on_frame(&rx(5, [0x21, 0x04, 0x21, 0, 10, 0, 0, 0]), &mut d)
            .unwrap();
        assert_eq!(a.data()[0], 0x60);
        let a = match second {
            Some(n) => {
                s.on_frame(&seg(0, 7, false), &mut d).unwrap();
                s.on_frame(&seg(1, n, true), &mut d).unwrap()
            }
            None => s.on_frame(&seg(0, 7, true), &mut d).unwrap(),
        };
        if ok {
            assert_eq!(a.data()[0], 0x30);
            assert_eq!(d.objects[&(0x2104, 0)], [9; 10]);
        } else {
            assert_eq!(abort_of(&a), Some((0x2104, 0, 0x0607_0010)), "{second:?}");
            assert!(!d.objects.contains_key(&(0x2104, 0)));
        }
    }
}

/// The expedited initiate's bits: e = 1, s = 1: 4 − n bytes; e = 1, s = 0: size unspecified,
/// all 4 bytes (n means nothing then).
#[test]
fn an_expedited_download_reads_its_e_s_n_bits() {
    for (cmd, len) in [
        (0x2F, 1),
        (0x2B, 2),
        (0x27, 3),
        (0x23, 4),
        (0x22, 4),
        (0x2E, 4),
    ] {
        let (mut s, mut d) = (SdoServer::new(5), od());
        let a = s
            .on_frame(&rx(5, [cmd, 0x05, 0x21, 1, 1, 2, 3, 4]), &mut d)
            .unwrap();
        assert_eq!(a.data(), &[0x60, 0x05, 0x21, 1, 0, 0, 0, 0], "{cmd:02X}");
        assert_eq!(d.objects[&(0x2105, 1)], [1, 2, 3, 4][..len], "{cmd:02X}");
    }
}

/// CiA 301 SDO frames are 8 bytes: a shorter one is not part of a transfer (CANopenNode
/// ignores it too); server and client neither answer nor change state.
#[test]
fn frames_shorter_than_8_bytes_are_ignored_by_server_and_client() {
    let (mut c, mut s, mut d) = (SdoClient::new(5, 1_000_000_000), SdoServer::new(5), od());
    for len in 0..8 {
        let short = Frame::classic(0x605, &[0x40, 0x08, 0x10, 0, 0, 0, 0][..len]).unwrap();
        assert_eq!(s.on_frame(&short, &mut d), None, "{len}");
    }
    // in the middle of a segmented upload
    let f = c.upload(0x1008, 0, 0).unwrap();
    let init = s.on_frame(&f, &mut d).unwrap();
    let ev = c.on_frame(&init, 0);
    let Event::Send(req) = &ev[0] else {
        panic!("{ev:?}")
    };
    for len in 0..8 {
        let short = Frame::classic(0x605, &req.data()[..len]).unwrap();
        assert_eq!(s.on_frame(&short, &mut d), None, "{len}");
        // a short answer, a short abort: not this transfer's
        let short = Frame::classic(0x585, &[0x80, 0x08, 0x10, 0, 0, 0, 0][..len]).unwrap();
        assert!(c.on_frame(&short, 0).is_empty(), "{len}");
        assert!(!c.idle());
    }
    let (r, _) = exchange(&mut c, &mut s, &mut d, *req);
    assert_eq!(r.unwrap(), b"HIVC load cell, emulated");
}

/// An answer for another object than the one asked for: CANopenNode's client aborts with
/// 0x06040043 (general parameter incompatibility reason), not 0x08000000.
#[test]
fn an_answer_for_another_object_is_aborted_as_a_parameter_incompatibility() {
    let mut c = SdoClient::new(5, 1_000_000_000);
    c.upload(0x1008, 0, 0).unwrap();
    let ev = c.on_frame(&tx(5, [0x43, 0x09, 0x10, 0, 1, 2, 3, 4]), 0);
    let Event::Send(abort) = &ev[0] else {
        panic!("{ev:?}")
    };
    assert_eq!(abort_of(abort), Some((0x1008, 0, 0x0604_0043)));
    assert!(matches!(
        &ev[1],
        Event::Done(Err(SdoError::Protocol {
            code: AbortCode::INCOMPATIBLE,
            ..
        }))
    ));
    assert!(c.idle());
}

/// A segmented upload longer or shorter than announced: 0x06070012 / 0x06070013 (as
/// CANopenNode's client); longer than this client takes, size unannounced: 0x05040005.
#[test]
fn an_upload_of_the_wrong_length_is_too_high_or_too_low() {
    let seg = |t: u8, c: bool| tx(5, [(t << 4) | c as u8, 1, 2, 3, 4, 5, 6, 7]);
    for (size, last_first, code) in [(10u8, false, 0x0607_0012), (10, true, 0x0607_0013)] {
        let mut c = SdoClient::new(5, 1_000_000_000);
        c.upload(0x2000, 1, 0).unwrap();
        c.on_frame(&tx(5, [0x41, 0x00, 0x20, 1, size, 0, 0, 0]), 0);
        let mut ev = c.on_frame(&seg(0, last_first), 0);
        if !last_first {
            ev = c.on_frame(&seg(1, false), 0);
        }
        let Event::Send(abort) = &ev[0] else {
            panic!("{ev:?}")
        };
        assert_eq!(abort_of(abort), Some((0x2000, 1, code)));
        assert!(c.idle());
    }
    let mut c = SdoClient::new(5, 1_000_000_000);
    c.upload(0x2000, 1, 0).unwrap();
    c.on_frame(&tx(5, [0x40, 0x00, 0x20, 1, 0, 0, 0, 0]), 0);
    let mut ev = vec![];
    for i in 0..=MAX_OBJECT_BYTES / 7 {
        ev = c.on_frame(&seg((i % 2) as u8, false), 0);
    }
    let Event::Send(abort) = &ev[0] else {
        panic!("{ev:?}")
    };
    assert_eq!(abort_of(abort), Some((0x2000, 1, 0x0504_0005)));
}

/// The server's protocol errors, each with its CiA 301 code and the transfer's multiplexer.
#[test]
fn the_server_answers_protocol_errors_with_their_codes() {
    let (mut s, mut d) = (SdoServer::new(5), od());
    // a segment with no transfer under way
    let a = s
        .on_frame(&rx(5, [0x00, 1, 2, 3, 4, 5, 6, 7]), &mut d)
        .unwrap();
    assert_eq!(abort_of(&a).map(|a| a.2), Some(0x0504_0001));
    let a = s
        .on_frame(&rx(5, [0x60, 0, 0, 0, 0, 0, 0, 0]), &mut d)
        .unwrap();
    assert_eq!(abort_of(&a).map(|a| a.2), Some(0x0504_0001));
    // block download and block upload (not supported here), ccs 7
    for cmd in [0xC6, 0xC0, 0xA4, 0xA0, 0xE0] {
        let a = s
            .on_frame(&rx(5, [cmd, 0x08, 0x10, 0, 127, 0, 0, 0]), &mut d)
            .unwrap();
        assert_eq!(abort_of(&a), Some((0x1008, 0, 0x0504_0001)), "{cmd:02X}");
    }
    // an upload segment request in the middle of a download
    s.on_frame(&rx(5, [0x21, 0x00, 0x21, 2, 20, 0, 0, 0]), &mut d)
        .unwrap();
    let a = s
        .on_frame(&rx(5, [0x60, 0, 0, 0, 0, 0, 0, 0]), &mut d)
        .unwrap();
    assert_eq!(abort_of(&a), Some((0x2100, 2, 0x0504_0001)));
    // the toggle bit not alternated
    s.on_frame(&rx(5, [0x21, 0x00, 0x21, 2, 20, 0, 0, 0]), &mut d)
        .unwrap();
    s.on_frame(&rx(5, [0x00, 1, 2, 3, 4, 5, 6, 7]), &mut d)
        .unwrap();
    let a = s
        .on_frame(&rx(5, [0x00, 1, 2, 3, 4, 5, 6, 7]), &mut d)
        .unwrap();
    assert_eq!(abort_of(&a), Some((0x2100, 2, 0x0503_0000)));
    // an expedited upload in the middle of a segmented download ends the download
    s.on_frame(&rx(5, [0x21, 0x00, 0x21, 2, 20, 0, 0, 0]), &mut d)
        .unwrap();
    let a = s
        .on_frame(&rx(5, [0x40, 0x00, 0x10, 0, 0, 0, 0, 0]), &mut d)
        .unwrap();
    assert_eq!(a.data()[0], 0x43);
    let a = s
        .on_frame(&rx(5, [0x00, 1, 2, 3, 4, 5, 6, 7]), &mut d)
        .unwrap();
    assert_eq!(abort_of(&a).map(|a| a.2), Some(0x0504_0001));
}

/// Every code of CiA 301 Table 22 has its text; the codes the bench's callers quote keep
/// the words they quote (tests/boot.rs).
#[test]
fn every_table_22_code_has_its_cia_text() {
    let mut seen = std::collections::BTreeSet::new();
    for code in AbortCode::TABLE_22 {
        assert_ne!(code.text(), "unknown abort code", "{:08X}", code.0);
        assert!(seen.insert(code.0), "{:08X} twice", code.0);
    }
    assert_eq!(seen.len(), 31);
    for (code, text) in [
        (0x0503_0000, "toggle bit not alternated"),
        (
            0x0504_0001,
            "client/server command specifier not valid or unknown",
        ),
        (
            0x0602_0000,
            "object does not exist in the object dictionary",
        ),
        (0x0604_0041, "object cannot be mapped to the PDO"),
        (0x0604_0043, "general parameter incompatibility reason"),
        (
            0x0607_0010,
            "data type does not match, length of service parameter does not match",
        ),
        (0x0609_0011, "sub-index does not exist"),
        (0x060A_0023, "resource not available: SDO connection"),
        (
            0x0800_0022,
            "data cannot be transferred or stored to the application because of the present device state",
        ),
    ] {
        assert_eq!(AbortCode(code).text(), text);
    }
    assert_eq!(
        AbortCode::NOT_MAPPABLE.to_string(),
        "0x06040041 (object cannot be mapped to the PDO)"
    );
}

/// An abort the device sent reads as a refusal with its code and CiA text, a timeout as
/// silence, an abort this client sent as this client's.
#[test]
fn an_abort_a_timeout_and_a_protocol_error_read_differently() {
    let (node, dir, index, sub) = (32, Direction::Download, 0x1A00, 1);
    let aborted = SdoError::Aborted {
        node,
        dir,
        index,
        sub,
        code: AbortCode::NOT_MAPPABLE,
    };
    assert_eq!(
        aborted.to_string(),
        "node 32: SDO download of 0x1A00:01: the device answered SDO abort 0x06040041 (object cannot be mapped to the PDO)"
    );
    let timeout = SdoError::Timeout {
        node,
        dir,
        index,
        sub,
        timeout_ms: 5,
    };
    assert_eq!(
        timeout.to_string(),
        "node 32: SDO download of 0x1A00:01: no answer within 5 ms"
    );
    let protocol = SdoError::Protocol {
        node,
        dir,
        index,
        sub,
        what: "toggle bit not alternated",
        code: AbortCode::TOGGLE,
    };
    assert_eq!(
        protocol.to_string(),
        "node 32: SDO download of 0x1A00:01: toggle bit not alternated; this client sent SDO abort 0x05030000 (toggle bit not alternated)"
    );
}

#[test]
fn busy_codes_are_the_ones_that_may_pass_later() {
    let busy: Vec<u32> = AbortCode::TABLE_22
        .iter()
        .filter(|c| c.is_busy())
        .map(|c| c.0)
        .collect();
    assert_eq!(busy, [0x060A_0023, 0x0800_0021, 0x0800_0022]);
    // a wrong store signature (1010h) is answered 0x08000020: asking again does not help
    assert!(!AbortCode::NOT_STORED.is_busy());
    assert!(!AbortCode::TIMEOUT.is_busy());
    assert!(!AbortCode(0x1234_5678).is_busy());
}

#[test]
fn the_retry_delay_doubles_from_10_ms_up_to_500_ms() {
    let ms: Vec<u64> = (0..9).map(|a| retry_delay_ns(a) / 1_000_000).collect();
    assert_eq!(ms, [10, 20, 40, 80, 160, 320, 500, 500, 500]);
    for a in [31, 32, 63, 64, 65, u32::MAX] {
        assert_eq!(retry_delay_ns(a), 500_000_000, "{a}");
    }
}
