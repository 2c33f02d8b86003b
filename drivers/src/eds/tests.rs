use super::*;

const EDS: &str = "[DeviceInfo]\nVendorName=test\nVendorNumber=0x00000ABC\nProductName=probe\nProductNumber=0x408\nRevisionNumber=0x00010002\n\n\
[1000]\nParameterName=Device type\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00000198\nPDOMapping=0\n\n\
[1017]\nParameterName=Producer heartbeat time\nObjectType=0x7\nDataType=0x0006\nAccessType=rw\nDefaultValue=100\n\n\
[1400]\nParameterName=RPDO1 communication\nObjectType=0x9\nSubNumber=2\n\n\
[1400sub1]\nParameterName=COB-ID\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=$NODEID+0x200\n\n\
[1400Sub2]\nParameterName=Transmission type\nObjectType=0x7\nDataType=0x0005\nAccessType=rw\nDefaultValue=1\n\n\
[1008]\nParameterName=Manufacturer device name\nObjectType=0x7\nDataType=0x0009\nAccessType=const\nDefaultValue=probe one\n\n\
[6300]\nParameterName=Spool set-point\nObjectType=0x7\nDataType=0x0003\nAccessType=rww\nDefaultValue=-5\nPDOMapping=1\n";

/// A description with one more section (and its node ID 5).
fn with(section: &str) -> Result<DeviceDescription, EdsError> {
    DeviceDescription::parse(&format!("{EDS}\n{section}"), "t.eds", 5)
}

fn err(section: &str) -> String {
    with(section).unwrap_err().to_string()
}

fn var(dt: &str, default: &str) -> String {
    format!("[2000]\nParameterName=x\nDataType={dt}\nAccessType=rw\nDefaultValue={default}\n")
}

#[test]
fn identity_objects_types_and_node_id_defaults() {
    let d = DeviceDescription::parse(EDS, "t.eds", 0x10).unwrap();
    assert_eq!(
        (d.vendor_id, d.product_code, d.revision),
        (0xABC, 0x408, 0x0001_0002)
    );
    assert_eq!(d.product_name, "probe");
    assert_eq!(d.device_type(), Some(0x198));
    assert_eq!(d.objects[&(0x1400, 1)].default, 0x210u32.to_le_bytes());
    assert_eq!(d.objects[&(0x1400, 2)].default, [1]);
    assert_eq!(d.objects[&(0x1017, 0)].default, 100u16.to_le_bytes());
    assert_eq!(d.objects[&(0x1008, 0)].default, b"probe one");
    assert_eq!(d.objects[&(0x1008, 0)].access, Access::Const);
    let sp = &d.objects[&(0x6300, 0)];
    assert_eq!(
        (sp.data_type, sp.access, sp.pdo_mapping),
        (DataType::Integer16, Access::ReadWriteWrite, true)
    );
    assert!(sp.access.readable() && sp.access.writable());
    assert_eq!(sp.default, (-5i16).to_le_bytes());
    assert!(
        !d.objects.contains_key(&(0x1400, 0)),
        "a record header is no variable"
    );
    assert_eq!(d.containers[&0x1400].object_type, ObjectType::Record);
    assert_eq!(d.containers[&0x1400].name, "RPDO1 communication");
}

