//! The boot-up of the nodes (CiA 302 style) against the in-process emulator: the configuration
//! written by SDO takes effect in the devices, a refused write, a node without a boot-up
//! message, a missing node, and the CiA layout end to end.

use crate::common::*;

use bench_config::BenchConfig;
use bench_config::RawBench;
use bench_config::faults::{Fault, FaultKind};
use drivers::Bus;
use drivers::canopen::{self, NmtCommand};
use drivers::nodes::Device;
use drivers::pdo::{Kind, MappedObject, PdoLayout, Preset};
use drivers::router::{ControllerRouter, RejectReason, ToController};
use hivc_bench::buses::boot::{self, BootError, ObjectWrite};
use hivc_bench::buses::sim::SimTransport;
use vcan_sim::faults::FaultSchedule;

fn bench(edit: impl FnOnce(&mut RawBench)) -> BenchConfig {
    let mut raw = RawBench::shipped();
    edit(&mut raw);
    raw.validate().unwrap()
}

fn sim(cfg: &BenchConfig, faults: Vec<Fault>) -> SimTransport {
    let emu = vcan_sim::Emulator::new(
        vcan_sim::PlantParams::default(),
        vcan_sim::EmulatorConfig::from_bench(cfg, cfg.bus_count(), true),
        1,
        FaultSchedule { faults },
    );
    SimTransport::new(emu, cfg.bus_count(), false)
}

fn u32_at(tr: &SimTransport, d: Device, index: u16, sub: u8) -> u32 {
    tr.emulator()
        .object_dictionary(d)
        .unsigned(index, sub)
        .unwrap()
}

fn boot_lines(cfg: &BenchConfig, tr: &mut dyn Bus) -> (Result<(), BootError>, Vec<String>) {
    let mut lines = Vec::new();
    let r = boot::boot(cfg, tr, &mut |l| lines.push(l.to_string()), &|| None);
    (r.map(|_| ()), lines)
}

#[test]
fn the_boot_writes_the_bench_configuration_and_the_devices_send_what_is_mapped() {
    let cfg = bench(|r| {
        r.pdo.layout = Preset::Cia;
        r.timeouts.device_heartbeat_period_s = 0.05;
    });
    let mut tr = sim(&cfg, vec![]);
    let (r, lines) = boot_lines(&cfg, &mut tr);
    r.unwrap();
    assert!(lines.is_empty(), "a quick boot says nothing: {lines:?}");
    for d in Device::ALL {
        let want: Vec<u32> = Preset::Cia
            .objects(Kind::of(d))
            .iter()
            .map(|o| o.entry())
            .collect();
        let n = u32_at(&tr, d, 0x1A00, 0) as usize;
        let got: Vec<u32> = (1..=n as u8).map(|k| u32_at(&tr, d, 0x1A00, k)).collect();
        assert_eq!(got, want, "{d:?} mapping");
        assert_eq!(u32_at(&tr, d, 0x1017, 0), 50, "{d:?} heartbeat ms");
        assert_eq!(
            u32_at(&tr, d, 0x1800, 1),
            cfg.nodes().tpdo(d),
            "{d:?} TPDO valid"
        );
        let every = if d == Device::Supply { 10 } else { 1 };
        assert_eq!(u32_at(&tr, d, 0x1800, 2), every, "{d:?} transmission type");
    }
    assert_eq!(u32_at(&tr, Device::ValveT, 0x1016, 1), 1 << 16 | 350);
    assert_eq!(u32_at(&tr, Device::ValveD, 0x1600, 0), 2);
    // the mapping takes effect: the load cell now sends 5 bytes (force, AI status)
    for b in 0..tr.bus_count() {
        tr.send(b, &canopen::nmt_frame(NmtCommand::Start, 0))
            .unwrap();
        tr.send(b, &canopen::sync_frame(1)).unwrap();
    }
    let mut frames = Vec::new();
    while let Ok(Some((_, rx))) = tr.recv_until(0) {
        frames.push(rx.frame);
    }
    let force = frames
        .iter()
        .find(|f| f.id == cfg.nodes().tpdo(Device::Force))
        .expect("a force TPDO");
    assert_eq!(force.len(), 5);
    let cia = ControllerRouter {
        nodes: cfg.nodes(),
        layouts: cfg.tpdo_layouts(),
        spool: Default::default(),
    };
    assert!(matches!(cia.decode(force, 1), Ok(ToController::Force(_))));
    let hivc = ControllerRouter::hivc(cfg.nodes());
    assert_eq!(hivc.decode(force, 1), Err(RejectReason::WrongDlc));
}

