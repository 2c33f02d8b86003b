//! `hivc-bench eds FILE --node 5 --json` against python-canopen 2.4.1's reading of the same
//! public EDS and DCF files. `tests/data/eds/` holds the files (SOURCES.md: repository, path,
//! commit, licence), python-canopen's dumps of them (made by `dump_od.py`) and NOTES.md, which
//! the reasons below cite with the lines of python-canopen's `objectdictionary/eds.py`.
//!
//! Every object python-canopen has, hivc-bench has, with the same name, object type, data
//! type, access, PDO mapping, default and value; every object hivc-bench has beyond those is
//! explained too. A difference is allowed only where a class below explains it (a
//! python-canopen quirk or a CiA 306 rule), and the number of objects each class explains in
//! each file is pinned: a change in either reading shows. Files hivc-bench cannot use are
//! refused with exit 2 and the file, section, key and why.

use std::collections::BTreeMap;

use serde_json::Value as J;
use sha2::Digest as _;

use crate::common::*;

/// Why hivc-bench and python-canopen may read an object differently.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Class {
    DummyUsage,
    CompactCount,
    CompactName,
    CompactValue,
    CompactMembers,
    DomainObject,
    SignedHex,
    UnknownType,
    BaudrateCase,
}

impl Class {
    /// The reason, with its source.
    fn reason(self) -> &'static str {
        match self {
            Class::DummyUsage => {
                "python-canopen makes each [DummyUsage] DummyNNNN=1 a const VAR at index N (eds.py L105-113, NOTES.md §5); CiA 306 [DummyUsage] only says the data type N may be mapped as a dummy entry: hivc-bench lists N in dummy_usage"
            }
            Class::CompactCount => {
                "sub 0 of a CompactSubObj array: python-canopen names it `Number of entries`, gives it no AccessType (so ODVariable's default `rw`, __init__.py L366) and no default (eds.py L137-139, NOTES.md §4); CiA 306 §4.5.2.3 makes it UNSIGNED8, read-only, = N (lely-core dcf.c: `NrOfObjects`, CO_ACCESS_RO)"
            }
            Class::CompactName => {
                "sub 1 of a CompactSubObj array without a [xxxxName] entry: python-canopen gives it the array's ParameterName (eds.py L141); CiA 306 §4.5.2.3 names sub k `<ParameterName>k` (lely-core dcf.c: \"%s%u\")"
            }
            Class::CompactValue => {
                "python-canopen does not read [xxxxValue] (no branch for it in eds.py L103-177, NOTES.md §4); CiA 306 gives there the values of a CompactSubObj array's members"
            }
            Class::CompactMembers => {
                "python-canopen builds only sub 1 of a CompactSubObj ARRAY (eds.py L141) and none of a RECORD with CompactSubObj (L148-151, NOTES.md §4); CiA 306 §4.5.2.3 stands for subs 1..N (lely-core reads it on a RECORD too, and dcfgen writes PDO mappings so)"
            }
            Class::DomainObject => {
                "ObjectType=0x2: python-canopen holds a DOMAIN object as an ODVariable (eds.py L132-134) and dump_od.py writes `VAR` for every ODVariable; hivc-bench keeps the object type DOMAIN"
            }
            Class::SignedHex => {
                "a signed type's default written in hex: python-canopen takes int(x, 0) with no two's complement (eds.py L236-241; only LowLimit/HighLimit get it, L218-225, NOTES.md §1); the hex is the type's bit pattern, INTEGER16 0xFFFF is -1"
            }
            Class::UnknownType => {
                "a DataType above 0x1B: python-canopen uses DOMAIN 0x000F (eds.py L273-283, NOTES.md §5); hivc-bench keeps the file's code and the value as opaque bytes"
            }
            Class::BaudrateCase => {
                "[DeviceComissioning] BaudRate=: python-canopen's keys are case-sensitive and it reads only `Baudrate` (eds.py L28, L95, NOTES.md §0/§2); CiA 306 keywords are case-insensitive"
            }
        }
    }
}

