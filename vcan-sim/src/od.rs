//! Each emulated device's object dictionary, built from its shipped EDS file
//! (`bench-profiles/devices/`), and served over SDO (`drivers::sdo::SdoServer`): values
//! start at the EDS defaults, reads and writes obey the access type and the data size.

use std::collections::BTreeMap;

use drivers::eds::{DeviceDescription, ObjectDesc};
use drivers::nodes::Device;
use drivers::pdo::{Kind, MappedObject, PdoError, PdoLayout};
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
        let desc = DeviceDescription::parse_static(text, file, node)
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

    /// An unsigned value (up to 4 bytes, little-endian), if the object exists.
    pub fn unsigned(&self, index: u16, sub: u8) -> Option<u32> {
        let v = self.value(index, sub)?;
        let mut b = [0u8; 4];
        for (d, s) in b.iter_mut().zip(v) {
            *d = *s;
        }
        Some(u32::from_le_bytes(b))
    }

    /// The objects mapped by a mapping parameter (0x1600/0x1A00), `n` overriding sub 0.
    fn mapped(&self, index: u16, n: Option<u8>) -> Vec<MappedObject> {
        let n = n.unwrap_or_else(|| self.unsigned(index, 0).unwrap_or(0) as u8);
        (1..=n)
            .map(|k| MappedObject::from_entry(self.unsigned(index, k).unwrap_or(0)))
            .collect()
    }

    /// The TPDO as the device will send it: COB-ID (none while invalid, bit 31), every how
    /// many SYNCs, and the layout of its mapping.
    pub fn tpdo(&self, kind: Kind) -> Option<(u32, u8, PdoLayout)> {
        self.tpdo_n(kind, 0)
    }

    /// TPDO `n + 1` (0x1800 + n, 0x1A00 + n) as `tpdo` says.
    pub fn tpdo_n(&self, kind: Kind, n: u16) -> Option<(u32, u8, PdoLayout)> {
        let cob = self.unsigned(0x1800 + n, 1)?;
        let every = self.unsigned(0x1800 + n, 2)? as u8;
        let layout = PdoLayout::build(kind, &self.mapped(0x1A00 + n, None), false).ok()?;
        (cob & 0x8000_0000 == 0 && layout.dlc() > 0).then_some((cob & 0x7FF, every, layout))
    }

    /// A signed 16-bit value, if the object exists.
    pub fn signed16(&self, index: u16, sub: u8) -> Option<i16> {
        Some(self.unsigned(index, sub)? as u16 as i16)
    }
}

/// The RPDO mapping every valve amplifier has (control word, spool set-point): the
/// emulator's valves accept no other.
const VALVE_RPDO: [u32; 2] = [0x6040_0010, 0x6300_0110];

/// A device's dictionary with the CiA 301 rules of its communication objects on top of
/// access and size: mappings change only while the PDO is invalid and its sub 0 is 0, map
/// only objects the device can send, and fit 8 bytes; transmission is synchronous; SYNC is
/// 0x80.
pub struct DeviceDictionary<'a> {
    pub od: &'a mut ObjectDictionary,
    pub kind: Kind,
}

impl DeviceDictionary<'_> {
    fn check(&self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        let mut b = [0u8; 4];
        for (d, s) in b.iter_mut().zip(data) {
            *d = *s;
        }
        let v = u32::from_le_bytes(b);
        let od = &self.od;
        let tpdo_valid = od.unsigned(0x1800, 1).is_some_and(|c| c & 0x8000_0000 == 0);
        let rpdo_valid = od.unsigned(0x1400, 1).is_some_and(|c| c & 0x8000_0000 == 0);
        match (index, sub) {
            (0x1005, 0) if v & 0x7FF != 0x80 || v & 0x4000_0000 != 0 => {
                Err(AbortCode::INVALID_VALUE)
            }
            (0x1400 | 0x1800, 1) if v & 0x2000_0000 != 0 || v & 0x7FF == 0 => {
                Err(AbortCode::INVALID_VALUE)
            }
            (0x1800, 1)
                if tpdo_valid && v & 0x8000_0000 == 0 && Some(v) != od.unsigned(0x1800, 1) =>
            {
                Err(AbortCode::INVALID_VALUE) // CiA 301: invalidate before changing the COB-ID
            }
            // RPDO: synchronous (1..=240, applied at the next SYNC) or asynchronous (254,
            // 255: applied on receipt); TPDO: synchronous only (the emulated devices send
            // on SYNC, not on events)
            (0x1400, 2) if v == 0 || (v > 240 && v < 254) || v > 255 => {
                Err(AbortCode::INVALID_VALUE)
            }
            (0x1800, 2) if v == 0 || v > 240 => Err(AbortCode::INVALID_VALUE),
            (0x1A00, 0) if tpdo_valid => Err(AbortCode::DEVICE_STATE),
            (0x1A00, 0) => {
                match PdoLayout::build(self.kind, &od.mapped(0x1A00, Some(v as u8)), false) {
                    Ok(_) => Ok(()),
                    Err(PdoError::TooLong { .. } | PdoError::TooMany { .. }) => {
                        Err(AbortCode::PDO_TOO_LONG)
                    }
                    Err(_) => Err(AbortCode::NOT_MAPPABLE),
                }
            }
            (0x1A00, _) if od.unsigned(0x1A00, 0) != Some(0) => Err(AbortCode::INCOMPATIBLE),
            (0x1A00, _) if v != 0 => {
                let m = MappedObject::from_entry(v);
                match drivers::pdo::mappable_bits(self.kind, m.index, m.sub) {
                    Some(bits) if bits == m.bits => Ok(()),
                    _ => Err(AbortCode::NOT_MAPPABLE),
                }
            }
            (0x1600, 0) if rpdo_valid => Err(AbortCode::DEVICE_STATE),
            (0x1600, 0)
                if v != 0
                    && od.mapped(0x1600, Some(v as u8))
                        != VALVE_RPDO.map(MappedObject::from_entry) =>
            {
                Err(AbortCode::NOT_MAPPABLE)
            }
            (0x1600, 0) => Ok(()),
            (0x1600, _) if od.unsigned(0x1600, 0) != Some(0) => Err(AbortCode::INCOMPATIBLE),
            (0x1600, k) if v != 0 && VALVE_RPDO.get(k as usize - 1) != Some(&v) => {
                Err(AbortCode::NOT_MAPPABLE)
            }
            _ => Ok(()),
        }
    }
}

impl Dictionary for DeviceDictionary<'_> {
    fn read(&self, index: u16, sub: u8) -> Result<Vec<u8>, AbortCode> {
        self.od.read(index, sub)
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        if self.od.value(index, sub).is_some() {
            self.check(index, sub, data)?;
        }
        self.od.write(index, sub, data)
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
