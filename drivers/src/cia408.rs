//! CiA 408 (fluid power) device control: the device state machine (DSM), its control word
//! (0x6040) and status word (0x6041), and the spool set-point's scaling (0x6311). Pure; the
//! controller steps a valve through it and the emulated valve runs it, so both read the
//! profile the same way.
//!
//! Taken from the profile as the vendors implement it (Moog ACV manual B99224-DV018-D-211,
//! §5.2 "Device state machine" and §7.2.2 "Reference value"; Moog RKP-D firmware manual
//! B99224-DV007-CE400): the control word's low bits are D (0, disabled), H (1, hold), M (2,
//! device mode active) and R (3, reset fault, on its rising edge); the status word's bits 0–3
//! are D, H, M and R (ready: 0 in a fault state), bit 4 local, bit 9 ramp running, bit 10
//! limit touched, bit 11 control deviation. States by status word RMHD:
//!
//! | state          | RMHD | left by (control word MHD)                       |
//! |----------------|------|--------------------------------------------------|
//! | NOT_READY      | 0000 | power-on initialisation, to INIT                  |
//! | INIT           | 1000 | D = 1 → DISABLED (TR2)                           |
//! | DISABLED       | 1001 | H, D = 1 → HOLD (TR3); D = 0 → INIT (TR7)        |
//! | HOLD           | 1011 | M, H, D = 1 → ACTIVE (TR4); M, H = 0 → DISABLED (TR6) |
//! | ACTIVE         | 1111 | M = 0 → HOLD (TR5)                               |
//! | FAULT_DISABLED | 0001 | R rising with D = 1 → DISABLED (TR10)            |
//! | FAULT_HOLD     | 0011 | R rising with H, D = 1 → HOLD (TR11)             |
//! | FAULT_REACTION | 0111 | automatic, to FAULT_HOLD                         |
//!
//! "Every transition between the actual state and the requested state will be processed"
//! (Moog): one control word may pass several states at once. The spool set-point (0x6300:1)
//! counts in increments of 0x6311:1 per 100 % (16384 on every valve seen; the device says).

/// Control word (0x6040) bits and the words that request each state.
pub mod control_word {
    pub const D: u16 = 0x0001;
    pub const H: u16 = 0x0002;
    pub const M: u16 = 0x0004;
    /// Reset fault, on its rising edge.
    pub const R: u16 = 0x0008;
    /// Requests INIT (leaves DISABLED; the valve does nothing).
    pub const INIT: u16 = 0;
    /// Requests DISABLED: the spool in its fail-safe position.
    pub const DISABLED: u16 = D;
    /// Requests HOLD: the spool at the hold set-point (0x6314).
    pub const HOLD: u16 = D | H;
    /// Requests ACTIVE: the bus set-point acts.
    pub const ACTIVE: u16 = D | H | M;
}

/// Status word (0x6041) bits beside the state.
pub mod status_bit {
    pub const LOCAL: u16 = 0x0010;
    pub const RAMP_RUNNING: u16 = 0x0200;
    pub const LIMIT_TOUCHED: u16 = 0x0400;
    pub const CONTROL_DEVIATION: u16 = 0x0800;
}

/// The valve's device state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum ValveState {
    NotReady,
    Init,
    Disabled,
    Hold,
    Active,
    FaultDisabled,
    FaultHold,
    FaultReaction,
}

impl ValveState {
    /// Status word bits 0–3 (R M H D) of the state.
    pub fn rmhd(self) -> u16 {
        match self {
            ValveState::NotReady => 0b0000,
            ValveState::Init => 0b1000,
            ValveState::Disabled => 0b1001,
            ValveState::Hold => 0b1011,
            ValveState::Active => 0b1111,
            ValveState::FaultDisabled => 0b0001,
            ValveState::FaultHold => 0b0011,
            ValveState::FaultReaction => 0b0111,
        }
    }

    /// The state a status word's bits 0–3 say (none: a combination the profile has not).
    pub fn from_rmhd(bits: u16) -> Option<Self> {
        [
            ValveState::NotReady,
            ValveState::Init,
            ValveState::Disabled,
            ValveState::Hold,
            ValveState::Active,
            ValveState::FaultDisabled,
            ValveState::FaultHold,
            ValveState::FaultReaction,
        ]
        .into_iter()
        .find(|s| s.rmhd() == bits & 0x000F)
    }

    pub fn is_fault(self) -> bool {
        matches!(
            self,
            ValveState::FaultDisabled | ValveState::FaultHold | ValveState::FaultReaction
        )
    }

