//! `hivc-bench devices` (issue #14, first part) on the in-process emulator: every configured
//! node answers SDO uploads from its object dictionary, built from the shipped EDS files.

mod common;

use common::*;

#[test]
fn every_node_reports_its_profile_identity_and_mapping() {
    let o = hivc(&["devices"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let lines: Vec<&str> = out.lines().skip(1).collect();
    assert_eq!(lines.len(), 6, "{out}");
    for (name, node, profile, product, mapping) in [
        (
            "valve_t",
            16,
            "CiA 408",
            "0x00000408",
            "6041:00/16 6301:01/16",
        ),
        (
            "valve_d",
            17,
            "CiA 408",
            "0x00000408",
            "6041:00/16 6301:01/16",
        ),
        ("force", 32, "CiA 404", "0x00000404", "7130:01/16"),
        (
            "position_t",
            48,
            "CiA 406",
            "0x00000406",
            "6004:00/32 6030:01/16",
        ),
        (
            "position_d",
            49,
            "CiA 406",
            "0x00000406",
            "6004:00/32 6030:01/16",
        ),
        ("supply", 64, "CiA 404", "0x00004041", "7130:01/16"),
    ] {
        let l = lines
            .iter()
            .find(|l| l.starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("{name} missing:\n{out}"));
        assert!(l.contains(&format!(" {node} ")), "{l}");
        assert!(
            l.contains(profile) && l.contains(product) && l.contains(mapping),
            "{l}"
        );
        assert!(
            l.contains("0x00000ABC") && l.contains("PreOperational"),
            "{l}"
        );
        // serial numbers are per node ($NODEID in the EDS)
        assert!(
            l.contains(&format!(
                "0x{:08X}",
                node as u32
                    + match profile {
                        "CiA 408" => 0x1001,
                        "CiA 406" => 0x4001,
                        _ if name == "force" => 0x2001,
                        _ => 0x3001,
                    }
            )),
            "{l}"
        );
    }
}

#[test]
fn a_bad_timeout_is_refused() {
    for t in ["0", "60001", "x"] {
        let o = hivc(&["devices", "--sdo-timeout-ms", t]);
        assert_eq!(o.status.code(), Some(2), "{t}");
    }
}
