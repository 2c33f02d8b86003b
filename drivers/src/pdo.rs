//! PDO mappings (CiA 301 0x1600/0x1A00) as data: which object sits where in a TPDO, and the
//! bit field (a DBC-style `SignalSpec`) that packs and unpacks it. The controller decodes and
//! the emulator encodes every TPDO through the same `PdoLayout`, so a mapping written by SDO
//! changes both ends alike. Fixed-size and `Copy`: the real-time cycle uses it without
//! allocating.
//!
//! The objects a device may map are its kind's catalogue below: the CiA profile objects
//! (CiA 408 status word 0x6041 and spool actual value 0x6301:1; CiA 404 analogue input
//! 0x9130:1 / 0x7130:n with AI status 0x6150:1; CiA 406 position 0x6004 and speed 0x6030:1)
//! and a few manufacturer objects (0x2001 status byte, 0x2002 SYNC echo, 0x2200:n pressures
//! and temperatures) that the profiles have no object for. Scaling is the DBC's.

use crate::can_map::msg;
use crate::nodes::Device;
use crate::signal::SignalSpec;

/// The most objects one PDO maps (CiA 301: 64 for bit-granular devices; 8 for byte-granular
/// ones, as every device here is).
pub const MAX_MAPPED: usize = 8;

/// One entry of a mapping parameter: object, sub-index and length in bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MappedObject {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
}

impl MappedObject {
    /// The mapping entry as CiA 301 stores it: index << 16 | sub << 8 | bits.
    pub fn entry(self) -> u32 {
        (self.index as u32) << 16 | (self.sub as u32) << 8 | self.bits as u32
    }

    /// The entry read back from 0x1A00:n.
    pub fn from_entry(e: u32) -> Self {
        Self {
            index: (e >> 16) as u16,
            sub: (e >> 8) as u8,
            bits: e as u8,
        }
    }

    /// Parses `IIII:SS/BITS` (hexadecimal index and sub-index, decimal bits), e.g. `9130:01/32`.
    pub fn parse(text: &str) -> Option<Self> {
        let t = text.trim();
        let (obj, bits) = t.split_once('/')?;
        let (index, sub) = obj.split_once(':').unwrap_or((obj, "0"));
        let hex = |s: &str| {
            s.trim()
                .trim_start_matches("0x")
                .trim_start_matches("0X")
                .to_owned()
        };
        Some(Self {
            index: u16::from_str_radix(&hex(index), 16).ok()?,
            sub: u8::from_str_radix(&hex(sub), 16).ok()?,
            bits: bits.trim().parse().ok()?,
        })
    }
}

impl std::fmt::Display for MappedObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:04X}:{:02X}/{}", self.index, self.sub, self.bits)
    }
}

/// What a mapped object carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// The device's status bits (valve: state and flags; sensors: fault bits).
    Status,
    /// The SYNC counter the sample belongs to (non-standard; optional).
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

/// The four kinds of device on the bench.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Valve,
    LoadCell,
    Position,
    Supply,
}

impl Kind {
    pub fn of(d: Device) -> Self {
        match d {
            Device::ValveT | Device::ValveD => Kind::Valve,
            Device::Force => Kind::LoadCell,
            Device::PositionT | Device::PositionD => Kind::Position,
            Device::Supply => Kind::Supply,
        }
    }

    /// What the controller needs from this kind's TPDO (the SYNC echo is optional).
    pub fn required(self) -> &'static [Quantity] {
        use Quantity::*;
        match self {
            Kind::Valve => &[Status, SpoolActual, PressureA, PressureB],
            Kind::LoadCell => &[Force, Status],
            Kind::Position => &[Position, Speed, Status],
            Kind::Supply => &[SupplyPressure, ReturnPressure, OilTemperature, Status],
        }
    }
}

/// One object a kind of device may map into its TPDO.
#[derive(Debug, Clone, Copy)]
struct CatalogEntry {
    index: u16,
    sub: u8,
    quantity: Quantity,
    /// The field (size, sign, scaling, range); `start_bit` is set by the mapping.
    spec: SignalSpec,
}