    /// The control word that moves a valve in this state one step toward ACTIVE: the
    /// controller's enable sequence INIT → DISABLED → HOLD → ACTIVE, one state per answer.
    /// A fault is not reset here: it stops the run.
    pub fn toward_active(self) -> u16 {
        match self {
            ValveState::NotReady | ValveState::Init => control_word::DISABLED,
            ValveState::Disabled => control_word::HOLD,
            ValveState::Hold | ValveState::Active => control_word::ACTIVE,
            _ => control_word::DISABLED,
        }
    }

    /// One transition of the state machine for control word `cw`, or none.
    fn step(self, cw: u16, reset_edge: bool) -> Option<Self> {
        use control_word::{D, H, M};
        let (d, h, m) = (cw & D != 0, cw & H != 0, cw & M != 0);
        Some(match self {
            ValveState::Init if d => ValveState::Disabled,
            ValveState::Disabled if d && h => ValveState::Hold,
            ValveState::Disabled if !d && !h && !m => ValveState::Init,
            ValveState::Hold if d && h && m => ValveState::Active,
            ValveState::Hold if !h && !m => ValveState::Disabled,
            ValveState::Active if !m => ValveState::Hold,
            ValveState::FaultDisabled if reset_edge && d => ValveState::Disabled,
            ValveState::FaultHold if reset_edge && d && h => ValveState::Hold,
            _ => return None,
        })
    }

    /// The state after the valve acts on control word `cw` (the previous one `last_cw`, for
    /// the reset edge): every transition on the way is processed.
    pub fn next(self, cw: u16, last_cw: u16) -> Self {
        let reset_edge = cw & control_word::R != 0 && last_cw & control_word::R == 0;
        let mut s = self;
        for _ in 0..4 {
            match s.step(cw, reset_edge) {
                Some(n) => s = n,
                None => break,
            }
        }
        s
    }
}

/// A status word (0x6041) as the valve reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusWord {
    pub state: ValveState,
    /// The local control word is in force (0x604F).
    pub local: bool,
    pub ramp_running: bool,
    /// The set-point is being limited (0x6320/0x6321).
    pub limit_touched: bool,
    /// The spool does not follow its set-point (0x6350 beyond its window).
    pub control_deviation: bool,
}

impl StatusWord {
    /// The state alone, no flags.
    pub fn of(state: ValveState) -> Self {
        Self {
            state,
            local: false,
            ramp_running: false,
            limit_touched: false,
            control_deviation: false,
        }
    }

    /// The 16-bit word.
    pub fn to_word(self) -> u16 {
        use status_bit::*;
        let flag = |on: bool, bit: u16| if on { bit } else { 0 };
        self.state.rmhd()
            | flag(self.local, LOCAL)
            | flag(self.ramp_running, RAMP_RUNNING)
            | flag(self.limit_touched, LIMIT_TOUCHED)
            | flag(self.control_deviation, CONTROL_DEVIATION)
    }

    /// From the 16-bit word; the state bits that the profile has not are an error.
    pub fn from_word(w: u16) -> Result<Self, u16> {
        use status_bit::*;
        Ok(Self {
            state: ValveState::from_rmhd(w).ok_or(w & 0x000F)?,
            local: w & LOCAL != 0,
            ramp_running: w & RAMP_RUNNING != 0,
            limit_touched: w & LIMIT_TOUCHED != 0,
            control_deviation: w & CONTROL_DEVIATION != 0,
        })
    }

    /// The packed byte of the DBC layout's manufacturer status object (0x2001): bits 0–3
    /// RMHD, 4 local, 5 limit touched, 6 control deviation, 7 ramp running.
    pub fn to_packed(self) -> u8 {
        let w = self.to_word();
        (w & 0x1F) as u8
            | u8::from(self.limit_touched) << 5
            | u8::from(self.control_deviation) << 6
            | u8::from(self.ramp_running) << 7
    }

    /// From the packed byte.
    pub fn from_packed(b: u8) -> Result<Self, u16> {
        let mut w = u16::from(b & 0x1F);
        if b & 0x20 != 0 {
            w |= status_bit::LIMIT_TOUCHED;
        }
        if b & 0x40 != 0 {
            w |= status_bit::CONTROL_DEVIATION;
        }
        if b & 0x80 != 0 {
            w |= status_bit::RAMP_RUNNING;
        }
        Self::from_word(w)
    }
}

/// The increments of 100 % that CiA 408 and the vendors use when the device does not say
/// otherwise (0x6311:1).
pub const REFERENCE_INCREMENTS: i16 = 16384;

/// How spool set-points and actual values count: `reference` increments (0x6311:1) per
/// 100 %, and 100 % is `full_scale_v` of the valve's input on this bench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpoolScale {
    pub reference: i16,
    pub full_scale_v: f64,
}