#[test]
fn a_refused_write_names_the_node_the_object_and_the_abort_code() {
    let cfg = BenchConfig::shipped();
    let mut tr = sim(&cfg, vec![]);
    boot_lines(&cfg, &mut tr).0.unwrap();
    let wr = |index, sub, data: &[u8], what: &str| ObjectWrite {
        index,
        sub,
        data: data.to_vec(),
        what: what.into(),
    };
    // the mapping of a valid PDO may not change
    let e = boot::write_all(
        &cfg,
        &mut tr,
        Device::Force,
        &[wr(0x1A00, 0, &[0], "mapping cleared")],
    )
    .unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("node 32 (force) refused mapping cleared"),
        "{text}"
    );
    assert!(text.contains("0x1A00:00"), "{text}");
    assert!(text.contains("0x08000022"), "{text}");
    // a load cell cannot send a spool position
    let invalid = (0x8000_0000u32 | 0x1A0).to_le_bytes();
    let list = [
        wr(0x1800, 1, &invalid, "TPDO1 invalid"),
        wr(0x1A00, 0, &[0], "mapping cleared"),
        wr(
            0x1A00,
            1,
            &0x6301_0110u32.to_le_bytes(),
            "TPDO1 mapped object 1 = 6301:01/16",
        ),
    ];
    let e = boot::write_all(&cfg, &mut tr, Device::Force, &list).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("refused TPDO1 mapped object 1 = 6301:01/16"),
        "{text}"
    );
    assert!(
        text.contains("0x06040041 (object cannot be mapped to the PDO)"),
        "{text}"
    );
    // more than 8 bytes
    let list = [
        wr(0x1A00, 1, &0x9130_0120u32.to_le_bytes(), "1"),
        wr(0x1A00, 2, &0x9130_0120u32.to_le_bytes(), "2"),
        wr(0x1A00, 3, &0x2001_0008u32.to_le_bytes(), "3"),
        wr(0x1A00, 0, &[3], "mapping of 3 objects"),
    ];
    let e = boot::write_all(&cfg, &mut tr, Device::Force, &list).unwrap_err();
    assert!(e.to_string().contains("0x06040042"), "{e}");
}

