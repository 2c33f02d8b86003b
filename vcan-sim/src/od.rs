//! Each emulated device's object dictionary, built from its shipped EDS file
//! (`bench-profiles/devices/`), and served over SDO (`drivers::sdo::SdoServer`): values
//! start at the EDS defaults, reads and writes obey the access type and the data size.

use std::collections::BTreeMap;

use drivers::eds::{DeviceDescription, ObjectDesc};
use drivers::nodes::Device;
use drivers::sdo::{AbortCode, Dictionary};

/// The EDS text of each kind of emulated device.
pub fn eds_text(d: Device) -> (&'static str, &'static str) {
    match d {
        Device::ValveT | Device::ValveD => (
            "valve-amplifier.eds",
            include_str!("../../bench-profiles/devices/valve-amplifier.eds"),
        ),
        Device::Force => (
            "load-cell.eds",
            include_str!("../../bench-profiles/devices/load-cell.eds"),
        ),
        Device::PositionT | Device::PositionD => (
            "position-sensor.eds",
            include_str!("../../bench-profiles/devices/position-sensor.eds"),
        ),
        Device::Supply => (
            "pressure-sensor.eds",
            include_str!("../../bench-profiles/devices/pressure-sensor.eds"),
        ),
    }
}

/// One device's objects and their current values.
#[derive(Debug, Clone)]
pub struct ObjectDictionary {
    objects: BTreeMap<(u16, u8), (ObjectDesc, Vec<u8>)>,
}

impl ObjectDictionary {
    /// The dictionary of device `d` at `node`, from its shipped EDS.
    pub fn for_device(d: Device, node: u8) -> Self {
        let (file, text) = eds_text(d);
        let desc = DeviceDescription::parse(text, file, node)
            .unwrap_or_else(|e| panic!("the shipped {file} is broken: {e}"));
        Self::from_description(&desc)
    }

    pub fn from_description(desc: &DeviceDescription) -> Self {
        Self {
            objects: desc
                .objects
                .iter()
                .map(|(k, o)| (*k, (o.clone(), o.default.clone())))
                .collect(),
        }
    }

    /// The current value of `index:sub` (none if the object does not exist).
    pub fn value(&self, index: u16, sub: u8) -> Option<&[u8]> {
        self.objects.get(&(index, sub)).map(|(_, v)| v.as_slice())
    }

    /// Sets a value from the device side (a measurement), whatever its access type.
    pub fn set(&mut self, index: u16, sub: u8, v: &[u8]) {
        if let Some((_, val)) = self.objects.get_mut(&(index, sub)) {
            *val = v.to_vec();
        }
    }
}

impl Dictionary for ObjectDictionary {
    fn read(&self, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode> {
        let Some((o, v)) = self.objects.get(&(index, sub)) else {
            return Err(if self.objects.keys().any(|k| k.0 == index) {
                AbortCode::NO_SUBINDEX
            } else {
                AbortCode::NO_OBJECT
            });
        };
        if !o.access.readable() {
            return Err(AbortCode::WRITE_ONLY);
        }
        Ok(v.clone())
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        let has_index = self.objects.keys().any(|k| k.0 == index);
        let Some((o, v)) = self.objects.get_mut(&(index, sub)) else {
            return Err(if has_index {
                AbortCode::NO_SUBINDEX
            } else {
                AbortCode::NO_OBJECT
            });
        };
        if !o.access.writable() {
            return Err(AbortCode::READ_ONLY);
        }
        if o.data_type.size().is_some_and(|n| n != data.len()) {
            return Err(AbortCode::LENGTH_MISMATCH);
        }
        *v = data.to_vec();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_eds_parses_with_its_identity_and_profile() {
        for (d, profile) in [
            (Device::ValveT, 408),
            (Device::Force, 404),
            (Device::PositionT, 406),
            (Device::Supply, 404),
        ] {
            let od = ObjectDictionary::for_device(d, 0x20);
            let t = u32::from_le_bytes(od.value(0x1000, 0).unwrap().try_into().unwrap());
            assert_eq!(t & 0xFFFF, profile, "{d:?}");
            assert_eq!(od.value(0x1018, 1).unwrap(), 0xABCu32.to_le_bytes());
            assert_eq!(
                od.value(0x1800, 1).unwrap(),
                0x1A0u32.to_le_bytes(),
                "{d:?}"
            );
        }
    }

    #[test]
    fn access_and_size_are_enforced() {
        let mut od = ObjectDictionary::for_device(Device::ValveT, 0x10);
        assert_eq!(od.write(0x1000, 0, &[0; 4]), Err(AbortCode::READ_ONLY));
        assert_eq!(
            od.write(0x1017, 0, &[0; 4]),
            Err(AbortCode::LENGTH_MISMATCH)
        );
        assert_eq!(od.write(0x1017, 0, &50u16.to_le_bytes()), Ok(()));
        assert_eq!(od.read(0x1017, 0), Ok(50u16.to_le_bytes().to_vec()));
        assert_eq!(od.read(0x5555, 0), Err(AbortCode::NO_OBJECT));
        assert_eq!(od.read(0x1018, 9), Err(AbortCode::NO_SUBINDEX));
    }
}
