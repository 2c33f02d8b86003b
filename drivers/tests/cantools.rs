//! The DBC loads in cantools (python) and cantools decodes the frames the Rust side encodes.
//! Needs `pip install cantools`; without it the test fails and says so.

use std::io::Write;
use std::process::{Command, Stdio};

use drivers::can_map::MESSAGES;

#[test]
fn cantools_decodes_what_rust_encodes() {
    let dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/hivc-bench.dbc");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/cantools_check.py");
    let mut lines = String::new();
    for spec in MESSAGES {
        for t in [0.0, 0.13, 0.5, 0.77, 1.0] {
            let mut data = vec![0u8; spec.dlc as usize];
            let mut signals = Vec::new();
            for sig in spec.signals {
                let value = sig.min + t * (sig.max - sig.min);
                sig.encode(&mut data, value).unwrap();
                signals.push(format!(
                    "\"{}\": {:?}",
                    sig.name,
                    sig.decode(&data).unwrap()
                ));
            }
            let hex: String = data.iter().map(|b| format!("{b:02x}")).collect();
            lines.push_str(&format!(
                "{{\"id\": {}, \"data\": \"{hex}\", \"signals\": {{{}}}}}\n",
                spec.id,
                signals.join(", ")
            ));
        }
    }
    let mut child = Command::new("python3")
        .arg(script)
        .arg(dbc)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 must be installed for the cantools check");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(lines.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "cantools check failed (is cantools installed? `pip install cantools`)\n{stdout}\n{stderr}"
    );
    println!("{stdout}");
    assert!(stdout.contains("0 mismatches"));
}
