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

const RUN: &str = "name = \"dev\"\n[[runs]]\ndisturbance = { type = \"step\", amplitude_mm = 1.0, at_s = 0.1, hold_s = 0.2 }\nmode = \"none\"\n";

/// Before a campaign every node must be the device its EDS describes: the load cell's EDS
/// named for the tested valve is refused with both identities, and nothing is written.
#[test]
fn a_device_that_is_not_its_eds_is_refused_before_anything_moves() {
    let bench = bench_with(
        "dev-mismatch",
        &[(
            "[caps]",
            "[devices]\neds = { valve_t = \"bench-profiles/devices/load-cell.eds\" }\n\n[caps]",
        )],
    );
    let (o, out) = run_profile("dev-mismatch", RUN, &["--bench", bench.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "node 16 (valve_t) is not the device bench-profiles/devices/load-cell.eds describes"
        ),
        "{err}"
    );
    assert!(
        err.contains("the device: device type 0x00000198 (CiA 408 fluid power)"),
        "{err}"
    );
    assert!(
        err.contains("expected:   device type 0x00000194 (CiA 404 measuring device)"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    // a serial number the device does not have
    let bench = bench_with(
        "dev-serial",
        &[("[caps]", "[devices]\nserial = { force = 7 }\n\n[caps]")],
    );
    let (o, _) = run_profile("dev-serial", RUN, &["--bench", bench.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("serial 0x00002021") && err.contains("serial 0x00000007"),
        "{err}"
    );
}

#[test]
fn a_missing_or_unknown_eds_is_bad_input_for_check_and_run() {
    let bench = bench_with(
        "dev-noeds",
        &[(
            "[caps]",
            "[devices]\neds = { force = \"nowhere/cell.eds\" }\n\n[caps]",
        )],
    );
    let b = bench.to_str().unwrap();
    let (o, _) = run_profile("dev-noeds", RUN, &["--bench", b]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere/cell.eds"));
    let prof = tmp("dev-noeds-check.toml");
    std::fs::write(&prof, RUN).unwrap();
    let o = hivc(&["check", prof.to_str().unwrap(), "--bench", b]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere/cell.eds"));
    let bench = bench_with(
        "dev-unknown",
        &[("[caps]", "[devices]\nserial = { pump = 1 }\n\n[caps]")],
    );
    let o = hivc(&[
        "check",
        prof.to_str().unwrap(),
        "--bench",
        bench.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("`pump` is not a device"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
