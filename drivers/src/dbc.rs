//! The CAN map as a DBC for the configured bench: the shipped DBC's COB-IDs moved to the
//! configured node IDs, TPDOs as the bench maps them, and each message's owner.

use crate::nodes::{Device, NodeIds, PerDevice};
use crate::pdo::PdoLayout;

/// Who sends a message of the CAN map: the controller or one of the devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owner {
    Controller,
    Device(Device),
}

/// The owner of a DBC message is the prefix of its name (`ValveT_Status` → ValveT); none for
/// the bus-wide ones (NMT, SYNC).
pub fn owner_of(message: &str) -> Option<Owner> {
    Some(Owner::Device(match message.split('_').next()? {
        "Controller" => return Some(Owner::Controller),
        "ValveT" => Device::ValveT,
        "ValveD" => Device::ValveD,
        "ForceSensor" => Device::Force,
        "PositionT" => Device::PositionT,
        "PositionD" => Device::PositionD,
        "SupplyUnit" => Device::Supply,
        _ => return None,
    }))
}

/// The CAN map for `nodes`: the DBC's COB-IDs are written for the default node IDs; every
/// node-based ID (EMCY 0x080, TPDO1 0x180, RPDO1 0x200, heartbeat 0x700 + node) is moved to
/// the configured node, in `BO_`, `CM_ BO_`, `CM_ SG_` and `VAL_` lines alike. NMT and SYNC
/// stay. The owner of a message is the prefix of its name (`ValveT_Status` → ValveT).
pub fn dbc_for(nodes: &NodeIds) -> String {
    let d = NodeIds::default();
    let owner = |name: &str| -> Option<(u8, u8)> {
        match owner_of(name)? {
            Owner::Controller => Some((d.controller, nodes.controller)),
            Owner::Device(dev) => Some((d.of(dev), nodes.of(dev))),
        }
    };
    let mut moved: std::collections::BTreeMap<u32, u32> = Default::default();
    for line in crate::DBC_TEXT.lines() {
        let mut t = line.split_whitespace();
        if t.next() != Some("BO_") {
            continue;
        }
        let (Some(id), Some(name)) = (t.next().and_then(|v| v.parse::<u32>().ok()), t.next())
        else {
            continue;
        };
        let name = name.trim_end_matches(':');
        if let Some((old, new)) = owner(name).filter(|_| id != 0 && id != 0x80) {
            moved.insert(id, id - old as u32 + new as u32);
        }
    }
    let re_id = |prefix: &str, line: &str| -> Option<String> {
        let rest = line.strip_prefix(prefix)?;
        let (num, tail) = rest.split_once(' ')?;
        let id: u32 = num.parse().ok()?;
        Some(format!(
            "{prefix}{} {tail}",
            moved.get(&id).copied().unwrap_or(id)
        ))
    };
    let mut out = String::new();
    for line in crate::DBC_TEXT.lines() {
        let l = ["BO_ ", "CM_ BO_ ", "CM_ SG_ ", "VAL_ "]
            .iter()
            .find_map(|p| re_id(p, line))
            .unwrap_or_else(|| line.to_string());
        out.push_str(&l);
        out.push('\n');
    }
    out
}

/// `dbc_for` with each device's TPDO as `layouts` maps it (`Device::ALL` order): a TPDO whose
/// layout is not the DBC's gets its length and signals from the layout, and comments on
/// signals it no longer has are dropped.
pub fn dbc_with_layouts(nodes: &NodeIds, layouts: &PerDevice<PdoLayout>) -> String {
    let text = dbc_for(nodes);
    let mut out = String::new();
    let mut skipping = false;
    let changed = |id: u32| {
        Device::ALL
            .iter()
            .position(|&d| nodes.tpdo(d) == id)
            .filter(|&i| layouts[i] != PdoLayout::hivc(Device::ALL[i]))
    };
    for line in text.lines() {
        let mut t = line.split_whitespace();
        let head = (t.next(), t.next().and_then(|v| v.parse::<u32>().ok()));
        if skipping {
            if line.starts_with(" SG_") {
                continue;
            }
            skipping = false;
        }
        match head {
            (Some("BO_"), Some(id)) if let Some(i) = changed(id) => {
                let name = t.next().unwrap_or("X:");
                let _dlc = t.next();
                let owner = t.next().unwrap_or("Vector__XXX");
                out += &format!("BO_ {id} {name} {} {owner}\n", layouts[i].dlc());
                for f in layouts[i].fields() {
                    let s = &f.spec;
                    out += &format!(
                        " SG_ {} : {}|{}@1{} ({},{}) [{}|{}] \"{}\" Controller\n",
                        s.name,
                        s.start_bit,
                        s.size,
                        if s.signed { '-' } else { '+' },
                        s.factor,
                        s.offset,
                        s.min,
                        s.max,
                        s.unit
                    );
                }
                skipping = true;
                continue;
            }
            (Some("CM_"), _) => {
                let mut c = line.split_whitespace().skip(1);
                if let (Some("SG_"), Some(id), Some(sig)) =
                    (c.next(), c.next().and_then(|v| v.parse().ok()), c.next())
                    && let Some(i) = changed(id)
                    && !layouts[i].fields().any(|f| f.spec.name == sig)
                {
                    continue;
                }
            }
            _ => {}
        }
        out += line;
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod dbc_tests {
    use super::*;

    #[test]
    fn the_default_nodes_give_the_shipped_dbc_and_others_move_their_ids() {
        assert_eq!(
            dbc_for(&NodeIds::default()).trim_end(),
            crate::DBC_TEXT.trim_end()
        );
        let n = NodeIds {
            controller: 0x05,
            valve_t: 0x21,
            valve_d: 0x22,
            force: 0x23,
            position_t: 0x24,
            position_d: 0x25,
            supply: 0x26,
        };
        let t = dbc_for(&n);
        assert!(
            t.contains(&format!("BO_ {} ValveT_Status:", 0x180 + 0x21)),
            "{t}"
        );
        assert!(
            t.contains(&format!("BO_ {} ValveT_Command:", 0x200 + 0x21)),
            "{t}"
        );
        assert!(t.contains(&format!("BO_ {} SupplyUnit_Sample:", 0x180 + 0x26)));
        assert!(t.contains(&format!("BO_ {} ForceSensor_EMCY:", 0x80 + 0x23)));
        assert!(t.contains(&format!("BO_ {} Controller_Heartbeat:", 0x700 + 0x05)));
        assert!(t.contains(&format!("VAL_ {} NmtState", 0x700 + 0x05)));
        assert!(t.contains(&format!("CM_ SG_ {} SyncEcho", 0x180 + 0x21)));
        assert!(t.contains("BO_ 0 NMT_Command:") && t.contains("BO_ 128 SYNC:"));
    }
}