#[test]
fn bad_descriptions_name_their_section_and_key() {
    let e = DeviceDescription::parse(
        &EDS.replace("AccessType=rww", "AccessType=maybe"),
        "t.eds",
        1,
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "t.eds: [6300] AccessType: `maybe` is not ro, wo, rw, rwr, rww or const"
    );
    let e = DeviceDescription::parse("[1000]\nDataType=7\n", "x.eds", 1).unwrap_err();
    assert_eq!(e.to_string(), "x.eds: no [DeviceInfo] section");
    assert!(DeviceDescription::parse("[DeviceInfo\nx", "y.eds", 1).is_err());
    assert_eq!(
        err("[2000]\nParameterName=x\nAccessType=rw\n"),
        "t.eds: [2000] DataType: missing"
    );
    assert_eq!(
        err("[2000]\nParameterName=x\nDataType=7\n"),
        "t.eds: [2000] AccessType: missing"
    );
    assert_eq!(
        err("[2000]\nDataType=7\nAccessType=rw\n"),
        "t.eds: [2000] ParameterName: missing"
    );
    assert_eq!(
        err("[2000]\nParameterName=x\nObjectType=0x07 # VAR\nDataType=7\nAccessType=rw\n"),
        "t.eds: [2000] ObjectType: `0x07 # VAR` is not a number"
    );
    assert_eq!(
        err("[2000]\nParameterName=x\nObjectType=0x3\n"),
        "t.eds: [2000] ObjectType: 0x3 is none of 0x0 NULL, 0x2 DOMAIN, 0x5 DEFTYPE, 0x6 DEFSTRUCT, 0x7 VAR, 0x8 ARRAY, 0x9 RECORD"
    );
    assert_eq!(
        err("[2000sub1]\nParameterName=x\nDataType=7\nAccessType=rw\n"),
        "t.eds: [2000sub1] ParameterName: there is no [2000] section"
    );
    assert_eq!(
        err("[1000sub1]\nParameterName=x\nDataType=7\nAccessType=rw\n"),
        "t.eds: [1000sub1] ParameterName: [1000] is a VAR: it has no members"
    );
    assert_eq!(
        err("[1400subX]\nParameterName=x\n"),
        format!(
            "t.eds: line {}: [1400subX] is no object section (XXXX, XXXXsubNN, XXXXName, XXXXValue, XXXXObjectLinks or XXXXDenotation; hex)",
            EDS.lines().count() + 2
        )
    );
}

#[test]
fn the_ini_layer_refuses_what_it_cannot_read_with_the_line() {
    let e = |t: &str| {
        DeviceDescription::parse(t, "c.dcf", 1)
            .unwrap_err()
            .to_string()
    };
    assert_eq!(
        e("[DeviceInfo]\nNrOfRxPDO=4\n<<<<<<< HEAD\nNrOfRxPDO=4\n"),
        "c.dcf: line 3: `<<<<<<< HEAD` is neither [section], key=value nor a ; comment"
    );
    assert_eq!(
        e("[DeviceInfo]\nNrOfRxPDO=4\nNrOfRXPDO=2\n"),
        "c.dcf: line 3: [DeviceInfo] NrOfRXPDO again (first at line 2)"
    );
    assert_eq!(
        e("[DeviceInfo]\n[1003sub01] # repeat until 1003subFE\n"),
        "c.dcf: line 2: `[1003sub01] # repeat until 1003subFE` has text after ]"
    );
}

