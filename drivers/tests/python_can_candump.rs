//! An independent check of the candump log reader: python-can (another CAN stack) writes a
//! log of frames of every kind with its `CanutilsLogWriter` and reads it back with its own
//! `CanutilsLogReader`; what it reads is what `drivers::candump::parse` reads from the same
//! bytes (remote and error frames are left out by ours, with their reasons). Skipped when
//! python-can is not installed (it comes with python-canopen), unless HIVC_REQUIRE_CANOPEN=1.

use std::process::Command;

const SCRIPT: &str = r#"
import random, sys, can
random.seed(7)
path = sys.argv[1]
w = can.CanutilsLogWriter(path, channel="can0")
t = 1436509052.0
for i in range(400):
    t += random.random() * 0.01
    kind = random.choice(["std", "ext", "fd", "fdbrs", "remote", "error", "empty"])
    ext = kind == "ext" or (kind in ("fd", "remote") and random.random() < 0.3)
    ident = random.randrange(1 << 29) if ext else random.randrange(1 << 11)
    if kind in ("fd", "fdbrs"):
        n = random.choice([0, 1, 5, 8, 12, 16, 20, 24, 32, 48, 64])
    elif kind == "empty":
        n = 0
    else:
        n = random.randrange(9)
    data = bytes(random.randrange(256) for _ in range(n))
    m = can.Message(timestamp=t, arbitration_id=ident, is_extended_id=ext,
                    is_remote_frame=kind == "remote", is_error_frame=kind == "error",
                    dlc=n, data=None if kind in ("remote", "error") else data,
                    is_fd=kind in ("fd", "fdbrs"), bitrate_switch=kind == "fdbrs",
                    channel="can0" if random.random() < 0.5 else "can1")
    w.channel = m.channel
    w.on_message_received(m)
w.stop()
for m in can.CanutilsLogReader(path):
    kind = "error" if m.is_error_frame else "remote" if m.is_remote_frame else "data"
    print(kind, m.channel, round(m.timestamp * 1e6), m.arbitration_id, int(m.is_extended_id),
          int(m.is_fd), int(m.bitrate_switch), m.data.hex() if kind == "data" else "-")
"#;

#[test]
fn python_can_reads_the_same_frames_from_the_same_log() {
    let path = std::env::temp_dir().join(format!("hivc-pycan-{}.log", std::process::id()));
    let o = match Command::new("python3")
        .arg("-c")
        .arg(SCRIPT)
        .arg(&path)
        .output()
    {
        Ok(o) => o,
        Err(e) => return skip(&format!("python3: {e}")),
    };
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        if err.contains("No module named 'can'") {
            return skip("python-can is not installed (pip install canopen)");
        }
        panic!("python-can: {err}");
    }
    let theirs = String::from_utf8_lossy(&o.stdout).to_string();
    let bytes = std::fs::read(&path).unwrap();
    let ours = drivers::candump::parse(&bytes);
    let mut frames = ours.frames.iter();
    let (mut data, mut remote, mut error) = (0, 0, 0);
    for line in theirs.lines() {
        let w: Vec<&str> = line.split(' ').collect();
        match w[0] {
            "remote" => remote += 1,
            "error" => error += 1,
            _ => {
                data += 1;
                let f = frames
                    .next()
                    .expect("python-can read more frames than we did");
                let us = format!(
                    "{} {} {} {} {} {} {}",
                    ours.ifaces[f.iface as usize],
                    f.t_ns / 1000,
                    f.frame.id,
                    u8::from(f.frame.extended),
                    u8::from(f.frame.fd),
                    u8::from(f.frame.brs),
                    f.frame
                        .data()
                        .iter()
                        .map(|b| format!("{b:02x}"))
                        .collect::<String>()
                );
                assert_eq!(us, w[1..].join(" "), "line {}", f.line);
            }
        }
    }
    assert!(frames.next().is_none(), "we read frames python-can did not");
    assert!(
        data > 200 && remote > 20 && error > 20,
        "{data} {remote} {error}"
    );
    let skipped = |r| {
        ours.skipped
            .iter()
            .find(|s| s.reason == r)
            .map_or(0, |s| s.count)
    };
    assert_eq!(skipped(drivers::candump::LineError::Remote), remote);
    assert_eq!(skipped(drivers::candump::LineError::ErrorFrame), error);
    assert_eq!(ours.skipped_lines(), remote + error);
    let _ = std::fs::remove_file(&path);
}

fn skip(why: &str) {
    assert!(
        std::env::var_os("HIVC_REQUIRE_CANOPEN").is_none(),
        "HIVC_REQUIRE_CANOPEN=1 and {why}"
    );
    eprintln!("skipped: {why}");
}