/// One comparison: the file, the node ID given (none: the file's), the dump, and the number
/// of objects each class explains.
struct Case {
    file: &'static str,
    node: Option<&'static str>,
    expected: &'static str,
    classes: &'static [(Class, usize)],
}

const fn case(
    file: &'static str,
    node: Option<&'static str>,
    expected: &'static str,
    classes: &'static [(Class, usize)],
) -> Case {
    Case {
        file,
        node,
        expected,
        classes,
    }
}

const FIVE: Option<&str> = Some("5");

const CASES: [Case; 15] = [
    // CiA 402 drives, from their vendors: DOMAIN objects, signed hex, CRLF, rww/rwr/wo
    case(
        "maxon-epos2.eds",
        FIVE,
        "maxon-epos2.json",
        &[(Class::DomainObject, 2), (Class::SignedHex, 2)],
    ),
    case(
        "faulhaber-mcbl3006.eds",
        FIVE,
        "faulhaber-mcbl3006.json",
        &[],
    ),
    // not UTF-8 (one cp850 byte in [Comments]); python-canopen's dump decoded as cp850
    case(
        "faulhaber-cc-cp850.eds",
        FIVE,
        "faulhaber-cc-cp850.decoded-cp850.json",
        &[],
    ),
    // CiA 402 DCFs: ParameterValue, `$NodeID + 0x80`, OCTET_STRING, INTEGER32 0x80000001
    case(
        "trinamic-tmcm1240.dcf",
        FIVE,
        "trinamic-tmcm1240.json",
        &[(Class::SignedHex, 2)],
    ),
    case(
        "pilz-prbt.dcf",
        FIVE,
        "pilz-prbt.json",
        &[(Class::DummyUsage, 6)],
    ),
    // CiA 404: [DeviceComissioning], ParameterValue in an EDS, DOMAIN, $NODEID+0x40000180
    case(
        "delmic-focustracker.eds",
        FIVE,
        "delmic-focustracker.json",
        &[(Class::DummyUsage, 7), (Class::BaudrateCase, 1)],
    ),
    case(
        "delmic-focustracker.eds",
        None,
        "delmic-focustracker.nodeid-from-file.json",
        &[(Class::DummyUsage, 7), (Class::BaudrateCase, 1)],
    ),
    // CiA 406 encoder
    case(
        "cia406-sample-encoder.eds",
        FIVE,
        "cia406-sample-encoder.json",
        &[(Class::DummyUsage, 3)],
    ),
    // a dcfgen master DCF: CompactSubObj on ARRAYs and RECORDs, [xxxxValue]
    case(
        "lely-dcfgen-master.dcf",
        FIVE,
        "lely-dcfgen-master.json",
        &[
            (Class::DummyUsage, 7),
            (Class::CompactCount, 18),
            (Class::CompactName, 18),
            (Class::CompactValue, 5),
            (Class::CompactMembers, 2026),
        ],
    ),
    case(
        "lely-dcfgen-master.dcf",
        None,
        "lely-dcfgen-master.nodeid-from-file.json",
        &[
            (Class::DummyUsage, 7),
            (Class::CompactCount, 18),
            (Class::CompactName, 18),
            (Class::CompactValue, 5),
            (Class::CompactMembers, 2026),
        ],
    ),
    case(
        "lely-simple.eds",
        FIVE,
        "lely-simple.json",
        &[
            (Class::DummyUsage, 7),
            (Class::CompactCount, 5),
            (Class::CompactName, 5),
            (Class::CompactValue, 2),
            (Class::CompactMembers, 253),
        ],
    ),
    // python-canopen's own test files: CompactSubObj with [xxxxName], 1280+$NODEID,
    // DataType 0x40; every basic type
    case(
        "python-canopen-sample.eds",
        FIVE,
        "python-canopen-sample.json",
        &[
            (Class::DummyUsage, 1),
            (Class::CompactCount, 2),
            (Class::CompactName, 1),
            (Class::CompactMembers, 23),
            (Class::UnknownType, 1),
        ],
    ),
    case(
        "python-canopen-sample.eds",
        None,
        "python-canopen-sample.nodeid-from-file.json",
        &[
            (Class::DummyUsage, 1),
            (Class::CompactCount, 2),
            (Class::CompactName, 1),
            (Class::CompactMembers, 23),
            (Class::UnknownType, 1),
        ],
    ),
    case(
        "python-canopen-datatypes.eds",
        FIVE,
        "python-canopen-datatypes.json",
        &[(Class::DummyUsage, 6)],
    ),
    // OCTET_STRING in bare hex, DOMAIN, REAL64, INTEGER64, UTF-8 and a TAB in a string
    case(
        "canopennode-demodevice.eds",
        FIVE,
        "canopennode-demodevice.json",
        &[(Class::DummyUsage, 6)],
    ),
];