#[test]
fn complex_and_unknown_types_are_kept_as_their_bytes_with_their_code() {
    let d = with(
        "[2001]\nParameterName=os\nDataType=0x000A\nAccessType=rw\nDefaultValue=C83DBB\n\
[2002]\nParameterName=us\nDataType=0x000B\nAccessType=rw\nDefaultValue=a✓\n\
[2003]\nParameterName=dom\nObjectType=0x2\nDataType=0x000f\nAccessType=rw\nDefaultValue=@ABCD\n\
[2004]\nParameterName=i24\nDataType=0x0010\nAccessType=rw\nDefaultValue=-1\n\
[2005]\nParameterName=u40\nDataType=0x18\nAccessType=rw\nDefaultValue=0x0102030405\n\
[2006]\nParameterName=tod\nDataType=0x000C\nAccessType=rw\nDefaultValue=0\n\
[2007]\nParameterName=complex\nDataType=0x40\nAccessType=rw\nDefaultValue=0x0\n\
[2008]\nParameterName=dom2\nObjectType=0x2\nAccessType=rw\n\
[2009]\nParameterName=td\nDataType=0x000D\nAccessType=rw\nDefaultValue=0x10\n",
    )
    .unwrap();
    let o = |i| &d.objects[&(i, 0)];
    assert_eq!(
        (o(0x2001).data_type.code(), &o(0x2001).default[..]),
        (0x0A, &[0xC8, 0x3D, 0xBB][..])
    );
    assert_eq!(o(0x2002).default, [0x61, 0, 0x13, 0x27]);
    assert_eq!(
        o(0x2002).data_type.decode(&o(0x2002).default),
        Value::Text("a✓".into())
    );
    let dom = o(0x2003);
    assert_eq!(
        (dom.object_type, dom.data_type),
        (ObjectType::Domain, DataType::Domain)
    );
    assert!(
        !dom.default_given && dom.default.is_empty(),
        "not hex: kept as text only"
    );
    assert_eq!(dom.default_text.as_deref(), Some("@ABCD"));
    assert_eq!(o(0x2004).default, [0xFF; 3]);
    assert_eq!(
        o(0x2004).data_type.decode(&o(0x2004).default),
        Value::Signed(-1)
    );
    assert_eq!(o(0x2005).default, [5, 4, 3, 2, 1]);
    assert_eq!(
        (o(0x2006).data_type, o(0x2006).default.len()),
        (DataType::TimeOfDay, 6)
    );
    assert_eq!(o(0x2007).data_type, DataType::Other(0x40));
    assert_eq!(o(0x2007).data_type.code(), 0x40);
    assert_eq!(o(0x2007).data_type.size(), None);
    assert!(!o(0x2007).default_given);
    assert_eq!(
        o(0x2008).data_type,
        DataType::Domain,
        "a DOMAIN object needs no DataType"
    );
    assert_eq!(
        o(0x2009).data_type.decode(&o(0x2009).default),
        Value::Unsigned(16)
    );
    assert_eq!(
        err(&var("0x000A", "XYZ")),
        "t.eds: [2000] DefaultValue: `XYZ` is no OCTET_STRING in hex digits, two per byte"
    );
}

#[test]
fn numbers_bases_node_id_and_ranges() {
    let def = |dt: &str, v: &str| {
        with(&var(dt, v)).unwrap().objects[&(0x2000, 0)]
            .default
            .clone()
    };
    assert_eq!(def("7", "010"), 8u32.to_le_bytes(), "a leading 0 is octal");
    assert_eq!(def("7", "0X1f"), 31u32.to_le_bytes());
    assert_eq!(def("7", "$NODEID+0x180"), 0x185u32.to_le_bytes());
    assert_eq!(def("7", "0x180+$NODEID"), 0x185u32.to_le_bytes());
    assert_eq!(def("7", "$NodeID + 0x80"), 0x85u32.to_le_bytes());
    assert_eq!(def("7", "1280+$nodeid"), 1285u32.to_le_bytes());
    assert_eq!(def("3", "0xFFFF"), (-1i16).to_le_bytes(), "hex is the bits");
    assert_eq!(def("4", "0x80000001"), (-2147483647i32).to_le_bytes());
    assert_eq!(def("2", "-128"), [0x80]);
    assert_eq!(def("7", ""), [0; 4], "no default: zeros");
    assert!(!with(&var("7", "")).unwrap().objects[&(0x2000, 0)].default_given);
    assert_eq!(
        err(&var("0x0005", "300")),
        "t.eds: [2000] DefaultValue: 300 is out of UNSIGNED8's range 0..=255"
    );
    assert_eq!(
        err(&var("0x0007", "0x100000194")),
        "t.eds: [2000] DefaultValue: 4294967700 is out of UNSIGNED32's range 0..=4294967295"
    );
    assert_eq!(
        err(&var("0x0006", "-1")),
        "t.eds: [2000] DefaultValue: -1 is out of UNSIGNED16's range 0..=65535"
    );
    assert_eq!(
        err(&var("0x0003", "40000")),
        "t.eds: [2000] DefaultValue: 40000 is out of INTEGER16's range -32768..=32767, or 0x0..=0xFFFF as its bits"
    );
    assert_eq!(
        err(&var("0x0007", "08")),
        "t.eds: [2000] DefaultValue: `08` is no integer (0x hex, 0 octal, decimal, +/- $NODEID)"
    );
    assert_eq!(
        err(&var("0x0008", "0x3F800000")),
        "t.eds: [2000] DefaultValue: `0x3F800000` is no decimal REAL32 number"
    );
    assert_eq!(
        err(&var("0x0001", "2")),
        "t.eds: [2000] DefaultValue: 2 is out of BOOLEAN's range 0..=1"
    );
    assert_eq!(
        err(&var("0x10000", "0")),
        "t.eds: [2000] DataType: 65536 is over 65535"
    );
}

