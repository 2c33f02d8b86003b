//! The configuration reference's view of the CAN crate's configuration types (`Device`,
//! `NodeIds`, `BusMap`, `Preset`): the CAN crate reads them with serde but carries no schema
//! machinery, so their schema and field documentation live here. A test checks that each
//! mirror has exactly the fields and names its original reads.

use schemars::JsonSchema;

/// One of the bench's devices.
#[allow(dead_code)]
#[derive(JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum DeviceName {
    ValveT,
    ValveD,
    Force,
    PositionT,
    PositionD,
    Supply,
}

/// CANopen node IDs (1..=127).
#[allow(dead_code)]
#[derive(JsonSchema, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeIdsSchema {
    /// The controller's node ID (its heartbeat; the valves consume it).
    pub controller: u8,
    /// Tested valve amplifier (CiA 408).
    pub valve_t: u8,
    /// Disturbance valve amplifier (CiA 408).
    pub valve_d: u8,
    /// Load cell between the rods (CiA 404).
    pub force: u8,
    /// Tested rod position and speed sensor (CiA 406).
    pub position_t: u8,
    /// Disturbance rod position and speed sensor (CiA 406).
    pub position_d: u8,
    /// Supply pressure and chamber pressure unit.
    pub supply: u8,
}

/// Which bus (index into the configured bus list) each device sits on.
#[allow(dead_code)]
#[derive(JsonSchema, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusMapSchema {
    /// Bus of the tested valve amplifier.
    pub valve_t: usize,
    /// Bus of the disturbance valve amplifier.
    pub valve_d: usize,
    /// Bus of the load cell.
    pub force: usize,
    /// Bus of the tested rod's position sensor.
    pub position_t: usize,
    /// Bus of the disturbance rod's position sensor.
    pub position_d: usize,
    /// Bus of the pressure unit.
    pub supply: usize,
}

impl Default for NodeIdsSchema {
    fn default() -> Self {
        let n = drivers::nodes::NodeIds::default();
        Self {
            controller: n.controller,
            valve_t: n.valve_t,
            valve_d: n.valve_d,
            force: n.force,
            position_t: n.position_t,
            position_d: n.position_d,
            supply: n.supply,
        }
    }
}

impl Default for BusMapSchema {
    fn default() -> Self {
        let m = drivers::nodes::BusMap::default();
        Self {
            valve_t: m.valve_t,
            valve_d: m.valve_d,
            force: m.force,
            position_t: m.position_t,
            position_d: m.position_d,
            supply: m.supply,
        }
    }
}

/// The shipped TPDO mappings.
#[allow(dead_code)]
#[derive(JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PresetName {
    /// `drivers/hivc-bench.dbc`: status byte, SYNC echo and the values (bit-identical to the
    /// frames of earlier versions).
    Hivc,
    /// Profile objects only, no SYNC echo: staleness comes from reception timing.
    Cia,
}

/// What a mapped object carries (`drivers::pdo::Quantity`).
#[allow(dead_code)]
#[derive(JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum QuantityName {
    Status,
    SyncEcho,
    SpoolActual,
    PressureA,
    PressureB,
    Force,
    Position,
    Speed,
    SupplyPressure,
    ReturnPressure,
    OilTemperature,
}

#[cfg(test)]
mod tests {
    use super::*;
    use drivers::nodes::{BusMap, Device, NodeIds};
    use drivers::pdo::Preset;

    /// The names a schema lists, as serde would write them.
    fn enum_names<T: JsonSchema>() -> Vec<String> {
        let s = schemars::schema_for!(T);
        let v = serde_json::to_value(&s).unwrap();
        let mut out = Vec::new();
        collect(&v, &mut out);
        out.sort();
        out
    }

    fn collect(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                if let Some(serde_json::Value::Array(a)) = m.get("enum") {
                    out.extend(a.iter().filter_map(|x| x.as_str().map(str::to_string)));
                }
                if let Some(serde_json::Value::String(c)) = m.get("const") {
                    out.push(c.clone());
                }
                m.values().for_each(|x| collect(x, out));
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| collect(x, out)),
            _ => {}
        }
    }

    fn field_names<T: JsonSchema>() -> Vec<String> {
        let v = serde_json::to_value(schemars::schema_for!(T)).unwrap();
        let mut k: Vec<String> = v["properties"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        k.sort();
        k
    }

    fn serde_keys<T: serde::Serialize>(v: &T) -> Vec<String> {
        let mut k: Vec<String> = serde_json::to_value(v)
            .unwrap()
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        k.sort();
        k
    }

    #[test]
    fn the_mirrors_match_what_the_can_crate_reads() {
        let mut devices: Vec<String> = Device::ALL.iter().map(|d| d.name().to_string()).collect();
        devices.sort();
        assert_eq!(enum_names::<DeviceName>(), devices);
        assert_eq!(
            field_names::<NodeIdsSchema>(),
            serde_keys(&NodeIds::default())
        );
        assert_eq!(
            field_names::<BusMapSchema>(),
            serde_keys(&BusMap::default())
        );
        let mut presets: Vec<String> = [Preset::Hivc, Preset::Cia]
            .iter()
            .map(|p| {
                serde_json::to_value(p)
                    .unwrap()
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect();
        presets.sort();
        assert_eq!(enum_names::<PresetName>(), presets);
        use drivers::pdo::Quantity::*;
        let mut q: Vec<String> = [
            Status,
            SyncEcho,
            SpoolActual,
            PressureA,
            PressureB,
            Force,
            Position,
            Speed,
            SupplyPressure,
            ReturnPressure,
            OilTemperature,
        ]
        .iter()
        .map(|p| {
            serde_json::to_value(p)
                .unwrap()
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
        q.sort();
        assert_eq!(enum_names::<QuantityName>(), q);
    }
}