#[test]
fn a_node_without_a_boot_up_message_is_reset_on_its_own_then_boots() {
    let cfg = bench(|r| r.devices.boot_timeout_s = 0.05);
    let quiet = Fault {
        kind: FaultKind::NoBootUp,
        device: Some(Device::Force),
        at_s: 0.0,
        duration_s: None,
        value: None,
    };
    let mut tr = sim(&cfg, vec![quiet]);
    let (r, lines) = boot_lines(&cfg, &mut tr);
    r.unwrap();
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(
        lines[0].contains("node 32 (force) on bus 0: no boot-up message within 0.05 s; NMT reset-node sent (1 of 2)"),
        "{lines:?}"
    );
    // the boot configured it after the reset
    assert_eq!(u32_at(&tr, Device::Force, 0x1800, 1), 0x1A0);
    // without resets allowed, the same node is refused with a hint
    let cfg = bench(|r| {
        r.devices.boot_timeout_s = 0.05;
        r.devices.boot_resets = 0;
    });
    let mut tr = sim(&cfg, vec![quiet]);
    let e = boot_lines(&cfg, &mut tr).0.unwrap_err();
    assert!(
        matches!(
            e,
            BootError::NoBootUp {
                node: 32,
                resets: 0,
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("is it powered, on that bus, with node ID 32"),
        "{e}"
    );
}

fn silent() -> drivers::mem_bus::SilentBuses {
    drivers::mem_bus::SilentBuses { buses: 2 }
}

#[test]
fn a_missing_bench_is_waited_for_with_progress_lines_then_refused() {
    let cfg = bench(|r| {
        r.devices.boot_timeout_s = 0.6;
        r.devices.boot_resets = 1;
        r.devices.per_node.insert(
            "supply".into(),
            bench_config::NodeTimeouts {
                sdo_timeout_s: None,
                boot_timeout_s: Some(5.0),
            },
        );
    });
    let (r, lines) = boot_lines(&cfg, &mut silent());
    let e = r.unwrap_err();
    assert!(
        matches!(
            e,
            BootError::NoBootUp {
                node: 16,
                resets: 1,
                ..
            }
        ),
        "{e}"
    );
    let all = lines.join("\n");
    assert!(
        all.contains("node 16 (valve_t) on bus 0: waiting for its boot-up message or heartbeat (1.0 s of 0.6 s)")
            || all.contains("node 64 (supply) on bus 1: waiting for its boot-up message or heartbeat (1.0 s of 5 s)"),
        "{all}"
    );
    assert!(all.contains("node 16 (valve_t) on bus 0: no boot-up message within 0.6 s; NMT reset-node sent (1 of 1)"), "{all}");
    assert!(
        !all.contains("node 64 (supply) on bus 1: no boot-up"),
        "its own, longer timeout: {all}"
    );
}

#[test]
fn the_cia_layout_logs_the_same_bits_as_the_dbc_layout() {
    let profile = r#"name = "layouts"
[[runs]]
disturbance = { type = "sine", amplitude_mm = 2.0, frequency_hz = 2.0, cycles = 2 }
mode = "compound"
"#;
    let cia = bench_with("cia", &[("layout = \"hivc\"", "layout = \"cia\"")]);
    let (o1, a) = run_profile("layout-hivc", profile, &[]);
    let (o2, b) = run_profile("layout-cia", profile, &["--bench", cia.to_str().unwrap()]);
    assert!(
        o1.status.success() && o2.status.success(),
        "{}",
        String::from_utf8_lossy(&o2.stderr)
    );
    let (ca, cb) = (csvs(&a), csvs(&b));
    assert_eq!(ca.len(), 1);
    assert_eq!(
        std::fs::read(&ca[0]).unwrap(),
        std::fs::read(&cb[0]).unwrap()
    );
    let s = json(&b.join("summary.json"));
    assert_eq!(s["runs"][0]["loop"]["rejected_frames"]["stale_sync"], 0);
}

/// `check` with `bench`: refused as bad input (exit 2); its error text.
fn check_refused(bench: &std::path::Path) -> String {
    let o = hivc(&[
        "check",
        "bench-profiles/smoke.toml",
        "--bench",
        bench.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{err}");
    err
}

#[test]
fn a_mapping_the_controller_cannot_use_is_refused_by_check() {
    let bad = bench_with(
        "badmap",
        &[(
            "layout = \"hivc\"",
            "tpdo = { force = [\"2001:00/8\"], valve_t = [\"6301:01/16\", \"9130:01/32\"] }",
        )],
    );
    let err = check_refused(&bad);
    assert!(err.contains("pdo.tpdo.force"), "{err}");
    assert!(err.contains("the mapping carries no Force"), "{err}");
    assert!(err.contains("pdo.tpdo.valve_t"), "{err}");
    assert!(
        err.contains("9130:01/32: this device cannot map that object"),
        "{err}"
    );
    // per-node timeouts: known devices, finite, in range
    let bad = bench_with(
        "badnode",
        &[(
            "layout = \"hivc\"",
            "layout = \"hivc\"\n\n[devices]\nboot_timeout_s = -1\nper_node = { pump = { boot_timeout_s = 3.0 }, force = { sdo_timeout_s = inf } }",
        )],
    );
    let err = check_refused(&bad);
    assert!(err.contains("devices.boot_timeout_s"), "{err}");
    assert!(err.contains("`pump` is not a device"), "{err}");
    assert!(
        err.contains("devices.per_node.force.sdo_timeout_s"),
        "{err}"
    );
    // an explicit mapping in another order is fine and used
    let l = PdoLayout::build(
        Kind::LoadCell,
        &[
            MappedObject::parse("6150:01/8").unwrap(),
            MappedObject::parse("9130:01/32").unwrap(),
        ],
        true,
    )
    .unwrap();
    assert_eq!(l.dlc(), 5);
}

#[test]
fn a_signal_during_a_long_boot_up_wait_stops_it_at_once() {
    let cfg = bench(|r| r.devices.boot_timeout_s = 30.0);
    let t0 = std::time::Instant::now();
    let stop = || (t0.elapsed().as_millis() > 200).then_some(2);
    let e = boot::boot(&cfg, &mut silent(), &mut |_| {}, &stop).unwrap_err();
    assert_eq!(e, BootError::Stopped { signal: 2 });
    assert!(t0.elapsed().as_secs_f64() < 2.0, "{:?}", t0.elapsed());
    assert!(e.to_string().contains("nothing moved"));
}

/// CiA 301 devices answer SDO only in pre-operational and operational; every run ends with
/// NMT stop. The next campaign's identity check and boot must first bring them back (a
/// second campaign against one long-running bench, or a `run` after `tare`).
#[test]
fn a_bench_left_stopped_by_the_last_run_is_checked_and_booted_again() {
    let cfg = BenchConfig::shipped();
    let mut tr = sim(&cfg, vec![]);
    boot_lines(&cfg, &mut tr).0.unwrap();
    for b in 0..tr.bus_count() {
        tr.send(b, &canopen::nmt_frame(NmtCommand::Stop, 0))
            .unwrap();
    }
    while let Ok(Some(_)) = tr.recv_until(0) {}
    hivc_bench::buses::devices::verify(&cfg, &mut tr).unwrap();
    boot_lines(&cfg, &mut tr).0.unwrap();
}

/// What the boot writes that a vendor's device needs: the SYNC counter (0x1019), the valve's
/// device and control mode (0x6042 = 1, 0x6043 = 2), every unused PDO invalid (the valve's
/// shipped TPDO2), the bench file's own `devices.sdo` writes read back; the valve's spool
/// reference read from 0x6311.
#[test]
fn the_boot_writes_what_vendors_devices_need_and_reads_the_spool_scaling() {
    let cfg = bench(|r| {
        r.devices.sdo.insert(
            "position_t".into(),
            vec![bench_config::boot::RawSdoWrite {
                index: 0x6200,
                sub: 0,
                data_type: bench_config::boot::SdoType::U16,
                value: toml::Value::Integer(0),
            }],
        );
    });
    let mut tr = sim(&cfg, vec![]);
    assert_eq!(
        u32_at(&tr, Device::ValveT, 0x1801, 1),
        0x280 + 16,
        "shipped valid"
    );
    let report = boot::boot(&cfg, &mut tr, &mut |_| {}, &|| None).unwrap();
    for d in Device::ALL {
        assert_eq!(u32_at(&tr, d, 0x1019, 0), 240, "{d:?}");
    }
    for v in [Device::ValveT, Device::ValveD] {
        assert_eq!(u32_at(&tr, v, 0x6042, 0), 1);
        assert_eq!(u32_at(&tr, v, 0x6043, 0), 2);
        assert_ne!(u32_at(&tr, v, 0x1801, 1) & 0x8000_0000, 0, "TPDO2 invalid");
    }
    assert_eq!(report.spool[0].reference, 16384);
    assert_eq!(report.spool_unit_prefix[0], Some((0, 0)));
    // an object the device does not have is refused with the device's own abort and text
    let cfg = bench(|r| {
        r.devices.sdo.insert(
            "force".into(),
            vec![bench_config::boot::RawSdoWrite {
                index: 0x6200,
                sub: 0,
                data_type: bench_config::boot::SdoType::U16,
                value: toml::Value::Integer(1),
            }],
        );
    });
    let mut tr = sim(&cfg, vec![]);
    let e = boot_lines(&cfg, &mut tr).0.unwrap_err().to_string();
    assert!(
        e.contains("node 32 (force) refused devices.sdo 0x6200:00"),
        "{e}"
    );
    assert!(e.contains("0x06020000 (object does not exist"), "{e}");
}

/// A DCF (the valve's EDS with `ParameterValue`s, as a configuration tool writes it): its
/// value of a writable profile object is written at boot, before the bench's own; its values
/// of objects the bench configures itself (a PDO's COB-ID) and of a read-only object are not.
#[test]
fn a_dcf_configures_its_values_and_leaves_the_benchs_own_to_the_bench() {
    let eds = std::fs::read_to_string("bench-profiles/devices/valve-amplifier.eds").unwrap();
    let with = |text: &str, section: &str, value: &str| {
        let head = format!("[{section}]\n");
        let at = text.find(&head).unwrap() + head.len();
        format!("{}ParameterValue={value}\n{}", &text[..at], &text[at..])
    };
    let dcf = with(&eds, "6314sub1", "0x0123");
    let dcf = with(&dcf, "1800sub1", "0x00000555");
    let dcf = with(&dcf, "6301sub1", "0x0042");
    let dir = tmp("boot-dcf");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("valve_t.dcf");
    std::fs::write(&path, dcf).unwrap();
    let cfg = bench(|r| {
        r.devices.eds.insert("valve_t".into(), path.clone());
    });
    let mut tr = sim(&cfg, vec![]);
    assert_eq!(u32_at(&tr, Device::ValveT, 0x6314, 1), 0);
    let (r, lines) = boot_lines(&cfg, &mut tr);
    r.unwrap();
    assert_eq!(u32_at(&tr, Device::ValveT, 0x6314, 1), 0x0123, "{lines:?}");
    assert_eq!(
        u32_at(&tr, Device::ValveT, 0x1800, 1),
        0x190,
        "the bench's TPDO"
    );
    assert_eq!(
        u32_at(&tr, Device::ValveT, 0x6301, 1),
        0,
        "read-only: not written"
    );
    assert_eq!(
        u32_at(&tr, Device::ValveD, 0x6314, 1),
        0,
        "the other valve has no DCF"
    );
}