#[test]
fn object_types_access_types_and_pdo_mapping() {
    let d = with(
        "[2001]\nParameterName=no type given\nDataType=5\nAccessType=RO\n\
[2002]\nParameterName=arr\nObjectType=0x08\nDataType=0x0007\nSubNumber=2\n\
[2002sub0]\nParameterName=n\nDataType=5\nAccessType=Const\nDefaultValue=1\n\
[2002sub1]\nParameterName=a\nDataType=7\nAccessType=rwr\nPDOMapping=0x1\n\
[2003]\nParameterName=int8\nObjectType=0x5\nDataType=0x0007\nAccessType=ro\nDefaultValue=8\n\
[0040]\nParameterName=a struct\nObjectType=0x6\nSubNumber=1\n\
[0040sub0]\nParameterName=n\nDataType=5\nAccessType=ro\nDefaultValue=0\n\
[2004]\nParameterName=nothing\nObjectType=0\n\
[2005]\nParameterName=w\nDataType=5\nAccessType=WO\nPDOMapping=1\n",
    )
    .unwrap();
    let o = |k: (u16, u8)| &d.objects[&k];
    assert!(
        with("[1000ObjectLinks]\nObjectLinks=1\n1=0x1001\n[1F81Denotation]\nNrOfEntries=0\n")
            .is_ok()
    );
    assert_eq!(
        o((0x2001, 0)).object_type,
        ObjectType::Var,
        "ObjectType missing: VAR"
    );
    assert_eq!(o((0x2001, 0)).access, Access::ReadOnly);
    assert_eq!(d.containers[&0x2002].object_type, ObjectType::Array);
    assert_eq!(d.containers[&0x2002].data_type, Some(DataType::Unsigned32));
    assert_eq!(o((0x2002, 0)).access, Access::Const);
    assert_eq!(
        (o((0x2002, 1)).access, o((0x2002, 1)).pdo_mapping),
        (Access::ReadWriteRead, true)
    );
    assert_eq!(o((0x2003, 0)).object_type, ObjectType::DefType);
    assert_eq!(d.containers[&0x0040].object_type, ObjectType::DefStruct);
    assert!(!d.objects.keys().any(|k| k.0 == 0x2004) && !d.containers.contains_key(&0x2004));
    assert_eq!(
        (o((0x2005, 0)).access, o((0x2005, 0)).pdo_mapping),
        (Access::WriteOnly, true)
    );
    assert!(!o((0x2005, 0)).access.readable() && o((0x2005, 0)).access.writable());
    for (a, want) in [
        ("rw", "rw"),
        ("RWW", "rww"),
        ("rwR", "rwr"),
        ("CONST", "const"),
    ] {
        let d = with(&format!(
            "[2000]\nParameterName=x\nDataType=5\nAccessType={a}\n"
        ))
        .unwrap();
        assert_eq!(d.objects[&(0x2000, 0)].access.as_str(), want);
    }
    assert_eq!(
        err("[2000]\nParameterName=x\nDataType=5\nAccessType=R\n"),
        "t.eds: [2000] AccessType: `R` is not ro, wo, rw, rwr, rww or const"
    );
    assert_eq!(
        err("[2000]\nParameterName=x\nDataType=5\nAccessType=rw\nPDOMapping=2\n"),
        "t.eds: [2000] PDOMapping: 2 is over 1"
    );
}

