//! An independent check of our SDO server: python-canopen (another CANopen stack) is the
//! client. `python_canopen_sdo.py` runs `canopen.RemoteNode` over a python-can bus of its own
//! whose frames are lines on its stdin/stdout; this test relays every request into
//! `SdoServer::on_frame` over a small dictionary and writes the answers back, then checks what
//! python-canopen got and what landed in the dictionary.
//!
//! Needs `pip install canopen`. Without it the test says SKIPPED on stderr and passes, unless
//! HIVC_REQUIRE_CANOPEN=1, when it fails.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};

use drivers::Frame;
use drivers::sdo::{AbortCode, Dictionary, SDO_RX_BASE, SDO_TX_BASE, SdoServer};

const NODE: u8 = 5;
const NAME: &[u8] = b"HIVC load cell, emulated (python-canopen reads this in segments)";

/// Read-only 0x1000 and 0x1008, read-write 0x1017 and 0x2000..=0x20FF, nothing else.
struct Od(BTreeMap<(u16, u8), Vec<u8>>);

impl Dictionary for Od {
    fn read(&self, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode> {
        if let Some(v) = self.0.get(&(index, sub)) {
            return Ok(v.clone());
        }
        if self.0.keys().any(|&(i, _)| i == index) {
            Err(AbortCode::NO_SUBINDEX)
        } else {
            Err(AbortCode::NO_OBJECT)
        }
    }
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        match index {
            0x1000 | 0x1008 => Err(AbortCode::READ_ONLY),
            0x1017 | 0x2000..=0x20FF => {
                self.0.insert((index, sub), data.to_vec());
                Ok(())
            }
            _ => Err(AbortCode::NO_OBJECT),
        }
    }
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// python-canopen can be imported (else the reason).
fn python_canopen() -> Result<(), String> {
    match Command::new("python3")
        .args(["-c", "import can, canopen"])
        .output()
    {
        Ok(o) if o.status.success() => Ok(()),
        // the last line says why (ModuleNotFoundError: No module named 'canopen')
        Ok(o) => Err(String::from_utf8_lossy(&o.stderr)
            .lines()
            .rfind(|l| !l.trim().is_empty())
            .unwrap_or("python3 -c 'import can, canopen' failed")
            .to_string()),
        Err(e) => Err(format!("python3: {e}")),
    }
}

/// What the script printed and the frames that went each way.
struct Run {
    results: BTreeMap<String, String>,
    requests: Vec<Frame>,
    answers: Vec<Frame>,
    od: Od,
    stderr: String,
}

/// Runs the script with `SdoServer` answering its frames until it ends.
fn run() -> Run {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python_canopen_sdo.py");
    let mut child = Command::new("python3")
        .arg(script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 starts");
    let mut stdin = child.stdin.take().unwrap();
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let mut stderr_pipe = child.stderr.take().unwrap();
    let stderr = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr_pipe.read_to_string(&mut s);
        s
    });
    let mut od = Od(BTreeMap::from([
        ((0x1000, 0), 0x0001_0194u32.to_le_bytes().to_vec()),
        ((0x1008, 0), NAME.to_vec()),
        ((0x1017, 0), vec![0, 0]),
    ]));
    let mut server = SdoServer::new(NODE);
    let (mut results, mut requests, mut answers) = (BTreeMap::new(), vec![], vec![]);
    for line in stdout.lines() {
        let line = line.expect("the script's output is text");
        let mut words = line.splitn(3, ' ');
        match (words.next(), words.next(), words.next()) {
            (Some("FRAME"), Some(id), data) => {
                let id = u32::from_str_radix(id, 16).expect("a hex COB-ID");
                let bytes: Vec<u8> = (0..data.unwrap_or("").len() / 2)
                    .map(|i| u8::from_str_radix(&data.unwrap()[2 * i..2 * i + 2], 16).unwrap())
                    .collect();
                let f = Frame::classic(id, &bytes).expect("a classic frame");
                requests.push(f);
                if let Some(a) = server.on_frame(&f, &mut od) {
                    answers.push(a);
                    writeln!(stdin, "FRAME {:03X} {}", a.id, hex(a.data())).unwrap();
                    stdin.flush().unwrap();
                }
            }
            (Some("RESULT"), Some(name), what) => {
                results.insert(name.to_string(), what.unwrap_or("").to_string());
            }
            _ => {}
        }
    }
    drop(stdin);
    let status = child.wait().unwrap();
    let stderr = stderr.join().unwrap();
    assert!(status.success(), "the script failed: {status}\n{stderr}");
    Run {
        results,
        requests,
        answers,
        od,
        stderr,
    }
}