impl Default for SpoolScale {
    fn default() -> Self {
        Self {
            reference: REFERENCE_INCREMENTS,
            full_scale_v: 10.0,
        }
    }
}

impl SpoolScale {
    /// Increments for `v` volts, rounded, within ±100 % (a NaN is 0).
    pub fn to_increments(&self, v: f64) -> i16 {
        let r = f64::from(self.reference);
        if v.is_nan() || r <= 0.0 {
            return 0;
        }
        (v / self.full_scale_v * r).round().clamp(-r, r) as i16
    }

    /// Volts for `n` increments.
    pub fn to_volts(&self, n: i16) -> f64 {
        let r = f64::from(self.reference).max(1.0);
        f64::from(n) / r * self.full_scale_v
    }
}

#[cfg(test)]
mod tests {
    use super::control_word as cw;
    use super::*;

    /// The Moog table: DISABLED → HOLD → ACTIVE one step at a time, and back.
    #[test]
    fn the_enable_sequence_steps_through_the_vendor_states() {
        let mut s = ValveState::Init;
        let mut words = Vec::new();
        while s != ValveState::Active {
            let w = s.toward_active();
            words.push(w);
            s = s.next(w, 0);
            assert!(words.len() < 5, "{words:?}");
        }
        assert_eq!(words, [0x0001, 0x0003, 0x0007]);
        assert_eq!(s.rmhd(), 0b1111);
        // leaving: M = 0 to HOLD, D only to DISABLED through HOLD, 0 to INIT
        assert_eq!(ValveState::Active.next(cw::HOLD, 0), ValveState::Hold);
        assert_eq!(
            ValveState::Active.next(cw::DISABLED, 0),
            ValveState::Disabled
        );
        assert_eq!(ValveState::Active.next(cw::INIT, 0), ValveState::Init);
        // every transition on the way is processed: ACTIVE in one word from INIT
        assert_eq!(ValveState::Init.next(cw::ACTIVE, 0), ValveState::Active);
        // CiA 402's enable (bit 0 only) does not make a CiA 408 valve active
        assert_eq!(ValveState::Init.next(0x0001, 0), ValveState::Disabled);
        assert_eq!(ValveState::Disabled.next(0x000F, 0), ValveState::Active);
    }

    #[test]
    fn a_fault_is_left_only_on_a_rising_reset_bit() {
        let f = ValveState::FaultHold;
        assert_eq!(f.next(cw::HOLD, 0), f);
        assert_eq!(f.next(cw::HOLD | cw::R, 0), ValveState::Hold);
        assert_eq!(f.next(cw::HOLD | cw::R, cw::HOLD | cw::R), f, "no edge");
        assert_eq!(
            ValveState::FaultDisabled.next(cw::DISABLED | cw::R, cw::DISABLED),
            ValveState::Disabled
        );
        // CiA 402's fault reset (bit 7) is not CiA 408's
        assert_eq!(f.next(cw::HOLD | 0x0080, 0), f);
    }

    /// A real valve's words (Moog: ACTIVE 0x000F, HOLD 0x000B) and the flags beside them.
    #[test]
    fn status_words_decode_as_the_profile_writes_them() {
        let active = StatusWord::from_word(0x0C0F).unwrap();
        assert_eq!(active.state, ValveState::Active);
        assert!(active.limit_touched && active.control_deviation);
        assert_eq!(
            StatusWord::from_word(0x000B).unwrap().state,
            ValveState::Hold
        );
        assert_eq!(
            StatusWord::from_word(0x0003).unwrap().state,
            ValveState::FaultHold
        );
        assert_eq!(StatusWord::from_word(0x0005), Err(0x5));
        for s in [
            ValveState::Init,
            ValveState::Disabled,
            ValveState::Hold,
            ValveState::Active,
            ValveState::FaultHold,
        ] {
            let w = StatusWord {
                limit_touched: true,
                ..StatusWord::of(s)
            };
            assert_eq!(StatusWord::from_word(w.to_word()), Ok(w));
            assert_eq!(StatusWord::from_packed(w.to_packed()), Ok(w));
        }
    }

    #[test]
    fn the_spool_counts_16384_per_100_percent_unless_the_device_says_otherwise() {
        let s = SpoolScale::default();
        assert_eq!(s.to_increments(10.0), 16384);
        assert_eq!(s.to_increments(-5.0), -8192);
        assert_eq!(s.to_increments(25.0), 16384, "within 100 %");
        assert_eq!(s.to_increments(f64::NAN), 0);
        assert_eq!(s.to_volts(8192), 5.0);
        let other = SpoolScale {
            reference: 10000,
            full_scale_v: 10.0,
        };
        assert_eq!(other.to_increments(5.0), 5000);
    }
}