#[test]
fn compact_sub_objects_with_and_without_names_and_values() {
    let d = with(
        "[3004]\nParameterName=Sensor Status\nObjectType=0x8\nDataType=0x0006\nAccessType=ro\nDefaultValue=3\nPDOMapping=1\nCompactSubObj=3\n\
[3004Name]\nNrOfEntries=2\n1=Sensor Status 1\n3=Third\n\
[3004Value]\nNrOfEntries=1\n2=0x10\n\
[1F81]\nParameterName=NMT slave assignment\nObjectType=0x9\nDataType=0x0007\nAccessType=rw\nCompactSubObj=2\nDefaultValue=$NODEID\n",
    )
    .unwrap();
    let o = |k: (u16, u8)| &d.objects[&k];
    let n = o((0x3004, 0));
    assert_eq!(
        (
            n.name.as_str(),
            n.data_type,
            n.access,
            &n.default[..],
            n.pdo_mapping
        ),
        (
            "NrOfObjects",
            DataType::Unsigned8,
            Access::ReadOnly,
            &[3][..],
            false
        )
    );
    let names: Vec<&str> = (1..=3).map(|k| o((0x3004, k)).name.as_str()).collect();
    assert_eq!(names, ["Sensor Status 1", "Sensor Status2", "Third"]);
    for k in 1..=3 {
        let m = o((0x3004, k));
        assert_eq!(
            (m.data_type, m.access, &m.default[..], m.pdo_mapping),
            (DataType::Unsigned16, Access::ReadOnly, &[3, 0][..], true)
        );
    }
    assert_eq!(o((0x3004, 2)).value, Some(vec![0x10, 0]));
    assert_eq!(o((0x3004, 1)).value, None);
    assert!(!d.objects.contains_key(&(0x3004, 4)));
    assert_eq!(d.containers[&0x3004].compact, Some(3));
    assert_eq!(o((0x1F81, 2)).name, "NMT slave assignment2");
    assert_eq!(o((0x1F81, 2)).default, 5u32.to_le_bytes());
    assert_eq!(
        err(
            "[3000]\nParameterName=a\nObjectType=0x8\nDataType=5\nAccessType=ro\nCompactSubObj=2\n[3000Name]\nNrOfEntries=1\n3=x\n"
        ),
        "t.eds: [3000Name] 3: is no sub-index 1..=2 (decimal) of the CompactSubObj array"
    );
    assert_eq!(
        err(
            "[3000]\nParameterName=a\nObjectType=0x8\nDataType=5\nAccessType=ro\nCompactSubObj=2\n[3000Value]\nNrOfEntries=2\n1=1\n"
        ),
        "t.eds: [3000Value] NrOfEntries: says 2, the section lists 1"
    );
    assert_eq!(
        err(
            "[3000]\nParameterName=a\nObjectType=0x8\nDataType=5\nAccessType=ro\nCompactSubObj=2\n[3000Value]\nNrOfEntries=1\n1=256\n"
        ),
        "t.eds: [3000Value] 1: 256 is out of UNSIGNED8's range 0..=255"
    );
    assert_eq!(
        err("[3000]\nParameterName=a\nObjectType=0x8\nSubNumber=1\n[3000Name]\nNrOfEntries=0\n"),
        "t.eds: [3000Name] NrOfEntries: [3000] has no CompactSubObj"
    );
    assert_eq!(
        err(
            "[3000]\nParameterName=a\nObjectType=0x8\nDataType=5\nAccessType=ro\nCompactSubObj=1\n[3000sub1]\nParameterName=b\nDataType=5\nAccessType=ro\n"
        ),
        "t.eds: [3000sub1] ParameterName: [3000] has CompactSubObj: its members are not written out"
    );
}

const DCF: &str = "[DeviceInfo]\nProductName=p\n\
[DeviceComissioning]\nNodeID=0x10\nBaudrate=500\n\
[1017]\nParameterName=hb\nDataType=6\nAccessType=rw\nDefaultValue=0\nParameterValue=100\n\
[1800]\nParameterName=TPDO1\nObjectType=9\n\
[1800sub1]\nParameterName=COB-ID\nDataType=7\nAccessType=rw\nDefaultValue=$NODEID+0x180\nParameterValue=$NODEID+0x80000180\n\
[1400]\nParameterName=RPDO1\nObjectType=9\n\
[1400sub1]\nParameterName=COB-ID\nDataType=7\nAccessType=rw\nDefaultValue=$NODEID+0x200\nParameterValue=\n";

