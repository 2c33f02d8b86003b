//! `sdo read|write` and `nmt` on the in-process bench: values named and typed from the
//! device's EDS, the CiA 301 abort codes and timeouts in the boot's words, values encoded as
//! CiA 301 stores them (little-endian), bad input refused before anything is sent.

use crate::common::*;

fn run(args: &[&str]) -> (Option<i32>, String, String) {
    let o = hivc(args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

#[test]
fn sdo_reads_and_writes_objects_and_says_why_it_cannot() {
    // CiA 408 (valves): the device type's low word is the profile number, 408 = 0x198
    let (code, out, _) = run(&["sdo", "read", "valve_t", "0x1000", "0"]);
    assert_eq!(code, Some(0));
    assert_eq!(
        out,
        "node 16 (valve_t) 0x1000:00: Device type = 408 (0x198) [UNSIGNED32, 4 bytes]\n"
    );
    // a number that is a configured device's node is that device; a string is text
    let (_, out, _) = run(&["sdo", "read", "32", "0x1008", "0"]);
    assert!(
        out.starts_with("node 32 (force) 0x1008:00: Manufacturer device name = \""),
        "{out}"
    );
    assert!(out.contains("[VISIBLE_STRING,"), "{out}");
    // a write: UNSIGNED16 250 is stored as FA 00
    let (code, out, _) = run(&["sdo", "write", "force", "0x1017", "0", "250"]);
    assert_eq!(code, Some(0));
    assert!(
        out.contains("wrote 250 (UNSIGNED16, 2 bytes: FA 00)"),
        "{out}"
    );
    let (code, out, _) = run(&["sdo", "write", "16", "0x2000", "1", "-2", "--type", "i32"]);
    assert_eq!(code, Some(1), "the valve has no 0x2000: {out}");
    // the device's refusal, with CiA 301's meaning of its abort code
    let (code, _, err) = run(&["sdo", "read", "valve_t", "0x9999", "0"]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("SDO abort 0x06020000 (object does not exist in the object dictionary)"),
        "{err}"
    );
    // nobody there: the timeout, as the boot says it
    let (code, _, err) = run(&["sdo", "read", "99", "0x1000", "0", "--sdo-timeout-ms", "20"]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("node 99: SDO upload of 0x1000:00: no answer within 20 ms"),
        "{err}"
    );
    // bad input: exit 2, with what is wanted
    for (args, says) in [
        (
            vec!["sdo", "write", "force", "0x1017", "0", "70000"],
            "70000 is out of UNSIGNED16's range 0..=65535",
        ),
        (
            vec!["sdo", "write", "16", "0x2345", "0", "5"],
            "not in the device's EDS; give its type with --type",
        ),
        (
            vec!["sdo", "write", "16", "0x2345", "0", "5", "--type", "u33"],
            "--type u33: u8, u16",
        ),
        (
            vec!["sdo", "read", "nope", "1", "0"],
            "a number 1..=127 or one of valve_t",
        ),
        (
            vec!["sdo", "read", "0", "0x1000", "0"],
            "SDO needs one node",
        ),
        (
            vec!["sdo", "read", "valve_t", "0x10000", "0"],
            "index `0x10000`: need 0..=65535",
        ),
        (
            vec!["sdo", "read", "valve_t", "0x1000", "256"],
            "sub-index `256`: need 0..=255",
        ),
    ] {
        let (code, _, err) = run(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn nmt_commands_change_the_states_the_heartbeats_report() {
    let (code, out, _) = run(&["nmt", "stop"]);
    assert_eq!(code, Some(0));
    assert!(out.starts_with("sent nmt stop to every node\n"), "{out}");
    for node in [16, 17, 32, 48, 49] {
        assert!(out.contains(&format!("node {node}: stopped")), "{out}");
    }
    let (_, out, _) = run(&["nmt", "start", "valve_t"]);
    assert!(
        out.contains("sent nmt start to node 16") && out.contains("node 16: operational"),
        "{out}"
    );
    assert!(!out.contains("node 17"), "only the node asked: {out}");
}
