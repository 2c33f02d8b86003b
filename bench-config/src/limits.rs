//! Limit detectors: one typed detector per quantity, each an upper or a lower bound with an
//! action. A profile can only narrow the bench's limits: each bound becomes the tighter of
//! the two, a bound the profile leaves out keeps the bench's, an action can only get stronger.

use serde::{Deserialize, Serialize};

use super::located::{Checker, FieldPath};

/// What a tripped detector does; a stronger action compares greater.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Logged and shown; the run goes on.
    Indicate,
    /// Freeze the disturbance, keep the force loop; resumes when the value is back inside.
    Hold,
    /// Taper both commands to zero, disable the valves, NMT stop.
    Stop,
    /// Valves disabled at once, NMT stop.
    Estop,
}

impl Action {
    /// The name as bench.toml writes it.
    pub fn name(self) -> &'static str {
        match self {
            Action::Indicate => "indicate",
            Action::Hold => "hold",
            Action::Stop => "stop",
            Action::Estop => "estop",
        }
    }
}

/// Whether a detector trips above or below its bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Trips when the value rises above `max`.
    Upper,
    /// Trips when the value falls below `min`.
    Lower,
}

/// One detector: its bound and what crossing it does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Detector {
    pub bound: f64,
    pub action: Action,
}

impl Detector {
    /// Whether `value` is outside. A value that is not a number is outside: a NaN reading
    /// must trip, never pass unnoticed.
    pub fn violated(&self, direction: Direction, value: f64) -> bool {
        let inside = match direction {
            Direction::Upper => value <= self.bound,
            Direction::Lower => value >= self.bound,
        };
        value.is_nan() || !inside
    }
}

/// A detector as a file writes it: `{ max = 8000.0, action = "stop" }`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawLimit {
    /// The upper bound of an upper limit (every detector but `supply_pressure_min_pa`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    /// The lower bound of a lower limit (`supply_pressure_min_pa`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// What a value outside the bound does: `indicate` (logged), `hold` (the disturbance
    /// freezes until it is back inside for `hold_release_s`), `stop` (taper and disable),
    /// `estop` (disable at once). A profile may only strengthen it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action: Option<Action>,
}

macro_rules! limits {
    ($( $variant:ident $field:ident $dir:ident $what:literal ),* $(,)?) => {
        /// The limit detectors hivc-bench knows.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(rename_all = "snake_case")]
        pub enum LimitId { $( $variant ),* }

        impl LimitId {
            /// Every detector, in a fixed order.
            pub const ALL: &'static [LimitId] = &[ $( LimitId::$variant ),* ];
            /// How many there are.
            pub const COUNT: usize = Self::ALL.len();

            /// The name in `[limits]` (and in the CSV's `limit_tripped`).
            pub fn name(self) -> &'static str {
                match self { $( LimitId::$variant => stringify!($field) ),* }
            }

            /// Upper or lower bound.
            pub fn direction(self) -> Direction {
                match self { $( LimitId::$variant => Direction::$dir ),* }
            }

            /// What the detector watches.
            pub fn what(self) -> &'static str {
                match self { $( LimitId::$variant => $what ),* }
            }
        }

        /// Every limit in force, one typed detector per quantity.
        #[derive(Debug, Clone, Copy, PartialEq, Serialize)]
        pub struct Limits { $( pub $field: Detector ),* }

        impl Limits {
            /// The detector `id`.
            pub fn get(&self, id: LimitId) -> Detector {
                match id { $( LimitId::$variant => self.$field ),* }
            }

            fn get_mut(&mut self, id: LimitId) -> &mut Detector {
                match id { $( LimitId::$variant => &mut self.$field ),* }
            }
        }

        /// `[limits]` as a file writes it; a bench must set every detector, a profile any.
        #[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct RawLimits {
            $( #[doc = $what] #[serde(default, skip_serializing_if = "Option::is_none")] pub $field: Option<RawLimit> ),*
        }

        impl RawLimits {
            /// The raw detector `id`, if the file has it.
            pub fn get(&self, id: LimitId) -> Option<RawLimit> {
                match id { $( LimitId::$variant => self.$field ),* }
            }
        }
    };
}