#[test]
fn dcf_values_commissioning_and_the_node_id() {
    let d = DeviceDescription::read(DCF, "d.dcf", None).unwrap();
    assert_eq!(
        (d.node_id_from_file, d.baudrate_kbit, d.node_id),
        (Some(0x10), Some(500), Some(0x10))
    );
    let hb = &d.objects[&(0x1017, 0)];
    assert_eq!(
        (&hb.default[..], hb.value.as_deref()),
        (&[0, 0][..], Some(&[100, 0][..]))
    );
    assert_eq!(d.objects[&(0x1800, 1)].default, 0x190u32.to_le_bytes());
    assert_eq!(
        d.objects[&(0x1400, 1)].value,
        None,
        "an empty ParameterValue is no value"
    );
    let cv = d.configured_values();
    assert_eq!(
        cv,
        [
            ConfiguredValue {
                index: 0x1017,
                sub: 0,
                data_type: DataType::Unsigned16,
                bytes: vec![100, 0]
            },
            ConfiguredValue {
                index: 0x1800,
                sub: 1,
                data_type: DataType::Unsigned32,
                bytes: 0x8000_0190u32.to_le_bytes().to_vec()
            },
        ]
    );
    let d = DeviceDescription::parse(DCF, "d.dcf", 5).unwrap();
    assert_eq!(
        (d.node_id, d.node_id_from_file),
        (Some(5), Some(0x10)),
        "the caller's node ID wins"
    );
    assert_eq!(d.objects[&(0x1800, 1)].default, 0x185u32.to_le_bytes());
    let no_node = DCF.replace("NodeID=0x10\n", "");
    assert_eq!(
        DeviceDescription::read(&no_node, "d.dcf", None)
            .unwrap_err()
            .to_string(),
        "d.dcf: [1400sub1] DefaultValue: `$NODEID+0x200` needs a node ID: no node ID was given and the file has no [DeviceComissioning] NodeID"
    );
    let e = DeviceDescription::read(&DCF.replace("NodeID=0x10", "NodeID=128"), "d.dcf", None);
    assert_eq!(
        e.unwrap_err().to_string(),
        "d.dcf: [DeviceComissioning] NodeID: 128 is over 127"
    );
    assert_eq!(
        DeviceDescription::read(
            &DCF.replace("ParameterValue=100", "ParameterValue=70000"),
            "d.dcf",
            None
        )
        .unwrap_err()
        .to_string(),
        "d.dcf: [1017] ParameterValue: 70000 is out of UNSIGNED16's range 0..=65535"
    );
}

#[test]
fn dummy_usage_lists_types_not_objects() {
    let d = with("[DummyUsage]\nDummy0001=0\nDummy0002=1\nDummy0007=1\n").unwrap();
    assert_eq!(d.dummy_usage, [2, 7]);
    assert!(!d.objects.keys().any(|k| k.0 < 8));
    assert_eq!(
        err("[DummyUsage]\nDummy0002=2\n"),
        "t.eds: [DummyUsage] Dummy0002: 2 is over 1"
    );
}

#[test]
fn a_text_that_is_not_utf8_is_read() {
    let dir = std::env::temp_dir().join(format!("eds-cp850-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("x.eds");
    let mut bytes = b"[Comments]\nLines=1\nLine1=Sch\x94naich\n".to_vec();
    bytes.extend_from_slice(EDS.as_bytes());
    std::fs::write(&p, bytes).unwrap();
    let d = DeviceDescription::from_bytes(&std::fs::read(&p).unwrap(), &p, Some(1)).unwrap();
    assert_eq!(d.device_type(), Some(0x198));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_shipped_descriptions_parse() {
    for f in [
        "valve-amplifier",
        "load-cell",
        "position-sensor",
        "pressure-sensor",
    ] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("../bench-profiles/devices/{f}.eds"));
        let d = DeviceDescription::from_bytes(&std::fs::read(&p).unwrap(), &p, Some(0x20)).unwrap();
        assert!(d.device_type().is_some(), "{f}");
        assert!(d.configured_values().is_empty(), "{f}");
        assert!(d.containers.values().all(|c| c.object_type.has_members()));
    }
}