/// The first request of `index` with command specifier `ccs` (its command byte).
fn initiate(requests: &[Frame], ccs: u8, index: u16) -> Option<u8> {
    requests
        .iter()
        .filter(|f| f.id == SDO_RX_BASE + NODE as u32)
        .find(|f| f.data()[0] >> 5 == ccs && f.data()[1..3] == index.to_le_bytes())
        .map(|f| f.data()[0])
}

#[test]
fn python_canopen_reads_and_writes_our_sdo_server() {
    if let Err(why) = python_canopen() {
        let required = std::env::var("HIVC_REQUIRE_CANOPEN").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "HIVC_REQUIRE_CANOPEN=1 but python-canopen is missing (pip install canopen): {why}"
        );
        // straight to stderr: the test harness captures eprintln! of a passing test
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED python_canopen_reads_and_writes_our_sdo_server: python-canopen is missing \
             (pip install canopen; HIVC_REQUIRE_CANOPEN=1 makes this a failure): {why}"
        );
        return;
    }
    let Run {
        results,
        requests,
        answers,
        od,
        stderr,
    } = run();
    let r = |name: &str| {
        results
            .get(name)
            .unwrap_or_else(|| panic!("no result for {name}: {results:?}\n{stderr}"))
            .as_str()
    };
    // expedited upload and download
    assert_eq!(
        r("upload_1000"),
        format!("data {}", hex(&0x0001_0194u32.to_le_bytes()))
    );
    assert_eq!(r("download_1017"), "ok");
    assert_eq!(od.0[&(0x1017, 0)], [100, 0]);
    assert_eq!(
        initiate(&requests, 1, 0x1017),
        Some(0x2B),
        "expedited, s = 1, n = 2"
    );
    // segmented upload of a VISIBLE_STRING longer than 4 bytes
    assert_eq!(r("upload_1008"), format!("data {}", hex(NAME)));
    assert!(
        answers
            .iter()
            .any(|a| a.id == SDO_TX_BASE + NODE as u32 && a.data()[..4] == [0x41, 0x08, 0x10, 0])
    );
    // segmented downloads: open('wb', size=None) sends s = 0, with a size s = 1
    let long: Vec<u8> = (0x20..0x20 + 30).collect();
    assert_eq!(r("open_wb_unsized"), "ok");
    assert_eq!(initiate(&requests, 1, 0x2001), Some(0x20), "e = 0, s = 0");
    assert_eq!(od.0[&(0x2001, 0)], long);
    assert_eq!(r("open_wb_sized"), "ok");
    assert_eq!(initiate(&requests, 1, 0x2002), Some(0x21), "e = 0, s = 1");
    assert_eq!(od.0[&(0x2002, 0)], long);
    // 20 bytes indicated, 10 sent: our abort reaches python-canopen with its code
    assert_eq!(r("open_wb_short"), "SdoAbortedError 0x06070010");
    assert!(!od.0.contains_key(&(0x2003, 0)));
    // refusals come back as SdoAbortedError with our codes
    assert_eq!(r("missing"), "SdoAbortedError 0x06020000");
    assert_eq!(r("missing_sub"), "SdoAbortedError 0x06090011");
    assert_eq!(r("read_only"), "SdoAbortedError 0x06010002");
    // block transfer: python-canopen uses it only when asked (open(block_transfer=True));
    // our server does not support it and aborts the initiate with 0x05040001; python-canopen
    // does not fall back to a segmented transfer, it raises SdoAbortedError with that code
    assert_eq!(r("block_upload"), "SdoAbortedError 0x05040001");
    assert_eq!(
        initiate(&requests, 5, 0x1008),
        Some(0xA4),
        "block upload, CRC asked"
    );
    assert_eq!(r("block_download"), "SdoAbortedError 0x05040001");
    assert_eq!(
        initiate(&requests, 6, 0x2004),
        Some(0xC6),
        "block download, CRC, s = 1"
    );
    assert!(!od.0.contains_key(&(0x2004, 0)));
    assert_eq!(r("upload_1008_again"), format!("data {}", hex(NAME)));
    assert_eq!(results.len(), 12, "{results:?}");
}