const fn entry(index: u16, sub: u8, quantity: Quantity, spec: SignalSpec) -> CatalogEntry {
    CatalogEntry {
        index,
        sub,
        quantity,
        spec,
    }
}

/// A spec resized to `size` bits (a 16-bit status word holding the 8 status bits, a 16-bit
/// signed CiA 404 process value), its range kept inside what the field can hold.
const fn resized(s: SignalSpec, size: u8, signed: bool, max: f64) -> SignalSpec {
    SignalSpec {
        size,
        signed,
        max,
        ..s
    }
}

const VALVE: &[CatalogEntry] = {
    use Quantity::*;
    use msg::valve_t_status as m;
    &[
        entry(0x2001, 0, Status, m::STATUS_WORD),
        entry(
            0x6041,
            0,
            Status,
            resized(m::STATUS_WORD, 16, false, 65535.0),
        ),
        entry(0x2002, 0, SyncEcho, m::SYNC_ECHO),
        entry(0x6301, 1, SpoolActual, m::SPOOL_ACTUAL),
        entry(0x2200, 1, PressureA, m::PRESSURE_A),
        entry(0x2200, 2, PressureB, m::PRESSURE_B),
    ]
};

const LOAD_CELL: &[CatalogEntry] = {
    use Quantity::*;
    use msg::force_sensor_sample as m;
    &[
        entry(0x9130, 1, Force, m::FORCE),
        entry(0x2001, 0, Status, m::STATUS),
        entry(0x6150, 1, Status, m::STATUS),
        entry(0x2002, 0, SyncEcho, m::SYNC_ECHO),
    ]
};

const POSITION: &[CatalogEntry] = {
    use Quantity::*;
    use msg::position_t_sample as m;
    &[
        entry(0x6004, 0, Position, m::POSITION),
        entry(0x6030, 1, Speed, m::SPEED),
        entry(0x2001, 0, Status, m::STATUS),
        entry(0x2002, 0, SyncEcho, m::SYNC_ECHO),
    ]
};

const SUPPLY: &[CatalogEntry] = {
    use Quantity::*;
    use msg::supply_unit_sample as m;
    const I16_PA: f64 = 32767.0 * 400.0;
    &[
        entry(0x2200, 1, SupplyPressure, m::SUPPLY_PRESSURE),
        entry(0x2200, 2, ReturnPressure, m::RETURN_PRESSURE),
        entry(0x2200, 3, OilTemperature, m::OIL_TEMPERATURE),
        entry(
            0x7130,
            1,
            SupplyPressure,
            resized(m::SUPPLY_PRESSURE, 16, true, I16_PA),
        ),
        entry(
            0x7130,
            2,
            ReturnPressure,
            resized(m::RETURN_PRESSURE, 16, true, I16_PA),
        ),
        entry(0x7130, 3, OilTemperature, m::OIL_TEMPERATURE),
        entry(0x2001, 0, Status, m::STATUS),
        entry(0x6150, 1, Status, m::STATUS),
        entry(0x2002, 0, SyncEcho, m::SYNC_ECHO),
    ]
};

fn catalog(k: Kind) -> &'static [CatalogEntry] {
    match k {
        Kind::Valve => VALVE,
        Kind::LoadCell => LOAD_CELL,
        Kind::Position => POSITION,
        Kind::Supply => SUPPLY,
    }
}

/// A vendor's own object a bench maps (from the bench file): what it carries and how its
/// raw value scales (value = raw × factor + offset, in the quantity's SI unit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VendorObject {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
    pub signed: bool,
    pub quantity: Quantity,
    pub factor: f64,
    pub offset: f64,
}

impl VendorObject {
    fn entry(&self) -> CatalogEntry {
        let span = 2f64.powi(self.bits as i32);
        let (lo, hi) = if self.signed {
            (-span / 2.0, span / 2.0 - 1.0)
        } else {
            (0.0, span - 1.0)
        };
        let (a, b) = (
            lo * self.factor + self.offset,
            hi * self.factor + self.offset,
        );
        entry(
            self.index,
            self.sub,
            self.quantity,
            SignalSpec {
                name: "vendor",
                start_bit: 0,
                size: self.bits,
                signed: self.signed,
                factor: self.factor,
                offset: self.offset,
                min: a.min(b),
                max: a.max(b),
                unit: "",
            },
        )
    }
}

