//! SocketCAN backend tests on a real vcan interface. They run where `HIVC_VCAN` (default
//! `vcan0`) exists; elsewhere they print that they could not run. With `HIVC_REQUIRE_VCAN=1`
//! (set inside the CI VM) a missing interface is a failure.

use drivers::socketcan_bus::{RxFilter, SocketCanBus, SocketCanBuses, monotonic_ns};
use drivers::{Bus, Frame, RxFrame};

fn iface() -> Option<String> {
    let name = std::env::var("HIVC_VCAN").unwrap_or_else(|_| "vcan0".into());
    match SocketCanBus::open(&name, false, &RxFilter::All) {
        Ok(_) => Some(name),
        Err(e) => {
            assert!(
                std::env::var("HIVC_REQUIRE_VCAN").is_err(),
                "HIVC_REQUIRE_VCAN is set but {name} cannot be opened: {e}"
            );
            println!(
                "NOT RUN: no SocketCAN interface {name} ({e}); these tests run in the vcan VM (tests/vcan-vm)"
            );
            None
        }
    }
}

/// An absolute deadline `ms` from now (CLOCK_MONOTONIC, the loop's clock).
fn after_ms(ms: u64) -> u64 {
    monotonic_ns() + ms * 1_000_000
}

/// The next frame on a single socket (bus 0).
fn next(b: &mut SocketCanBus, ms: u64) -> Option<RxFrame> {
    Bus::recv_until(b, after_ms(ms)).unwrap().map(|(bus, f)| {
        assert_eq!(bus, 0);
        f
    })
}

#[test]
fn classic_frames_cross_between_two_sockets() {
    let Some(name) = iface() else { return };
    let mut a = SocketCanBus::open(&name, false, &RxFilter::All).unwrap();
    let mut b = SocketCanBus::open(&name, false, &RxFilter::All).unwrap();
    let f = Frame::classic(0x1A0, &[1, 2, 3, 4, 5, 6]).unwrap();
    a.send(&f).unwrap();
    let got = next(&mut b, 500).expect("frame");
    assert_eq!(got.frame, f);
    assert!(got.timestamp_ns.is_some(), "socket timestamps are enabled");
    assert_eq!(a.counters().tx_frames, 1);
    assert_eq!(b.counters().rx_frames, 1);
    // a 0.6 ms window is waited with nanosecond resolution (ppoll), not rounded up to whole
    // milliseconds (the best of five, so that a stall of the host does not decide)
    let waited = (0..5)
        .map(|_| {
            let t0 = monotonic_ns();
            assert!(Bus::recv_until(&mut b, t0 + 600_000).unwrap().is_none());
            monotonic_ns() - t0
        })
        .min()
        .unwrap();
    assert!(
        (600_000..950_000).contains(&waited),
        "waited {waited} ns for a 600 us window"
    );
}

#[test]
fn fd_frames_cross_on_an_fd_socket() {
    let Some(name) = iface() else { return };
    let mut a = SocketCanBus::open(&name, true, &RxFilter::All).unwrap();
    let mut b = SocketCanBus::open(&name, true, &RxFilter::All).unwrap();
    let f = Frame::fd(0x300, &[7; 48]).unwrap();
    a.send(&f).unwrap();
    let got = next(&mut b, 500).expect("fd frame");
    assert!(got.frame.fd);
    assert_eq!(got.frame.data(), &[7; 48]);
    let mut classic = SocketCanBus::open(&name, false, &RxFilter::All).unwrap();
    assert_eq!(classic.send(&f), Err(drivers::TxError::Unsupported));
}

#[test]
fn kernel_filters_pass_only_the_bench_ids() {
    let Some(name) = iface() else { return };
    let mut tx = SocketCanBus::open(&name, false, &RxFilter::All).unwrap();
    let mut rx = SocketCanBus::open(&name, false, &RxFilter::Ids(vec![0x1A0, 0x190])).unwrap();
    for id in [0x123, 0x1A0, 0x555, 0x190] {
        tx.send(&Frame::classic(id, &[0; 8]).unwrap()).unwrap();
    }
    let mut ids = Vec::new();
    while let Some(f) = next(&mut rx, 50) {
        ids.push(f.frame.id);
    }
    assert_eq!(ids, vec![0x1A0, 0x190]);
}

