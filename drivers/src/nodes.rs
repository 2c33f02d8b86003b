//! Node IDs and the bus each device sits on: configuration, with the CAN map's defaults.

use serde::{Deserialize, Serialize};

use crate::canopen::{COB_EMCY, COB_HEARTBEAT, COB_RPDO1, COB_SYNC, COB_TPDO1};

/// The bench's devices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Device {
    ValveT,
    ValveD,
    Force,
    PositionT,
    PositionD,
    Supply,
}

impl Device {
    /// How many devices the bench has.
    pub const COUNT: usize = 6;

    /// Every device, in a fixed order (index = `as usize`).
    pub const ALL: [Device; Device::COUNT] = [
        Device::ValveT,
        Device::ValveD,
        Device::Force,
        Device::PositionT,
        Device::PositionD,
        Device::Supply,
    ];

    /// A short name for logs and screens.
    pub fn name(self) -> &'static str {
        match self {
            Device::ValveT => "valve_t",
            Device::ValveD => "valve_d",
            Device::Force => "force",
            Device::PositionT => "position_t",
            Device::PositionD => "position_d",
            Device::Supply => "supply",
        }
    }
}

/// One value per device, indexed by the device (or its place in `Device::ALL`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PerDevice<T>(pub [T; Device::COUNT]);

impl<T: Copy> PerDevice<T> {
    /// `v` for every device.
    pub const fn splat(v: T) -> Self {
        Self([v; Device::COUNT])
    }
}

impl<T> PerDevice<T> {
    /// `f(d)` for every device `d`.
    pub fn from_fn(f: impl FnMut(Device) -> T) -> Self {
        Self(Device::ALL.map(f))
    }

    /// `f` of every device's value.
    pub fn map<U>(self, f: impl FnMut(T) -> U) -> PerDevice<U> {
        PerDevice(self.0.map(f))
    }
}

impl<T> IntoIterator for PerDevice<T> {
    type Item = T;
    type IntoIter = std::array::IntoIter<T, { Device::COUNT }>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.into_iter()
    }
}

impl<'a, T> IntoIterator for &'a PerDevice<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl<T> std::ops::Deref for PerDevice<T> {
    type Target = [T; Device::COUNT];
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl<T> std::ops::DerefMut for PerDevice<T> {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

impl<T> std::ops::Index<Device> for PerDevice<T> {
    type Output = T;
    fn index(&self, d: Device) -> &T {
        &self.0[d as usize]
    }
}

impl<T> std::ops::IndexMut<Device> for PerDevice<T> {
    fn index_mut(&mut self, d: Device) -> &mut T {
        &mut self.0[d as usize]
    }
}

impl<T> std::ops::Index<usize> for PerDevice<T> {
    type Output = T;
    fn index(&self, i: usize) -> &T {
        &self.0[i]
    }
}

impl<T> std::ops::IndexMut<usize> for PerDevice<T> {
    fn index_mut(&mut self, i: usize) -> &mut T {
        &mut self.0[i]
    }
}

/// A node ID that cannot be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NodeIdError {
    #[error("node ID {0} is outside 1..=127")]
    OutOfRange(u8),
    #[error("node ID {0} is used twice")]
    Twice(u8),
}

/// CANopen node IDs (1..=127).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeIds {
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

impl Default for NodeIds {
    /// The IDs the DBC's COB-IDs are written for.
    fn default() -> Self {
        Self {
            controller: 0x01,
            valve_t: 0x10,
            valve_d: 0x11,
            force: 0x20,
            position_t: 0x30,
            position_d: 0x31,
            supply: 0x40,
        }
    }
}

impl NodeIds {
    /// The node ID of `dev`.
    pub fn of(&self, dev: Device) -> u8 {
        match dev {
            Device::ValveT => self.valve_t,
            Device::ValveD => self.valve_d,
            Device::Force => self.force,
            Device::PositionT => self.position_t,
            Device::PositionD => self.position_d,
            Device::Supply => self.supply,
        }
    }

    /// Problems with the IDs: out of range or used twice.
    pub fn validate(&self) -> Result<(), NodeIdError> {
        let all = [
            self.controller,
            self.valve_t,
            self.valve_d,
            self.force,
            self.position_t,
            self.position_d,
            self.supply,
        ];
        for (i, &a) in all.iter().enumerate() {
            if !(1..=127).contains(&a) {
                return Err(NodeIdError::OutOfRange(a));
            }
            if all[..i].contains(&a) {
                return Err(NodeIdError::Twice(a));
            }
        }
        Ok(())
    }

    /// The TPDO1 COB-ID of a device.
    pub fn tpdo(&self, dev: Device) -> u32 {
        COB_TPDO1 + self.of(dev) as u32
    }

    /// The RPDO1 COB-ID of a valve.
    pub fn rpdo(&self, dev: Device) -> u32 {
        COB_RPDO1 + self.of(dev) as u32
    }