/// The catalogue's entry for an object, if this kind can map it.
fn lookup(k: Kind, index: u16, sub: u8) -> Option<&'static CatalogEntry> {
    catalog(k).iter().find(|c| c.index == index && c.sub == sub)
}

/// Whether `kind` can map `index:sub` at all, and its length in bits.
pub fn mappable_bits(k: Kind, index: u16, sub: u8) -> Option<u8> {
    lookup(k, index, sub).map(|c| c.spec.size)
}

/// Why a mapping cannot be used (CiA 301 abort codes 0x06040041/0x06040042 on a device).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PdoError {
    #[error("{object}: this device cannot map that object (it maps: {known})")]
    NotMappable { object: MappedObject, known: String },
    #[error("{object}: the object is {bits} bits long")]
    WrongLength { object: MappedObject, bits: u8 },
    #[error("the mapped objects add up to {bits} bits; a classic CAN PDO holds 64")]
    TooLong { bits: u32 },
    #[error("{count} objects mapped; at most {MAX_MAPPED}")]
    TooMany { count: usize },
    #[error("{quantity:?} is mapped twice")]
    Twice { quantity: Quantity },
    #[error("the mapping carries no {quantity:?}, which the controller needs")]
    Missing { quantity: Quantity },
}

/// One mapped field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    pub object: MappedObject,
    pub quantity: Quantity,
    pub spec: SignalSpec,
}

/// A TPDO's layout: its fields in mapping order and its length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdoLayout {
    fields: [Option<Field>; MAX_MAPPED],
    len: u8,
    dlc: u8,
}

/// The shipped mappings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// `drivers/hivc-bench.dbc`: status byte, SYNC echo and the values (bit-identical to the
    /// frames of earlier versions).
    Hivc,
    /// Profile objects only, no SYNC echo: staleness comes from reception timing.
    Cia,
}

impl Preset {
    /// The preset's objects for a kind of device.
    pub fn objects(self, k: Kind) -> &'static [MappedObject] {
        macro_rules! o {
            ($index:expr, $sub:expr, $bits:expr) => {
                MappedObject {
                    index: $index,
                    sub: $sub,
                    bits: $bits,
                }
            };
        }
        match (self, k) {
            (Preset::Hivc, Kind::Valve) => &[
                o!(0x2001, 0, 8),
                o!(0x2002, 0, 8),
                o!(0x6301, 1, 16),
                o!(0x2200, 1, 16),
                o!(0x2200, 2, 16),
            ],
            (Preset::Cia, Kind::Valve) => &[
                o!(0x6041, 0, 16),
                o!(0x6301, 1, 16),
                o!(0x2200, 1, 16),
                o!(0x2200, 2, 16),
            ],
            (Preset::Hivc, Kind::LoadCell) => {
                &[o!(0x9130, 1, 32), o!(0x2001, 0, 8), o!(0x2002, 0, 8)]
            }
            (Preset::Cia, Kind::LoadCell) => &[o!(0x9130, 1, 32), o!(0x6150, 1, 8)],
            (Preset::Hivc, Kind::Position) => &[
                o!(0x6004, 0, 32),
                o!(0x6030, 1, 16),
                o!(0x2001, 0, 8),
                o!(0x2002, 0, 8),
            ],
            (Preset::Cia, Kind::Position) => {
                &[o!(0x6004, 0, 32), o!(0x6030, 1, 16), o!(0x2001, 0, 8)]
            }
            (Preset::Hivc, Kind::Supply) => &[
                o!(0x2200, 1, 16),
                o!(0x2200, 2, 16),
                o!(0x2200, 3, 16),
                o!(0x2001, 0, 8),
                o!(0x2002, 0, 8),
            ],
            (Preset::Cia, Kind::Supply) => &[
                o!(0x7130, 1, 16),
                o!(0x7130, 2, 16),
                o!(0x7130, 3, 16),
                o!(0x6150, 1, 8),
            ],
        }
    }
}