limits! {
    ForceAbsN force_abs_n Upper "|measured force| (N)",
    ForceErrorAbsN force_error_abs_n Upper "|force set-point - measured force| (N)",
    PositionTAbsM position_t_abs_m Upper "|tested rod position| (m)",
    PositionDAbsM position_d_abs_m Upper "|disturbance rod position| (m)",
    ChamberPressureMaxPa chamber_pressure_max_pa Upper "highest of the four chamber pressures (Pa)",
    SupplyPressureMinPa supply_pressure_min_pa Lower "measured supply pressure (Pa)",
    ValveCommandAbsV valve_command_abs_v Upper "|either valve command| (V)",
    ForceRateAbsNS force_rate_abs_n_s Upper "|rate of change of the measured force| (N/s)",
    OscillationRmsN oscillation_rms_n Upper "force-error rms above the disturbance's frequencies, sustained 0.25 s (N): a limit cycle",
}

impl LimitId {
    /// The key a file writes the bound under.
    pub fn bound_key(self) -> &'static str {
        match self.direction() {
            Direction::Upper => "max",
            Direction::Lower => "min",
        }
    }

    /// Parses a detector name.
    pub fn parse(s: &str) -> Option<LimitId> {
        LimitId::ALL.iter().copied().find(|l| l.name() == s)
    }
}

/// The bound a raw detector gives for its direction; the other key is an error.
fn raw_bound(id: LimitId, raw: &RawLimit, path: &FieldPath, c: &mut Checker) -> Option<f64> {
    let (given, other) = match id.direction() {
        Direction::Upper => (raw.max, raw.min),
        Direction::Lower => (raw.min, raw.max),
    };
    let wrong = if id.bound_key() == "max" {
        "min"
    } else {
        "max"
    };
    c.rule(path.key(wrong), other.is_none(), || {
        format!(
            "`{}` is {} limit: it takes `{}`, not `{wrong}`",
            id.name(),
            match id.direction() {
                Direction::Upper => "an upper",
                Direction::Lower => "a lower",
            },
            id.bound_key()
        )
    });
    let b = given?;
    c.rule(path.key(id.bound_key()), b.is_finite(), || {
        format!("{b} is not a finite bound")
    });
    // every detector bounds a magnitude or a pressure: a bound ≤ 0 trips at rest
    c.rule(path.key(id.bound_key()), b > 0.0 || b.is_nan(), || {
        format!("{b} must be positive (the detector bounds a magnitude or a pressure)")
    });
    (b.is_finite() && b > 0.0).then_some(b)
}

/// The bench's limits: every detector with its bound and its action.
pub fn bench_limits(raw: &RawLimits, path: &FieldPath, c: &mut Checker) -> Limits {
    let fallback = Detector {
        bound: 0.0,
        action: Action::Estop,
    };
    let mut out = Limits {
        force_abs_n: fallback,
        force_error_abs_n: fallback,
        position_t_abs_m: fallback,
        position_d_abs_m: fallback,
        chamber_pressure_max_pa: fallback,
        supply_pressure_min_pa: fallback,
        valve_command_abs_v: fallback,
        force_rate_abs_n_s: fallback,
        oscillation_rms_n: fallback,
    };
    for &id in LimitId::ALL {
        let p = path.key(id.name());
        let Some(r) = raw.get(id) else {
            c.rule(p, false, || {
                format!(
                    "the bench must set every limit; `{}` is missing ({} = ..., action = ...)",
                    id.name(),
                    id.bound_key()
                )
            });
            continue;
        };
        let bound = raw_bound(id, &r, &p, c);
        c.rule(p.clone(), bound.is_some() || !c.ok(), || {
            format!("`{}` needs `{}`", id.name(), id.bound_key())
        });
        c.rule(p.clone(), r.action.is_some(), || {
            format!("`{}` needs an `action`", id.name())
        });
        if let Some(b) = bound {
            c.rule(p.key(id.bound_key()), b >= 0.0, || {
                format!("{b} must not be negative")
            });
        }
        if let Some(a) = r.action {
            no_hold_for_a_ring(id, a, &p, c);
        }
        *out.get_mut(id) = Detector {
            bound: bound.unwrap_or(0.0),
            action: r.action.unwrap_or(Action::Estop),
        };
    }
    out
}