    /// The heartbeat COB-ID of a device.
    pub fn heartbeat(&self, dev: Device) -> u32 {
        COB_HEARTBEAT + self.of(dev) as u32
    }

    /// The EMCY COB-ID of a device.
    pub fn emcy(&self, dev: Device) -> u32 {
        COB_EMCY + self.of(dev) as u32
    }

    /// The controller's kernel filter as CANopen function ranges (EMCY, TPDO1, heartbeat of
    /// any node): frames of unknown nodes in these ranges reach the router and are counted.
    pub fn controller_rx_masks() -> Vec<(u32, u32)> {
        vec![
            (COB_EMCY, 0x780),
            (COB_TPDO1, 0x780),
            (COB_HEARTBEAT, 0x780),
            // SDO answers, for the boot-up before a run
            (crate::sdo::SDO_TX_BASE, 0x780),
        ]
    }

    /// Every ID the devices must receive (for the emulator's kernel filters): NMT, SYNC,
    /// the valves' RPDOs, the controller's heartbeat and each device's SDO requests.
    pub fn device_rx_ids(&self) -> Vec<u32> {
        let mut ids = vec![
            0,
            COB_SYNC,
            self.rpdo(Device::ValveT),
            self.rpdo(Device::ValveD),
            COB_HEARTBEAT + self.controller as u32,
        ];
        ids.extend(Device::ALL.map(|d| crate::sdo::SDO_RX_BASE + self.of(d) as u32));
        ids
    }
}

/// Which bus (index into the configured bus list) each device sits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusMap {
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

impl Default for BusMap {
    /// One bus per cylinder: the tested side (valve, position, force) on bus 0, the disturbance
    /// side and the supply unit on bus 1.
    fn default() -> Self {
        Self {
            valve_t: 0,
            valve_d: 1,
            force: 0,
            position_t: 0,
            position_d: 1,
            supply: 1,
        }
    }
}

impl BusMap {
    /// Everything on one bus.
    pub const SINGLE: BusMap = BusMap {
        valve_t: 0,
        valve_d: 0,
        force: 0,
        position_t: 0,
        position_d: 0,
        supply: 0,
    };

    /// The bus of `dev`.
    pub fn of(&self, dev: Device) -> usize {
        match dev {
            Device::ValveT => self.valve_t,
            Device::ValveD => self.valve_d,
            Device::Force => self.force,
            Device::PositionT => self.position_t,
            Device::PositionD => self.position_d,
            Device::Supply => self.supply,
        }
    }

    /// How many buses the map uses.
    pub fn bus_count(&self) -> usize {
        Device::ALL.iter().map(|&d| self.of(d)).max().unwrap_or(0) + 1
    }

    /// The map folded onto `n` buses (a device on a missing bus goes to bus 0).
    pub fn fit(&self, n: usize) -> BusMap {
        let f = |b: usize| if b < n { b } else { 0 };
        BusMap {
            valve_t: f(self.valve_t),
            valve_d: f(self.valve_d),
            force: f(self.force),
            position_t: f(self.position_t),
            position_d: f(self.position_d),
            supply: f(self.supply),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_ids_match_the_dbc() {
        use crate::can_map::msg;
        let n = NodeIds::default();
        assert_eq!(n.tpdo(Device::ValveT), msg::valve_t_status::ID);
        assert_eq!(n.tpdo(Device::ValveD), msg::valve_d_status::ID);
        assert_eq!(n.rpdo(Device::ValveD), msg::valve_d_command::ID);
        assert_eq!(n.tpdo(Device::Force), msg::force_sensor_sample::ID);
        assert_eq!(n.tpdo(Device::PositionD), msg::position_d_sample::ID);
        assert_eq!(n.tpdo(Device::Supply), msg::supply_unit_sample::ID);
        assert_eq!(n.heartbeat(Device::Supply), msg::supply_unit_heartbeat::ID);
        assert_eq!(n.emcy(Device::Force), msg::force_sensor_emcy::ID);
        assert_eq!(
            COB_HEARTBEAT + n.controller as u32,
            msg::controller_heartbeat::ID
        );
    }

    #[test]
    fn duplicate_or_invalid_ids_are_refused() {
        let mut n = NodeIds::default();
        assert!(n.validate().is_ok());
        n.force = n.valve_t;
        assert_eq!(
            n.validate().unwrap_err().to_string(),
            "node ID 16 is used twice"
        );
        n.force = 0;
        assert_eq!(n.validate().unwrap_err(), NodeIdError::OutOfRange(0));
    }

    #[test]
    fn bus_maps_fold_onto_fewer_buses() {
        assert_eq!(BusMap::default().bus_count(), 2);
        assert_eq!(BusMap::default().fit(1), BusMap::SINGLE);
    }
}