impl PdoLayout {
    /// The layout of `objects` for a device of kind `k`, or why it cannot be. `require`
    /// also asks for every quantity the controller needs.
    pub fn build(k: Kind, objects: &[MappedObject], require: bool) -> Result<Self, PdoError> {
        Self::build_with(k, objects, &[], require)
    }

    /// As `build`, with a vendor's own objects (`vendor`) beside the kind's catalogue: an
    /// object the profiles have none for (a valve's pressure transducer input, say), with
    /// the scaling the bench file gives.
    pub fn build_with(
        k: Kind,
        objects: &[MappedObject],
        vendor: &[VendorObject],
        require: bool,
    ) -> Result<Self, PdoError> {
        if objects.len() > MAX_MAPPED {
            return Err(PdoError::TooMany {
                count: objects.len(),
            });
        }
        let mut fields = [None; MAX_MAPPED];
        let mut bit = 0u32;
        for (slot, &object) in fields.iter_mut().zip(objects) {
            let own = vendor
                .iter()
                .find(|v| v.index == object.index && v.sub == object.sub)
                .map(VendorObject::entry);
            let Some(c) = own.or_else(|| lookup(k, object.index, object.sub).copied()) else {
                let known = catalog(k)
                    .iter()
                    .map(|c| format!("{:04X}:{:02X}/{}", c.index, c.sub, c.spec.size))
                    .chain(
                        vendor
                            .iter()
                            .map(|v| format!("{:04X}:{:02X}/{}", v.index, v.sub, v.bits)),
                    )
                    .collect::<Vec<_>>()
                    .join(", ");
                return Err(PdoError::NotMappable { object, known });
            };
            if c.spec.size != object.bits {
                return Err(PdoError::WrongLength {
                    object,
                    bits: c.spec.size,
                });
            }
            if bit + object.bits as u32 > 64 {
                return Err(PdoError::TooLong {
                    bits: objects.iter().map(|o| o.bits as u32).sum(),
                });
            }
            *slot = Some(Field {
                object,
                quantity: c.quantity,
                spec: SignalSpec {
                    start_bit: bit as u16,
                    ..c.spec
                },
            });
            bit += object.bits as u32;
        }
        let layout = Self {
            fields,
            len: objects.len() as u8,
            dlc: bit.div_ceil(8) as u8,
        };
        for (i, f) in layout.fields().enumerate() {
            if layout
                .fields()
                .skip(i + 1)
                .any(|g| g.quantity == f.quantity)
            {
                return Err(PdoError::Twice {
                    quantity: f.quantity,
                });
            }
        }
        if require && let Some(&q) = k.required().iter().find(|&&q| layout.field(q).is_none()) {
            return Err(PdoError::Missing { quantity: q });
        }
        Ok(layout)
    }

    /// A preset's layout (always valid).
    pub fn preset(p: Preset, k: Kind) -> Self {
        Self::build(k, p.objects(k), true).expect("the presets are valid")
    }

    /// The DBC layout of device `d`.
    pub fn hivc(d: Device) -> Self {
        Self::preset(Preset::Hivc, Kind::of(d))
    }

    /// The mapped fields in order.
    pub fn fields(&self) -> impl Iterator<Item = &Field> {
        self.fields[..self.len as usize].iter().flatten()
    }