const DIR: &str = "tests/data/eds";

type Key = (u64, Option<u64>);

fn key(r: &J) -> Key {
    (r["index"].as_u64().unwrap(), r["subindex"].as_u64())
}

fn rows(dump: &J) -> BTreeMap<Key, &J> {
    let entries = dump["entries"].as_array().expect("entries");
    entries.iter().map(|r| (key(r), r)).collect()
}

/// What the two readings say of one file.
struct Readings<'a> {
    py: &'a J,
    ours: &'a J,
    /// The file's text (for the key spelling of BaudRate).
    text: &'a str,
}

const FIELDS: [&str; 8] = [
    "name",
    "object_type",
    "parent_object_type",
    "data_type",
    "access",
    "pdo_mappable",
    "default",
    "value",
];

fn signed_bits(code: u64) -> Option<u32> {
    Some(match code {
        0x2 => 8,
        0x3 => 16,
        0x10 => 24,
        0x4 => 32,
        0x12 => 40,
        0x13 => 48,
        0x14 => 56,
        0x15 => 64,
        _ => return None,
    })
}

/// The class that explains `field` of python-canopen's row `py` against ours, if any.
fn explain(field: &str, py: &J, ours: &J, parent: Option<&J>) -> Option<Class> {
    let compact = parent.is_some_and(|p| p["compact_sub_obj"].is_u64());
    let sub = py["subindex"].as_u64();
    let n = parent.and_then(|p| p["compact_sub_obj"].as_u64());
    match field {
        "name" | "access" | "default" if compact && sub == Some(0) => {
            let ok = py["name"] == "Number of entries"
                && py["access"] == "rw"
                && py["default"].is_null()
                && ours["name"] == "NrOfObjects"
                && ours["access"] == "ro"
                && ours["default"] == n?;
            ok.then_some(Class::CompactCount)
        }
        "name" if compact && sub == Some(1) => {
            let name = parent?["name"].as_str()?;
            (py["name"] == name && ours["name"] == format!("{name}1")).then_some(Class::CompactName)
        }
        "value" if compact && py["value"].is_null() && !ours["value"].is_null() => {
            Some(Class::CompactValue)
        }
        "object_type" => (py["object_type"] == "VAR"
            && ours["object_type"] == "DOMAIN"
            && ours["data_type"] == 15)
            .then_some(Class::DomainObject),
        "data_type" => (py["data_type"] == 15 && ours["data_type"].as_u64()? > 0x1B)
            .then_some(Class::UnknownType),
        "default" | "value" => {
            let bits = signed_bits(ours["data_type"].as_u64()?)?;
            let raw = py[if field == "default" {
                "default_raw"
            } else {
                "value_raw"
            }]
            .as_str()?;
            let hex = raw.trim().to_ascii_lowercase().starts_with("0x");
            let (p, o) = (py[field].as_u64()?, ours[field].as_i64()?);
            (hex && i128::from(p) == i128::from(o) + (1i128 << bits)).then_some(Class::SignedHex)
        }
        _ => None,
    }
}

