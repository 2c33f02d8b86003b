//! Packing and unpacking of DBC signals (little-endian, as CANopen). The specs come from the
//! DBC through `build.rs`; this file holds the one generic extractor they all use.

/// One signal of a message, as the DBC describes it. Physical = raw · factor + offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalSpec {
    pub name: &'static str,
    pub start_bit: u16,
    pub size: u8,
    pub signed: bool,
    pub factor: f64,
    pub offset: f64,
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

/// One message of the CAN map.
#[derive(Debug, Clone, Copy)]
pub struct MessageSpec {
    pub name: &'static str,
    pub id: u32,
    pub dlc: u8,
    pub signals: &'static [SignalSpec],
}

/// Why a signal could not be encoded or decoded.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SignalError {
    #[error("{signal}: {value} {unit} is outside [{min}, {max}]")]
    OutOfRange {
        signal: &'static str,
        value: f64,
        unit: &'static str,
        min: f64,
        max: f64,
    },
    #[error("{signal}: not a finite number")]
    NotFinite { signal: &'static str },
    #[error("{signal}: payload too short")]
    Short { signal: &'static str },
}

impl SignalSpec {
    /// Smallest and largest raw value the bit field can hold.
    pub fn raw_range(&self) -> (i64, i64) {
        if self.signed {
            (-(1i64 << (self.size - 1)), (1i64 << (self.size - 1)) - 1)
        } else {
            (0, (1i64 << self.size) - 1)
        }
    }

    /// Raw integer from the payload (sign-extended for signed signals).
    pub fn extract_raw(&self, data: &[u8]) -> Result<i64, SignalError> {
        let end_bit = self.start_bit as usize + self.size as usize;
        if end_bit > data.len() * 8 {
            return Err(SignalError::Short { signal: self.name });
        }
        let first = self.start_bit as usize / 8;
        let mut window = [0u8; 8];
        let last = end_bit.div_ceil(8);
        window[..last - first].copy_from_slice(&data[first..last]);
        let word = u64::from_le_bytes(window) >> (self.start_bit % 8);
        let mask = (1u64 << self.size) - 1;
        let raw = word & mask;
        Ok(if self.signed && raw >> (self.size - 1) & 1 == 1 {
            (raw | !mask) as i64
        } else {
            raw as i64
        })
    }

    /// Physical value from the payload, refused when outside the DBC's [min, max].
    pub fn decode(&self, data: &[u8]) -> Result<f64, SignalError> {
        let value = self.extract_raw(data)? as f64 * self.factor + self.offset;
        self.check_range(value)?;
        Ok(value)
    }

    fn check_range(&self, value: f64) -> Result<(), SignalError> {
        // Half a resolution step of tolerance: a value on the limit survives the rounding.
        let tol = 0.5 * self.factor.abs();
        if value < self.min - tol || value > self.max + tol {
            return Err(SignalError::OutOfRange {
                signal: self.name,
                value,
                unit: self.unit,
                min: self.min,
                max: self.max,
            });
        }
        Ok(())
    }

    /// Raw integer for a physical value (rounded to the nearest step), refused outside [min, max].
    pub fn to_raw(&self, value: f64) -> Result<i64, SignalError> {
        if !value.is_finite() {
            return Err(SignalError::NotFinite { signal: self.name });
        }
        self.check_range(value)?;
        let (lo, hi) = self.raw_range();
        Ok((((value - self.offset) / self.factor).round() as i64).clamp(lo, hi))
    }

    /// Writes a raw integer into the payload.
    pub fn insert_raw(&self, data: &mut [u8], raw: i64) {
        let mask = (1u64 << self.size) - 1;
        let bits = (raw as u64) & mask;
        let first = self.start_bit as usize / 8;
        let shift = self.start_bit % 8;
        let end = (self.start_bit as usize + self.size as usize).div_ceil(8);
        let mut window = [0u8; 8];
        window[..end - first].copy_from_slice(&data[first..end]);
        let mut word = u64::from_le_bytes(window);
        word = (word & !(mask << shift)) | (bits << shift);
        data[first..end].copy_from_slice(&word.to_le_bytes()[..end - first]);
    }

    /// Encodes a physical value into the payload.
    pub fn encode(&self, data: &mut [u8], value: f64) -> Result<(), SignalError> {
        let raw = self.to_raw(value)?;
        self.insert_raw(data, raw);
        Ok(())
    }

    /// The physical value a raw integer stands for (no range check).
    pub fn physical(&self, raw: i64) -> f64 {
        raw as f64 * self.factor + self.offset
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can_map::{MESSAGES, msg};
    use proptest::prelude::*;

    #[test]
    fn signed_fields_sign_extend() {
        let s = msg::valve_t_status::SPOOL_ACTUAL;
        let mut d = [0u8; 8];
        s.encode(&mut d, -2.5).unwrap();
        // CiA 408: 16384 increments = 100 % = 10 V, so -2.5 V is -25 %
        assert_eq!(s.extract_raw(&d).unwrap(), -4096);
        assert!((s.decode(&d).unwrap() + 2.5).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_values_are_refused_both_ways() {
        let s = msg::position_t_sample::POSITION;
        let mut d = [0u8; 8];
        assert!(matches!(
            s.encode(&mut d, 0.05),
            Err(SignalError::OutOfRange { .. })
        ));
        s.insert_raw(&mut d, 500_000); // 0.05 m
        assert!(matches!(s.decode(&d), Err(SignalError::OutOfRange { .. })));
        assert!(matches!(
            s.encode(&mut d, f64::NAN),
            Err(SignalError::NotFinite { .. })
        ));
    }

    #[test]
    fn short_payloads_are_refused() {
        let s = msg::supply_unit_sample::SYNC_ECHO;
        assert_eq!(
            s.extract_raw(&[0; 7]),
            Err(SignalError::Short { signal: "SyncEcho" })
        );
    }

    fn all_signals() -> Vec<(usize, usize)> {
        MESSAGES
            .iter()
            .enumerate()
            .flat_map(|(m, spec)| (0..spec.signals.len()).map(move |s| (m, s)))
            .collect()
    }

    proptest! {
        /// Every signal of the map round-trips at its limits and anywhere in between,
        /// without disturbing the other signals of its message.
        #[test]
        fn every_signal_round_trips(pick in proptest::sample::select(all_signals()), t in 0.0f64..=1.0, fill in any::<[u8; 8]>()) {
            let spec = &MESSAGES[pick.0];
            let sig = spec.signals[pick.1];
            for value in [sig.min, sig.max, sig.min + t * (sig.max - sig.min)] {
                let mut data = fill;
                let before: Vec<i64> = spec.signals.iter().map(|s| s.extract_raw(&data[..spec.dlc as usize]).unwrap()).collect();
                sig.encode(&mut data[..spec.dlc as usize], value).unwrap();
                let back = sig.decode(&data[..spec.dlc as usize]).unwrap();
                prop_assert!((back - value).abs() <= sig.factor.abs() * 0.5 + 1e-9, "{}: {} -> {}", sig.name, value, back);
                for (i, s) in spec.signals.iter().enumerate() {
                    if i != pick.1 {
                        prop_assert_eq!(s.extract_raw(&data[..spec.dlc as usize]).unwrap(), before[i]);
                    }
                }
            }
        }

        /// Decoding arbitrary bytes never panics.
        #[test]
        fn decoding_arbitrary_bytes_never_panics(data in proptest::collection::vec(any::<u8>(), 0..70)) {
            for spec in MESSAGES {
                for sig in spec.signals {
                    let _ = sig.decode(&data);
                }
            }
        }
    }
}