    /// The mapped objects in order.
    pub fn objects(&self) -> impl Iterator<Item = MappedObject> + '_ {
        self.fields().map(|f| f.object)
    }

    /// The field carrying `q`, if mapped.
    pub fn field(&self, q: Quantity) -> Option<&SignalSpec> {
        self.fields().find(|f| f.quantity == q).map(|f| &f.spec)
    }

    /// The object that carries `q`, if mapped.
    pub fn object_of(&self, q: Quantity) -> Option<MappedObject> {
        self.fields().find(|f| f.quantity == q).map(|f| f.object)
    }

    /// The frame length in bytes.
    pub fn dlc(&self) -> u8 {
        self.dlc
    }

    /// Whether the device echoes the SYNC counter (staleness by counter, else by timing).
    pub fn has_sync_echo(&self) -> bool {
        self.field(Quantity::SyncEcho).is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hivc_preset_is_the_dbc_layout_bit_for_bit() {
        let check = |d: Device, dlc: u8, signals: &[SignalSpec]| {
            let l = PdoLayout::hivc(d);
            assert_eq!(l.dlc(), dlc, "{d:?}");
            let specs: Vec<_> = l.fields().map(|f| f.spec).collect();
            assert_eq!(specs, signals.to_vec(), "{d:?}");
        };
        use msg::*;
        check(Device::ValveT, valve_t_status::DLC, valve_t_status::SIGNALS);
        check(
            Device::Force,
            force_sensor_sample::DLC,
            force_sensor_sample::SIGNALS,
        );
        check(
            Device::PositionD,
            position_d_sample::DLC,
            position_d_sample::SIGNALS,
        );
        check(
            Device::Supply,
            supply_unit_sample::DLC,
            supply_unit_sample::SIGNALS,
        );
    }

    #[test]
    fn the_cia_preset_has_no_sync_echo_and_every_required_value() {
        for d in Device::ALL {
            let l = PdoLayout::preset(Preset::Cia, Kind::of(d));
            assert!(!l.has_sync_echo(), "{d:?}");
            assert!(PdoLayout::hivc(d).has_sync_echo(), "{d:?}");
            assert!(l.dlc() <= 8);
        }
    }

    #[test]
    fn bad_mappings_say_why() {
        let o = |s: &str| MappedObject::parse(s).unwrap();
        let k = Kind::LoadCell;
        assert!(matches!(
            PdoLayout::build(k, &[o("6301:01/16")], false),
            Err(PdoError::NotMappable { .. })
        ));
        assert_eq!(
            PdoLayout::build(k, &[o("9130:01/16")], false),
            Err(PdoError::WrongLength {
                object: o("9130:01/16"),
                bits: 32
            })
        );
        assert_eq!(
            PdoLayout::build(k, &[o("2001:00/8")], true),
            Err(PdoError::Missing {
                quantity: Quantity::Force
            })
        );
        assert_eq!(
            PdoLayout::build(k, &[o("9130:01/32"), o("2001/8"), o("6150:1/8")], true),
            Err(PdoError::Twice {
                quantity: Quantity::Status
            })
        );
        let long = [o("9130:01/32"), o("9130:01/32"), o("2001/8")];
        assert!(matches!(
            PdoLayout::build(k, &long, false),
            Err(PdoError::TooLong { bits: 72 })
        ));
    }

    #[test]
    fn entries_round_trip_and_parse() {
        let m = MappedObject::parse("0x6301:01/16").unwrap();
        assert_eq!(m.entry(), 0x6301_0110);
        assert_eq!(MappedObject::from_entry(0x6301_0110), m);
        assert_eq!(m.to_string(), "6301:01/16");
        assert_eq!(MappedObject::parse("6004/32").unwrap().entry(), 0x6004_0020);
        assert_eq!(MappedObject::parse("6004:xx/32"), None);
        assert_eq!(MappedObject::parse("6004:00"), None);
    }

    /// A vendor's object (a pressure input in 1 kPa, signed 16 bits) maps beside the
    /// profile's and decodes with the bench file's scaling; an unknown one is still refused.
    #[test]
    fn a_vendor_object_maps_with_its_own_scaling() {
        let v = VendorObject {
            index: 0x3204,
            sub: 0,
            bits: 16,
            signed: true,
            quantity: Quantity::PressureA,
            factor: 1000.0,
            offset: 0.0,
        };
        let objects = [
            MappedObject::parse("6041:00/16").unwrap(),
            MappedObject::parse("6301:01/16").unwrap(),
            MappedObject::parse("3204:00/16").unwrap(),
            MappedObject::parse("2200:02/16").unwrap(),
        ];
        let l = PdoLayout::build_with(Kind::Valve, &objects, &[v], true).unwrap();
        let f = l.field(Quantity::PressureA).unwrap();
        let mut d = [0u8; 8];
        d[4..6].copy_from_slice(&(-1234i16).to_le_bytes());
        assert_eq!(f.decode(&d).unwrap(), -1_234_000.0);
        let e = PdoLayout::build(Kind::Valve, &objects, true).unwrap_err();
        assert!(matches!(e, PdoError::NotMappable { .. }), "{e}");
    }
}