/// The comparison of one file: how many objects each class explains, and what nothing
/// explains.
fn compare(r: &Readings) -> (BTreeMap<Class, usize>, Vec<String>) {
    let (py, ours) = (rows(r.py), rows(r.ours));
    let mut counts = BTreeMap::new();
    let mut unexplained = Vec::new();
    let dummies = r.ours["dummy_usage"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    for (k, p) in &py {
        let Some(o) = ours.get(k) else {
            let dummy = k.0 <= 7
                && k.1 == Some(0)
                && p["name"] == format!("Dummy{:04}", k.0)
                && p["data_type"] == k.0
                && dummies.contains(&J::from(k.0));
            if dummy {
                *counts.entry(Class::DummyUsage).or_default() += 1;
            } else {
                unexplained.push(format!("{k:?} {}: not in hivc-bench's reading", p["name"]));
            }
            continue;
        };
        let parent = ours.get(&(k.0, None)).copied();
        let fields: &[&str] = if k.1.is_none() { &FIELDS[..2] } else { &FIELDS };
        let mut classes = Vec::new();
        for f in fields {
            if p[*f] == o[*f] {
                continue;
            }
            match explain(f, p, o, parent) {
                Some(c) => classes.push(c),
                None => unexplained.push(format!(
                    "{k:?} {f}: python-canopen {} hivc-bench {}",
                    p[*f], o[*f]
                )),
            }
        }
        classes.sort();
        classes.dedup();
        for c in classes {
            *counts.entry(c).or_default() += 1;
        }
    }
    for (k, o) in &ours {
        if py.contains_key(k) {
            continue;
        }
        let parent = ours.get(&(k.0, None));
        let compact = parent.is_some_and(|p| p["compact_sub_obj"].is_u64());
        let record = parent.is_some_and(|p| p["object_type"] == "RECORD");
        if compact && (k.1 >= Some(2) || record) {
            *counts.entry(Class::CompactMembers).or_default() += 1;
        } else {
            unexplained.push(format!(
                "{k:?} {}: not in python-canopen's reading",
                o["name"]
            ));
        }
    }
    header(r, &mut counts, &mut unexplained);
    (counts, unexplained)
}

/// The node ID and bit rate.
fn header(r: &Readings, counts: &mut BTreeMap<Class, usize>, unexplained: &mut Vec<String>) {
    let py_node = &r.py["od_node_id"];
    if !py_node.is_null() && *py_node != r.ours["node_id"] {
        unexplained.push(format!(
            "node ID: python-canopen {py_node} hivc-bench {}",
            r.ours["node_id"]
        ));
    }
    let ours_rate = r.ours["baudrate_kbit"].as_u64().map(|k| k * 1000);
    let py_rate = r.py["od_bitrate"].as_u64();
    if py_rate != ours_rate {
        let case = py_rate.is_none()
            && r.text.contains("[DeviceComissioning]")
            && r.text.lines().any(|l| l.starts_with("BaudRate="));
        if case {
            *counts.entry(Class::BaudrateCase).or_default() += 1;
        } else {
            unexplained.push(format!(
                "bit rate: python-canopen {py_rate:?} hivc-bench {ours_rate:?}"
            ));
        }
    }
}

/// `hivc-bench eds` on `file` as JSON.
fn ours(file: &str, node: Option<&str>) -> J {
    let path = format!("{DIR}/files/{file}");
    let mut args = vec!["eds", path.as_str(), "--json"];
    if let Some(n) = node {
        args.extend(["--node", n]);
    }
    let o = hivc(&args);
    assert!(
        o.status.success(),
        "{file}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{file}: {e}"))
}

fn expected(name: &str) -> J {
    json(&repo(&format!("{DIR}/expected/{name}")))
}