#[test]
fn error_frames_are_counted_and_set_the_bus_state() {
    let Some(name) = iface() else { return };
    let mut rx = SocketCanBus::open(&name, false, &RxFilter::All).unwrap();
    // A raw socket may inject error frames on vcan: CAN_ERR_FLAG | CAN_ERR_BUSOFF.
    let raw = socketcan::CanSocket::open(&name).unwrap();
    let err = socketcan::CanErrorFrame::new_error(0x40, &[0; 8]).unwrap();
    use socketcan::Socket;
    raw.write_frame(&socketcan::CanFrame::from(err)).unwrap();
    let got = next(&mut rx, 100);
    assert!(got.is_none(), "error frames are not data");
    assert_eq!(rx.counters().error_frames, 1);
    assert_eq!(rx.state(), drivers::BusState::BusOff);
    assert_eq!(
        rx.send(&Frame::classic(1, &[]).unwrap()),
        Err(drivers::TxError::BusOff)
    );
}

/// Needs an interface whose transmit queue fills: `HIVC_VCAN_SLOW` names a vcan with a token
/// bucket qdisc (the VM sets one up: `tc qdisc add dev vcan2 root tbf rate 8kbit burst 128
/// limit 256`), so sends beyond the queue come back ENOBUFS.
#[test]
fn a_full_transmit_queue_is_a_counted_overflow_not_a_panic() {
    let Some(_) = iface() else { return };
    let Ok(name) = std::env::var("HIVC_VCAN_SLOW") else {
        assert!(
            std::env::var("HIVC_REQUIRE_VCAN").is_err(),
            "HIVC_REQUIRE_VCAN is set but HIVC_VCAN_SLOW is not"
        );
        println!("NOT RUN: HIVC_VCAN_SLOW (a vcan with a rate-limiting qdisc) is not set");
        return;
    };
    let mut tx = SocketCanBus::open(&name, false, &RxFilter::All).unwrap();
    let f = Frame::classic(0x123, &[0; 8]).unwrap();
    let mut refused = 0u64;
    for _ in 0..2_000 {
        match tx.send(&f) {
            Ok(()) => {}
            Err(drivers::TxError::Overflow) => refused += 1,
            Err(e) => panic!("unexpected {e}"),
        }
    }
    let c = tx.counters();
    println!("sent {} refused {}", c.tx_frames, c.tx_overflow);
    assert_eq!(c.tx_overflow, refused);
    assert!(
        refused > 0,
        "2000 back-to-back sends into a 16-frame queue never overflowed"
    );
    assert_eq!(c.tx_frames + refused, 2_000);
}

/// Two interfaces behind one `Bus`: frames come back with the bus they arrived on.
#[test]
fn two_buses_are_one_node_view() {
    let Some(name) = iface() else { return };
    let other = std::env::var("HIVC_VCAN2").unwrap_or_else(|_| "vcan1".into());
    let Ok(mut b1) = SocketCanBus::open(&other, false, &RxFilter::All) else {
        assert!(
            std::env::var("HIVC_REQUIRE_VCAN").is_err(),
            "{other} is missing"
        );
        println!("NOT RUN: no second interface {other}");
        return;
    };
    let mut b0 = SocketCanBus::open(&name, false, &RxFilter::All).unwrap();
    let mut both =
        SocketCanBuses::open(&[name.clone(), other.clone()], false, &RxFilter::All).unwrap();
    assert_eq!(both.bus_count(), 2);
    assert_eq!(both.describe(), format!("{name},{other}"));
    b1.send(&Frame::classic(0x111, &[1]).unwrap()).unwrap();
    b0.send(&Frame::classic(0x100, &[0]).unwrap()).unwrap();
    let mut got = Vec::new();
    while let Some((bus, f)) = both.recv_until(after_ms(100)).unwrap() {
        got.push((bus, f.frame.id));
    }
    got.sort();
    assert_eq!(got, vec![(0, 0x100), (1, 0x111)]);
    both.send(1, &Frame::classic(0x222, &[2]).unwrap()).unwrap();
    assert_eq!(next(&mut b1, 100).map(|f| f.frame.id), Some(0x222));
    assert_eq!(
        both.send(2, &Frame::classic(1, &[]).unwrap()),
        Err(drivers::TxError::Unsupported)
    );
}
