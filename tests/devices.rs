//! `hivc-bench devices` (issue #14, first part) on the in-process emulator: every configured
//! node answers SDO uploads from its object dictionary, built from the shipped EDS files.

use crate::common::*;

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
            "2001:00/8 2002:00/8 6301:01/16 2200:01/16 2200:02/16",
        ),
        (
            "valve_d",
            17,
            "CiA 408",
            "0x00000408",
            "2001:00/8 2002:00/8 6301:01/16 2200:01/16 2200:02/16",
        ),
        (
            "force",
            32,
            "CiA 404",
            "0x00000404",
            "9130:01/32 2001:00/8 2002:00/8",
        ),
        (
            "position_t",
            48,
            "CiA 406",
            "0x00000406",
            "6004:00/32 6030:01/16 2001:00/8 2002:00/8",
        ),
        (
            "position_d",
            49,
            "CiA 406",
            "0x00000406",
            "6004:00/32 6030:01/16 2001:00/8 2002:00/8",
        ),
        (
            "supply",
            64,
            "CiA 404",
            "0x00004041",
            "2200:01/16 2200:02/16 2200:03/16 2001:00/8 2002:00/8",
        ),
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
            &format!(
                "[devices]\neds = {{ valve_t = \"{}\" }}\n\n[caps]",
                repo("bench-profiles/devices/load-cell.eds").display()
            ),
        )],
    );
    let (o, out) = run_profile("dev-mismatch", RUN, &["--bench", bench.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bench-profiles/devices/load-cell.eds describes"),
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

/// `hivc-bench dbc` moves every node-based COB-ID to the configured node IDs; cantools reads
/// the result and finds the messages where the bench will send them.
#[test]
fn the_dbc_follows_the_configured_node_ids_and_cantools_reads_it() {
    let bench = bench_with(
        "dbc",
        &[
            ("force = 32", "force = 35"),
            ("valve_t = 16", "valve_t = 20"),
        ],
    );
    let out = tmp("nodes.dbc");
    let _ = std::fs::remove_file(&out);
    let o = dbc_to(&bench, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let py = format!(
        "import cantools\ndb = cantools.database.load_file('{}')\nfor n in ['ValveT_Status', 'ValveT_Command', 'ForceSensor_Sample', 'ForceSensor_Heartbeat', 'ValveD_Status', 'SYNC']:\n    print(n, db.get_message_by_name(n).frame_id)\n",
        out.display()
    );
    let text = python(&py);
    for (name, id) in [
        ("ValveT_Status", 0x180 + 20),
        ("ValveT_Command", 0x200 + 20),
        ("ForceSensor_Sample", 0x180 + 35),
        ("ForceSensor_Heartbeat", 0x700 + 35),
        ("ValveD_Status", 0x180 + 17),
        ("SYNC", 0x80),
    ] {
        assert!(text.contains(&format!("{name} {id}\n")), "{name}: {text}");
    }
    // the first write says what it wrote; an existing file is not overwritten, and the
    // refusal says how to replace it; --replace does, atomically
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.starts_with("wrote ") && said.contains("messages"),
        "{said}"
    );
    let before = std::fs::read(&out).unwrap();
    let again = dbc_to(&bench, &out);
    assert_eq!(again.status.code(), Some(2));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("already exists") && err.contains("--replace"),
        "{err}"
    );
    std::fs::write(&out, "stale").unwrap();
    let replaced = hivc(&[
        "dbc",
        "--bench",
        bench.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--replace",
    ]);
    assert!(
        replaced.status.success(),
        "{}",
        String::from_utf8_lossy(&replaced.stderr)
    );
    assert!(String::from_utf8_lossy(&replaced.stdout).starts_with("replaced "));
    assert_eq!(
        std::fs::read(&out).unwrap(),
        before,
        "the map again, not the stale text"
    );
}

/// With the CiA layout the DBC carries the mapped TPDOs (no SYNC echo, 16-bit status word),
/// and cantools decodes a frame the Rust codec encodes in that layout.
#[test]
fn the_dbc_follows_the_pdo_mapping_and_cantools_decodes_it() {
    use drivers::devices::ForceSample;
    let bench = bench_with("dbc-cia", &[("layout = \"hivc\"", "layout = \"cia\"")]);
    let out = tmp("cia.dbc");
    let _ = std::fs::remove_file(&out);
    let o = dbc_to(&bench, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = bench_config::BenchConfig::load(&bench).unwrap();
    let l = cfg.tpdo_layouts()[2];
    let f = ForceSample {
        force_n: -1234.56,
        status: 1,
        sync: None,
    }
    .encode(&l, 0x1A0)
    .unwrap();
    let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
    let py = format!(
        "import cantools\ndb = cantools.database.load_file('{}')\nm = db.get_message_by_name('ForceSensor_Sample')\nprint(m.length, sorted(s.name for s in m.signals))\nprint(db.get_message_by_name('ValveT_Status').length, [s.name for s in db.get_message_by_name('ValveT_Status').signals])\nprint(m.decode(bytes.fromhex('{hex}')))\n",
        out.display()
    );
    let text = python(&py);
    assert!(text.contains("5 ['Force', 'Status']"), "{text}");
    assert!(
        text.contains("8 ['StatusWord', 'SpoolActual', 'PressureA', 'PressureB']"),
        "{text}"
    );
    assert!(text.contains("'Force': -1234.56"), "{text}");
    assert!(text.contains("'Status': 1"), "{text}");
}

/// Runs a python script (cantools) and gives its stdout; its failure fails the test.
fn python(script: &str) -> String {
    let r = std::process::Command::new("python3")
        .args(["-c", script])
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "cantools: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    String::from_utf8_lossy(&r.stdout).into_owned()
}

/// `hivc-bench dbc --bench BENCH --out OUT`.
fn dbc_to(bench: &std::path::Path, out: &std::path::Path) -> std::process::Output {
    hivc(&[
        "dbc",
        "--bench",
        bench.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}