#[test]
fn every_object_python_canopen_reads_is_read_alike_or_the_difference_is_explained() {
    let mut report = String::new();
    let mut used = std::collections::BTreeSet::new();
    for c in &CASES {
        let bytes = std::fs::read(repo(&format!("{DIR}/files/{}", c.file))).unwrap();
        let py = expected(c.expected);
        assert_eq!(py["error"], J::Null, "{}", c.expected);
        let sha = format!("{:x}", sha2::Sha256::digest(&bytes));
        assert_eq!(
            py["sha256"],
            sha.as_str(),
            "{}: the dump is of another file",
            c.expected
        );
        let ours = ours(c.file, c.node);
        let text = String::from_utf8_lossy(&bytes);
        let (counts, unexplained) = compare(&Readings {
            py: &py,
            ours: &ours,
            text: &text,
        });
        let want: BTreeMap<Class, usize> = c.classes.iter().copied().collect();
        used.extend(want.keys().copied());
        report += &format!("{} ({} rows): {counts:?}\n", c.expected, rows(&py).len());
        assert!(
            unexplained.is_empty(),
            "{} vs {}: {} unexplained differences:\n{}",
            c.file,
            c.expected,
            unexplained.len(),
            unexplained.join("\n")
        );
        assert_eq!(counts, want, "{}: differences by class", c.expected);
    }
    for c in used {
        assert!(!c.reason().is_empty());
        report += &format!("{c:?}: {}\n", c.reason());
    }
    println!("{report}");
}

#[test]
fn the_comparison_finds_a_difference_nothing_explains() {
    let py = expected("python-canopen-datatypes.json");
    let ours = ours("python-canopen-datatypes.eds", FIVE);
    let r = Readings {
        py: &py,
        ours: &ours,
        text: "",
    };
    assert!(compare(&r).1.is_empty());
    for (field, to) in [
        ("default", J::from(57)),
        ("access", J::from("ro")),
        ("name", J::from("x")),
    ] {
        let mut changed = ours.clone();
        let row = changed["entries"]
            .as_array_mut()
            .unwrap()
            .iter_mut()
            .find(|e| e["index"] == 0x2005)
            .unwrap();
        row[field] = to;
        let r = Readings {
            py: &py,
            ours: &changed,
            text: "",
        };
        assert_eq!(compare(&r).1.len(), 1, "{field}");
    }
}

/// `file` with `key=…` in `[section]` set to `value`, written to a temp file.
fn edited(file: &str, section: &str, key: &str, value: &str) -> String {
    let text = std::fs::read_to_string(repo(&format!("{DIR}/files/{file}"))).unwrap();
    let start = text
        .find(&format!("[{section}]"))
        .unwrap_or_else(|| panic!("no [{section}]"));
    let at = start + text[start..].find(&format!("\n{key}=")).unwrap() + 1;
    let end = at + text[at..].find('\n').unwrap();
    let text = format!("{}{key}={value}{}", &text[..at], &text[end..]);
    let p = tmp(&format!("{section}-{key}-{file}"));
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// `hivc-bench eds ARGS` fails with exit 2 and `error: WANT`.
fn refused(args: &[&str], want: &str) {
    let mut all = vec!["eds"];
    all.extend_from_slice(args);
    let o = hivc(&all);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim_end(), format!("error: {want}"), "{args:?}");
    assert!(o.stdout.is_empty());
}