/// `hold` freezes the disturbance until the value is back inside; a limit cycle is the
/// force loop's own and goes on shaking the rig through a hold (until `max_hold_s`).
fn no_hold_for_a_ring(id: LimitId, action: Action, path: &FieldPath, c: &mut Checker) {
    c.rule(
        path.key("action"),
        !(id == LimitId::OscillationRmsN && action == Action::Hold),
        || {
            "`hold` cannot end a limit cycle (it is the force loop's own, not the disturbance's): indicate, stop or estop".into()
        },
    );
}

/// The bench's limits narrowed by a profile's: each bound the tighter of the two, each action
/// the stronger. A profile that would widen a bound or weaken an action is an error.
pub fn narrow(bench: &Limits, profile: &RawLimits, path: &FieldPath, c: &mut Checker) -> Limits {
    let mut out = *bench;
    for &id in LimitId::ALL {
        let Some(r) = profile.get(id) else { continue };
        let p = path.key(id.name());
        let base = bench.get(id);
        let bound = raw_bound(id, &r, &p, c);
        c.rule(
            p.clone(),
            bound.is_some() || r.action.is_some() || !c.ok(),
            || {
                format!(
                    "`{}` gives neither `{}` nor `action`",
                    id.name(),
                    id.bound_key()
                )
            },
        );
        let d = out.get_mut(id);
        if let Some(b) = bound {
            let wider = match id.direction() {
                Direction::Upper => b > base.bound,
                Direction::Lower => b < base.bound,
            };
            c.rule(p.key(id.bound_key()), !wider, || {
                format!(
                    "{b} is wider than the bench's {}; a profile may only narrow limits",
                    base.bound
                )
            });
            if !wider {
                d.bound = b;
            }
        }
        if let Some(a) = r.action {
            no_hold_for_a_ring(id, a, &p, c);
            c.rule(p.key("action"), a >= base.action, || {
                format!(
                    "`{}` is weaker than the bench's `{}`; a profile may only strengthen actions",
                    a.name(),
                    base.action.name()
                )
            });
            d.action = d.action.max(a);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn bench() -> Limits {
        let raw: RawLimits = toml::from_str(
            r#"
            force_abs_n = { max = 8000.0, action = "stop" }
            force_error_abs_n = { max = 3000.0, action = "stop" }
            position_t_abs_m = { max = 0.02, action = "stop" }
            position_d_abs_m = { max = 0.02, action = "stop" }
            chamber_pressure_max_pa = { max = 1.05e7, action = "indicate" }
            supply_pressure_min_pa = { min = 7.0e6, action = "stop" }
            valve_command_abs_v = { max = 9.5, action = "indicate" }
            force_rate_abs_n_s = { max = 2.0e6, action = "indicate" }
            oscillation_rms_n = { max = 20.0, action = "indicate" }
            "#,
        )
        .unwrap();
        let mut c = Checker::default();
        let l = bench_limits(&raw, &FieldPath::root(), &mut c);
        assert!(c.ok(), "{:?}", c.errors);
        l
    }

    fn narrowed(profile: &str) -> Result<Limits, Vec<String>> {
        let raw: RawLimits = toml::from_str(profile).unwrap();
        let mut c = Checker::default();
        let l = narrow(&bench(), &raw, &"limits".into(), &mut c);
        c.finish(l)
            .map_err(|e| e.iter().map(|e| e.to_string()).collect())
    }

    #[test]
    fn a_profile_cannot_remove_or_blunt_a_limit() {
        // an action without a bound keeps the bench's bound
        let l = narrowed(r#"force_abs_n = { action = "estop" }"#).unwrap();
        assert_eq!(
            l.force_abs_n,
            Detector {
                bound: 8000.0,
                action: Action::Estop
            }
        );
        // NaN is no bound at all
        let e = narrowed(r#"force_abs_n = { max = nan, action = "stop" }"#).unwrap_err();
        assert_eq!(e, ["limits.force_abs_n.max: NaN is not a finite bound"]);
        // `min` on an upper limit is refused, it cannot replace `max`
        let e = narrowed(r#"force_abs_n = { min = 1.0, action = "stop" }"#).unwrap_err();
        assert_eq!(
            e,
            ["limits.force_abs_n.min: `force_abs_n` is an upper limit: it takes `max`, not `min`"]
        );
        let e = narrowed(r#"force_abs_n = { max = 9000.0 }"#).unwrap_err();
        assert_eq!(
            e,
            [
                "limits.force_abs_n.max: 9000 is wider than the bench's 8000; a profile may only narrow limits"
            ]
        );
        let e = narrowed(r#"force_abs_n = { action = "indicate" }"#).unwrap_err();
        assert_eq!(
            e,
            [
                "limits.force_abs_n.action: `indicate` is weaker than the bench's `stop`; a profile may only strengthen actions"
            ]
        );
        let e = narrowed(r#"force_abs_n = {}"#).unwrap_err();
        assert_eq!(
            e,
            ["limits.force_abs_n: `force_abs_n` gives neither `max` nor `action`"]
        );
        // a tighter lower bound is a higher one
        let l = narrowed(r#"supply_pressure_min_pa = { min = 8e6 }"#).unwrap();
        assert_eq!(l.supply_pressure_min_pa.bound, 8e6);
    }

    #[test]
    fn nan_values_trip_every_detector() {
        for &id in LimitId::ALL {
            assert!(
                bench().get(id).violated(id.direction(), f64::NAN),
                "{}",
                id.name()
            );
        }
    }

    fn arb_limit() -> impl Strategy<Value = Option<RawLimit>> {
        let bound = prop_oneof![
            Just(None),
            any::<f64>().prop_map(Some),
            (0.0..2e7f64).prop_map(Some),
        ];
        let action = prop_oneof![
            Just(None),
            Just(Some(Action::Indicate)),
            Just(Some(Action::Hold)),
            Just(Some(Action::Stop)),
            Just(Some(Action::Estop)),
        ];
        prop::option::of(
            (bound.clone(), bound, action).prop_map(|(max, min, action)| RawLimit {
                max,
                min,
                action,
            }),
        )
    }

    proptest! {
        /// Whatever a profile writes, the limits in force never let through a value the
        /// bench's limits stop, and never weaken an action.
        #[test]
        fn narrowing_never_allows_what_the_bench_forbids(
            raws in prop::collection::vec(arb_limit(), LimitId::COUNT),
            values in prop::collection::vec(any::<f64>(), 16),
        ) {
            let mut profile = RawLimits::default();
            for (id, r) in LimitId::ALL.iter().zip(&raws) {
                let slot = match id {
                    LimitId::ForceAbsN => &mut profile.force_abs_n,
                    LimitId::ForceErrorAbsN => &mut profile.force_error_abs_n,
                    LimitId::PositionTAbsM => &mut profile.position_t_abs_m,
                    LimitId::PositionDAbsM => &mut profile.position_d_abs_m,
                    LimitId::ChamberPressureMaxPa => &mut profile.chamber_pressure_max_pa,
                    LimitId::SupplyPressureMinPa => &mut profile.supply_pressure_min_pa,
                    LimitId::ValveCommandAbsV => &mut profile.valve_command_abs_v,
                    LimitId::ForceRateAbsNS => &mut profile.force_rate_abs_n_s,
                    LimitId::OscillationRmsN => &mut profile.oscillation_rms_n,
                };
                *slot = *r;
            }
            let b = bench();
            let mut c = Checker::default();
            let n = narrow(&b, &profile, &"limits".into(), &mut c);
            // even the partial result of a refused profile never widens
            for &id in LimitId::ALL {
                let (bd, nd) = (b.get(id), n.get(id));
                prop_assert!(nd.action >= bd.action);
                for &v in &values {
                    if bd.violated(id.direction(), v) {
                        prop_assert!(nd.violated(id.direction(), v), "{} lets {v} through", id.name());
                    }
                }
            }
        }
    }
}