#[test]
fn defaults_out_of_their_types_range_are_refused_with_file_section_and_key() {
    let f = "python-canopen-datatypes.eds";
    for (section, value, why) in [
        ("2005", "300", "300 is out of UNSIGNED8's range 0..=255"),
        ("2006", "-1", "-1 is out of UNSIGNED16's range 0..=65535"),
        (
            "2007",
            "0x100000194",
            "4294967700 is out of UNSIGNED32's range 0..=4294967295",
        ),
        (
            "2002",
            "200",
            "200 is out of INTEGER8's range -128..=127, or 0x0..=0xFF as its bits",
        ),
        ("2001", "2", "2 is out of BOOLEAN's range 0..=1"),
        (
            "2008",
            "0x3F800000",
            "`0x3F800000` is no decimal REAL32 number",
        ),
        (
            "2007",
            "08",
            "`08` is no integer (0x hex, 0 octal, decimal, +/- $NODEID)",
        ),
    ] {
        let p = edited(f, section, "DefaultValue", value);
        refused(
            &[&p, "--node", "5"],
            &format!("{p}: [{section}] DefaultValue: {why}"),
        );
    }
    let p = edited(
        "pilz-prbt.dcf",
        "1400sub1",
        "ParameterValue",
        "$NODEID+0x100000000",
    );
    refused(
        &[&p, "--node", "5"],
        &format!(
            "{p}: [1400sub1] ParameterValue: 4294967301 is out of UNSIGNED32's range 0..=4294967295"
        ),
    );
}

#[test]
fn files_that_are_no_usable_description_are_refused() {
    let d = |f: &str| format!("{DIR}/files/{f}");
    refused(
        &[&d("can2mqtt-esphome.eds"), "--node", "5"],
        &format!(
            "{}: [1008] AccessType: `R` is not ro, wo, rw, rwr, rww or const",
            d("can2mqtt-esphome.eds")
        ),
    );
    refused(
        &[&d("kacanopen-cia301-hashcomments.eds"), "--node", "5"],
        &format!(
            "{}: line 41: `[1003sub01] # repeat until 1003subFE` has text after ]",
            d("kacanopen-cia301-hashcomments.eds")
        ),
    );
    // a DCF whose values use $NODEID, with no node ID given and none in the file
    refused(
        &[&d("pilz-prbt.dcf")],
        &format!(
            "{}: [1014] DefaultValue: `$NodeID + 0x80` needs a node ID: no node ID was given and the file has no [DeviceComissioning] NodeID",
            d("pilz-prbt.dcf")
        ),
    );
    let p = edited(
        "lely-simple.eds",
        "1018",
        "ParameterName",
        "Identity object\n<<<<<<< HEAD",
    );
    refused(
        &[&p],
        &format!("{p}: line 124: `<<<<<<< HEAD` is neither [section], key=value nor a ; comment"),
    );
    let p = edited(
        "lely-simple.eds",
        "1018",
        "ParameterName",
        "Identity object\nObjectType=0x9",
    );
    refused(
        &[&p],
        &format!("{p}: line 125: [1018] ObjectType again (first at line 124)"),
    );
    let p = edited(
        "lely-simple.eds",
        "1018",
        "ParameterName",
        "Identity object\n[1018subX]",
    );
    refused(
        &[&p],
        &format!(
            "{p}: line 124: [1018subX] is no object section (XXXX, XXXXsubNN, XXXXName, XXXXValue, XXXXObjectLinks or XXXXDenotation; hex)"
        ),
    );
}

#[test]
fn the_table_and_the_node_id_argument() {
    let f = format!("{DIR}/files/lely-simple.eds");
    let o = hivc(&["eds", &f, "--node", "5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines[0].starts_with(&format!("{f}: ")), "{}", lines[0]);
    assert!(lines[1].starts_with("index"), "{}", lines[1]);
    let row = |at: &str| {
        let l = lines
            .iter()
            .find(|l| l.starts_with(at))
            .unwrap_or_else(|| panic!("no {at}"));
        l.split_whitespace().collect::<Vec<_>>()
    };
    assert_eq!(
        row("1014:00")[..6],
        ["1014:00", "VAR", "UNSIGNED32", "rw", "-", "0x85"]
    );
    assert_eq!(
        row("1600:00")[..6],
        ["1600:00", "VAR", "UNSIGNED8", "ro", "-", "1"]
    );
    for bad in ["0", "128", "x"] {
        let o = hivc(&["eds", &f, "--node", bad]);
        assert_eq!(o.status.code(), Some(2), "--node {bad}");
    }
}
