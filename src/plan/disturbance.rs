//! Disturbance profiles as a profile writes them, validated into trajectories: amplitudes
//! inside the stroke and the narrowed position limit, frequencies below a quarter of the loop
//! rate, finite timing, CSV tables read and checked before anything moves.

use std::path::{Path, PathBuf};

use bench_config::located::{Checker, FieldPath, num, read_text};
use bench_config::{BenchConfig, Limits};
use serde::{Deserialize, Serialize};

use crate::rt::reference::Trajectory;

/// A disturbance as a profile writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Disturbance {
    /// A sine faded in over `lead_in_s` (default one period), then `cycles` periods at full
    /// amplitude (or `duration_s` of them, rounded up to whole periods), then faded out over
    /// `lead_out_s` (default the lead-in) so that the run ends at rest.
    Sine {
        /// Amplitude of the disturbance rod's motion (X_L = −x_D).
        amplitude_mm: f64,
        /// Frequency (at most a quarter of the loop rate).
        frequency_hz: f64,
        /// Periods at full amplitude (or give `duration_s`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cycles: Option<u32>,
        /// Duration at full amplitude, rounded up to whole periods (or give `cycles`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        duration_s: Option<f64>,
        /// Fade-in from rest (default one period; not evaluated).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        lead_in_s: Option<f64>,
        /// Fade-out to rest after the full-amplitude periods (default the lead-in; not
        /// evaluated).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        lead_out_s: Option<f64>,
    },
    Step {
        /// Height of the step.
        amplitude_mm: f64,
        /// When the step comes, into the disturbance (the paper: 0.5 s).
        at_s: f64,
        /// How long the step is held after it (evaluated from the step).
        hold_s: f64,
    },
    Ramp {
        /// Where the ramp ends.
        amplitude_mm: f64,
        /// Duration of the ramp.
        duration_s: f64,
        /// Time held at the end of the ramp.
        hold_s: f64,
    },
    /// A chirp faded in at `f0_hz` over `lead_in_s` (default one period of `f0_hz`), then a
    /// linear sweep to `f1_hz` over `duration_s`, then faded out at `f1_hz` over `lead_out_s`
    /// (default the lead-in).
    Chirp {
        /// Amplitude of the sweep.
        amplitude_mm: f64,
        /// Start frequency (the fade-in plays at it).
        f0_hz: f64,
        /// End frequency of the linear sweep.
        f1_hz: f64,
        /// Duration of the sweep (its evaluation window: H1 over 8 Hann segments).
        duration_s: f64,
        /// Fade-in at f0 (default one period of f0).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        lead_in_s: Option<f64>,
        /// Fade-out at f1 after the sweep (default the lead-in; not evaluated).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        lead_out_s: Option<f64>,
    },
    /// A sum of sines at `frequencies_hz` (each a whole multiple of 1/`period_s`, Schroeder
    /// phases, the sum's peak `amplitude_mm`), faded in over `lead_in_s` (default one period
    /// of the lowest line), then `periods` whole periods: the first is left to the transient,
    /// the others are the Welch segments of the H1 estimate and its coherence; then faded out
    /// over `lead_out_s` (default the lead-in).
    Multisine {
        /// Peak of the sum of sines.
        amplitude_mm: f64,
        /// The lines, increasing, each a whole multiple of 1/period_s (1 to 64).
        frequencies_hz: Vec<f64>,
        /// The period (the lines' grid is 1/period_s; a whole number of loop cycles).
        #[serde(default = "default_period_s")]
        period_s: f64,
        /// Periods played after the fade-in; the first is left to the transient, the others are
        /// the H1's segments.
        periods: u32,
        /// Fade-in (default one period of the lowest line).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        lead_in_s: Option<f64>,
        /// Fade-out after the last period (default the lead-in; not evaluated).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        lead_out_s: Option<f64>,
    },
    /// A table `t_s,x_mm` (or `t_s,x_m`), linearly interpolated; the path is relative to the
    /// profile's folder. Read and checked by `check`.
    Csv {
        /// A `t_s,x_mm` (or `t_s,x_m`) table, relative to the profile's folder.
        file: String,
    },
}

/// A multisine's default period: a 0.1 Hz grid, the low end of the paper's band.
fn default_period_s() -> f64 {
    10.0
}

/// Most window samples a broadband run keeps for its H1 estimate (~67 min at 1 kHz, 64 MB);
/// `check` refuses a chirp or multisine whose window is longer.
pub const MAX_BROADBAND_CYCLES: u64 = 4_000_000;

/// Longest multisine period (a 0.001 Hz grid); its peak is found over one period's cycles.
pub const MAX_MULTISINE_PERIOD_S: f64 = 1000.0;

/// Most lines of a multisine (each costs a sine per cycle in the loop).
pub const MAX_MULTISINE_LINES: usize = 64;

/// A number for a label: as written when short (`0.5`, `1`), else 4 significant digits in
/// plain form (`4.944`) or scientific beyond 1e-3..1e6 (`1.320e-192`), so that a run's file
/// name stays short.
pub fn short(v: f64) -> String {
    let plain = format!("{v}");
    if plain.len() <= 10 {
        plain
    } else if (1e-3..1e6).contains(&v.abs()) {
        let decimals = (3 - v.abs().log10().floor() as i32).max(0) as usize;
        let t = format!("{v:.decimals$}");
        let t = if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.')
        } else {
            &t
        };
        t.to_string()
    } else {
        format!("{v:.3e}")
    }
}

/// Longest disturbance window (s) any single disturbance may ask for, before the bench's
/// `max_run_s` cap: keeps integer cycle counts far from overflow.
const MAX_DISTURBANCE_S: f64 = 1e7;

impl Disturbance {
    /// A short label for file names and tables.
    pub fn label(&self) -> String {
        match self {
            Disturbance::Sine {
                amplitude_mm,
                frequency_hz,
                ..
            } => format!("sine-{}mm-{}hz", short(*amplitude_mm), short(*frequency_hz)),
            Disturbance::Step { amplitude_mm, .. } => format!("step-{}mm", short(*amplitude_mm)),
            Disturbance::Ramp {
                amplitude_mm,
                duration_s,
                ..
            } => format!("ramp-{}mm-{}s", short(*amplitude_mm), short(*duration_s)),
            Disturbance::Chirp {
                amplitude_mm,
                f0_hz,
                f1_hz,
                ..
            } => format!(
                "chirp-{}mm-{}-{}hz",
                short(*amplitude_mm),
                short(*f0_hz),
                short(*f1_hz)
            ),
            Disturbance::Multisine {
                amplitude_mm,
                frequencies_hz,
                ..
            } => {
                let lo = frequencies_hz.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = frequencies_hz.iter().copied().fold(0.0, f64::max);
                format!(
                    "multisine-{}mm-{}-{}hz-{}",
                    short(*amplitude_mm),
                    short(lo),
                    short(hi),
                    frequencies_hz.len()
                )
            }
            Disturbance::Csv { file } => {
                let stem = Path::new(file)
                    .file_stem()
                    .map_or("trajectory".into(), |s| s.to_string_lossy().to_string());
                format!("csv-{stem}")
            }
        }
    }

    /// The kind name (`sine`, `step`, ...).
    pub fn kind(&self) -> &'static str {
        match self {
            Disturbance::Sine { .. } => "sine",
            Disturbance::Step { .. } => "step",
            Disturbance::Ramp { .. } => "ramp",
            Disturbance::Chirp { .. } => "chirp",
            Disturbance::Multisine { .. } => "multisine",
            Disturbance::Csv { .. } => "csv",
        }
    }

    /// Amplitude in mm (a csv table's largest |x| is only known after loading).
    pub fn amplitude_mm(&self) -> Option<f64> {
        match *self {
            Disturbance::Sine { amplitude_mm, .. }
            | Disturbance::Step { amplitude_mm, .. }
            | Disturbance::Ramp { amplitude_mm, .. }
            | Disturbance::Chirp { amplitude_mm, .. }
            | Disturbance::Multisine { amplitude_mm, .. } => Some(amplitude_mm),
            Disturbance::Csv { .. } => None,
        }
    }

    /// The frequency of a sine.
    pub fn frequency_hz(&self) -> Option<f64> {
        match *self {
            Disturbance::Sine { frequency_hz, .. } => Some(frequency_hz),
            _ => None,
        }
    }

    /// Validates against the bench and the limits in force; the trajectory when it is fine.
    /// `dir` is the profile's folder (CSV paths are relative to it).
    pub fn validate(
        &self,
        bench: &BenchConfig,
        limits: &Limits,
        dir: &Path,
        path: &FieldPath,
        c: &mut Checker,
    ) -> Option<Trajectory> {
        // the ranges checked belong to this kind's rows of the reference
        bench_config::located::in_variant(path, self.kind(), || {
            self.validate_kind(bench, limits, dir, path, c)
        })
    }

    fn validate_kind(
        &self,
        bench: &BenchConfig,
        limits: &Limits,
        dir: &Path,
        path: &FieldPath,
        c: &mut Checker,
    ) -> Option<Trajectory> {
        let before = c.errors.len();
        let quarter = 0.25 * bench.loop_().rate_hz;
        let limit_mm = limits.position_d_abs_m.bound * 1e3;
        let step_mm = position_step_mm(bench);
        if let Some(a) = self.amplitude_mm() {
            check_amplitude(a, limit_mm, step_mm, &path.key("amplitude_mm"), c);
        }
        let min_s = MIN_DURATION_CYCLES as f64 * bench.period_s();
        let traj = match *self {
            Disturbance::Sine {
                frequency_hz,
                cycles,
                duration_s,
                lead_in_s,
                lead_out_s,
                ..
            } => {
                let f = c.positive(path.key("frequency_hz"), frequency_hz, quarter);
                let n = sine_cycles(f, cycles, duration_s, path, c)?;
                let lead = lead_in(lead_in_s, f, "frequency_hz", path, c);
                let out = lead_out(lead_out_s, lead, path, c);
                let d = n as f64 / f;
                c.rule(
                    path.key("cycles"),
                    d.is_nan() || d <= MAX_DISTURBANCE_S,
                    || format!("{n} cycles at {f} Hz last {d:.0} s"),
                );
                self.trajectory(lead, lead + d, out)
            }
            Disturbance::Step { at_s, hold_s, .. } => {
                c.range(path.key("at_s"), at_s, 0.0, MAX_DISTURBANCE_S);
                c.positive(path.key("hold_s"), hold_s, MAX_DISTURBANCE_S);
                at_least(path.key("hold_s"), hold_s, min_s, c);
                self.trajectory(0.0, at_s + hold_s, 0.0)
            }
            Disturbance::Ramp {
                duration_s, hold_s, ..
            } => {
                c.positive(path.key("duration_s"), duration_s, MAX_DISTURBANCE_S);
                at_least(path.key("duration_s"), duration_s, min_s, c);
                c.range(path.key("hold_s"), hold_s, 0.0, MAX_DISTURBANCE_S);
                // no hold is 0; one shorter than the loop can play is refused
                if hold_s != 0.0 {
                    at_least(path.key("hold_s"), hold_s, min_s, c);
                }
                self.trajectory(0.0, duration_s + hold_s, 0.0)
            }
            Disturbance::Chirp {
                f0_hz,
                f1_hz,
                duration_s,
                lead_in_s,
                lead_out_s,
                ..
            } => {
                let f0 = c.positive(path.key("f0_hz"), f0_hz, quarter);
                c.positive(path.key("f1_hz"), f1_hz, quarter);
                c.positive(path.key("duration_s"), duration_s, MAX_DISTURBANCE_S);
                at_least(path.key("duration_s"), duration_s, min_s, c);
                let lead = lead_in(lead_in_s, f0, "f0_hz", path, c);
                let out = lead_out(lead_out_s, lead, path, c);
                broadband_cap(duration_s, bench, &path.key("duration_s"), c);
                self.trajectory(lead, lead + duration_s, out)
            }
            Disturbance::Multisine { .. } => self.multisine(bench, path, c),
            Disturbance::Csv { ref file } => {
                csv_trajectory(file, dir, (step_mm, limit_mm), path, c)
            }
        };
        (c.errors.len() == before).then_some(traj).flatten()
    }

    /// A multisine's checks and trajectory (`validate`'s arm).
    fn multisine(
        &self,
        bench: &BenchConfig,
        path: &FieldPath,
        c: &mut Checker,
    ) -> Option<Trajectory> {
        let Disturbance::Multisine {
            amplitude_mm,
            ref frequencies_hz,
            period_s,
            periods,
            lead_in_s,
            lead_out_s,
        } = *self
        else {
            return None;
        };
        let quarter = 0.25 * bench.loop_().rate_hz;
        let lines = multisine_lines(frequencies_hz, period_s, quarter, path, c);
        let per_period = period_s * bench.loop_().rate_hz;
        c.rule(
            path.key("period_s"),
            per_period.is_nan() || per_period <= 0.0 || per_period.round() >= MIN_PERIOD_CYCLES as f64,
            || {
                format!(
                    "period_s = {} s is fewer than {MIN_PERIOD_CYCLES} loop cycles; the smallest is {} s",
                    num(period_s),
                    num(MIN_PERIOD_CYCLES as f64 * bench.period_s())
                )
            },
        );
        c.rule(
            path.key("period_s"),
            !per_period.is_finite() || (per_period - per_period.round()).abs() < 1e-6,
            || format!("period_s = {period_s} s is not a whole number of loop cycles"),
        );
        c.rule(path.key("periods"), periods >= 2, || {
            "periods must be at least 2 (the first is left to the transient)".into()
        });
        let lowest = lines.first().copied().unwrap_or(1.0);
        let lead = lead_in(lead_in_s, lowest, "frequencies_hz", path, c);
        let out = lead_out(lead_out_s, lead, path, c);
        let d = f64::from(periods) * period_s;
        c.rule(
            path.key("periods"),
            d.is_nan() || d <= MAX_DISTURBANCE_S,
            || format!("{periods} periods of {period_s} s last {d:.0} s"),
        );
        broadband_cap(d - period_s, bench, &path.key("periods"), c);
        let a_m = amplitude_mm * 1e-3;
        let ts = bench.period_s();
        Some(crate::rt::reference::multisine(
            a_m,
            &lines,
            period_s,
            ts,
            lead,
            lead + d,
            out,
        ))
    }

    /// The trajectory of a parametric disturbance whose full part ends at `duration_s`
    /// (then fades out over `lead_out_s`, a periodic one).
    fn trajectory(&self, lead_s: f64, duration_s: f64, lead_out_s: f64) -> Option<Trajectory> {
        Some(match *self {
            Disturbance::Sine {
                amplitude_mm,
                frequency_hz,
                ..
            } => Trajectory::Sine {
                a_m: amplitude_mm * 1e-3,
                f_hz: frequency_hz,
                lead_s,
                duration_s,
                lead_out_s,
            },
            Disturbance::Step {
                amplitude_mm, at_s, ..
            } => Trajectory::Step {
                a_m: amplitude_mm * 1e-3,
                at_s,
                duration_s,
            },
            Disturbance::Ramp {
                amplitude_mm,
                duration_s: ramp_s,
                ..
            } => Trajectory::Ramp {
                a_m: amplitude_mm * 1e-3,
                ramp_s,
                duration_s,
            },
            Disturbance::Chirp {
                amplitude_mm,
                f0_hz,
                f1_hz,
                ..
            } => Trajectory::Chirp {
                a_m: amplitude_mm * 1e-3,
                f0_hz,
                f1_hz,
                lead_s,
                duration_s,
                lead_out_s,
            },
            Disturbance::Multisine { .. } | Disturbance::Csv { .. } => return None,
        })
    }
}

/// Full-amplitude periods of a sine: `cycles`, or `duration_s` rounded up to whole periods;
/// exactly one of them.
fn sine_cycles(
    f: f64,
    cycles: Option<u32>,
    duration_s: Option<f64>,
    path: &FieldPath,
    c: &mut Checker,
) -> Option<u32> {
    match (cycles, duration_s) {
        (Some(n), None) => {
            c.rule(path.key("cycles"), n >= 1, || {
                "cycles must be at least 1".into()
            });
            Some(n)
        }
        (None, Some(d)) => {
            let d = c.positive(path.key("duration_s"), d, MAX_DISTURBANCE_S);
            let n = (d * f).ceil().max(1.0);
            (n.is_finite() && n <= u32::MAX as f64).then_some(n as u32)
        }
        (Some(_), Some(_)) => {
            c.rule(path.key("duration_s"), false, || {
                "give `cycles` or `duration_s`, not both".into()
            });
            None
        }
        (None, None) => {
            c.rule(path.clone(), false, || {
                "a sine needs `cycles` or `duration_s`".into()
            });
            None
        }
    }
}

/// The fade-in: `lead_in_s` if given (0 for none), else one period of `f` (checked too: a
/// tiny `f` would make it endless). `f_key` names the frequency the default comes from.
fn lead_in(lead_in_s: Option<f64>, f: f64, f_key: &str, path: &FieldPath, c: &mut Checker) -> f64 {
    match lead_in_s {
        Some(l) => c.range(path.key("lead_in_s"), l, 0.0, MAX_DISTURBANCE_S),
        None => {
            let l = 1.0 / f;
            // a frequency that is not positive already has its own error
            let valid = f > 0.0 && f.is_finite();
            c.rule(path.key(f_key), !valid || l <= MAX_DISTURBANCE_S, || {
                format!(
                    "{f_key} = {} makes the default lead-in (one period) {}; set lead_in_s or raise {f_key}",
                    short(f),
                    super::budget::human_s(l)
                )
            });
            l
        }
    }
}

/// The fade-out: `lead_out_s` if given (0 for none), else as long as the lead-in.
fn lead_out(lead_out_s: Option<f64>, lead_in_s: f64, path: &FieldPath, c: &mut Checker) -> f64 {
    match lead_out_s {
        Some(l) => c.range(path.key("lead_out_s"), l, 0.0, MAX_DISTURBANCE_S),
        None => lead_in_s,
    }
}

/// A CSV table's trajectory, read and checked against the stroke and the position limit.
fn csv_trajectory(
    file: &str,
    dir: &Path,
    (step_mm, limit_mm): (f64, f64),
    path: &FieldPath,
    c: &mut Checker,
) -> Option<Trajectory> {
    let t = load_table(&resolve(dir, file))
        .map_err(|e| c.rule(path.key("file"), false, || e.to_string()))
        .ok()?;
    let peak_mm = t.peak_abs_m() * 1e3;
    c.rule(path.key("file"), peak_mm >= step_mm, || {
        format!("{file}: |x| reaches only {} mm, less than one step of the disturbance rod's position sensor ({} mm); it would play as nothing", num(peak_mm), num(step_mm))
    });
    c.rule(path.key("file"), peak_mm <= limit_mm.min(25.0), || {
        format!("{file}: |x| reaches {peak_mm} mm, beyond the position limit {limit_mm} mm")
    });
    c.rule(
        path.key("file"),
        t.duration_s() <= MAX_DISTURBANCE_S,
        || format!("{file}: lasts {} s", t.duration_s()),
    );
    Some(t)
}

/// A chirp's or multisine's evaluation window of `window_s` fits the samples its H1
/// estimate keeps.
fn broadband_cap(window_s: f64, bench: &BenchConfig, p: &FieldPath, c: &mut Checker) {
    let cap = MAX_BROADBAND_CYCLES;
    let cycles = window_s * bench.loop_().rate_hz;
    c.rule(p.clone(), !cycles.is_finite() || cycles <= cap as f64, || {
        format!(
            "the evaluation window lasts {} ({cycles:.0} cycles); a frequency response keeps at most {cap}",
            super::budget::human_s(window_s)
        )
    });
}

/// A multisine's lines: 1..=64, increasing, each positive, at most a quarter of the loop rate
/// and a whole multiple of 1/`period_s`; the period a whole number of cycles (its segments are
/// whole periods). Returns them (empty when refused).
fn multisine_lines(
    f: &[f64],
    period_s: f64,
    quarter_hz: f64,
    path: &FieldPath,
    c: &mut Checker,
) -> Vec<f64> {
    let before = c.errors.len();
    let p = c.positive(path.key("period_s"), period_s, MAX_MULTISINE_PERIOD_S);
    let key = path.key("frequencies_hz");
    c.rule(
        key.clone(),
        (1..=MAX_MULTISINE_LINES).contains(&f.len()),
        || {
            format!(
                "a multisine needs 1 to {MAX_MULTISINE_LINES} frequencies, got {}",
                f.len()
            )
        },
    );
    for (i, &fi) in f.iter().enumerate() {
        c.positive(key.index(i), fi, quarter_hz);
        let k = fi * p;
        let grid_fits = 1.0 / p <= quarter_hz;
        c.rule(key.index(i), !(k > 0.0 && grid_fits) || k.round() >= 1.0, || {
            format!(
                "{} Hz is below the period's grid (1/period_s = {} Hz); the lowest line is 1/period_s",
                num(fi),
                short(1.0 / p)
            )
        });
        c.rule(key.index(i), !k.is_finite() || (k - k.round()).abs() < 1e-6 * k.max(1.0), || {
            format!(
                "{fi} Hz is not a whole multiple of 1/period_s = {} Hz (the lines must sit on the period's grid)",
                short(1.0 / p)
            )
        });
        c.rule(key.index(i), i == 0 || fi > f[i - 1], || {
            "frequencies must increase".into()
        });
    }
    if c.errors.len() == before {
        f.to_vec()
    } else {
        Vec::new()
    }
}

/// A non-zero finite amplitude inside the stroke half and the narrowed position limit.
/// The fewest loop cycles of a multisine's period (its highest line is at most a quarter of
/// the loop rate, so its period holds at least four cycles).
pub const MIN_PERIOD_CYCLES: u64 = 4;

/// The fewest loop cycles a hold, ramp or sweep may last (a shorter one plays as nothing).
pub const MIN_DURATION_CYCLES: u64 = 10;

/// One step of the disturbance rod's position sensor as its TPDO scales it, in mm: the
/// smallest movement the loop can see.
pub fn position_step_mm(bench: &BenchConfig) -> f64 {
    bench.tpdo_layouts()[drivers::nodes::Device::PositionD]
        .field(drivers::pdo::Quantity::Position)
        .map_or(0.0, |s| {
            // the factor in mm, rounded to 12 digits (1e-7 m is 1e-4 mm, not 9.999…e-5)
            let mm = s.factor.abs() * 1e3;
            format!("{mm:.11e}").parse().unwrap_or(mm)
        })
}

/// `v` (seconds, already checked to be a positive number) is at least `min_s`.
fn at_least(p: FieldPath, v: f64, min_s: f64, c: &mut Checker) {
    c.rule(
        p,
        v.is_nan() || v <= 0.0 || v >= min_s * (1.0 - 1e-9),
        || {
            format!(
                "{} s is fewer than {MIN_DURATION_CYCLES} loop cycles; the smallest is {} s",
                num(v),
                num(min_s)
            )
        },
    );
}

fn check_amplitude(a: f64, limit_mm: f64, step_mm: f64, p: &FieldPath, c: &mut Checker) {
    c.rule(p.clone(), a.is_finite(), || {
        format!("amplitude_mm must be a finite number of mm, got {a}")
    });
    c.rule(p.clone(), a != 0.0, || {
        "amplitude_mm must not be 0 (no motion: nothing to measure)".into()
    });
    c.rule(p.clone(), !a.is_finite() || a == 0.0 || a.abs() >= step_mm, || {
        format!(
            "amplitude {} mm is less than one step of the disturbance rod's position sensor; the smallest is {} mm",
            num(a),
            num(step_mm)
        )
    });
    c.rule(p.clone(), !a.is_finite() || a.abs() <= 25.0, || {
        format!("amplitude {a} mm is outside the ±25 mm stroke half")
    });
    c.rule(
        p.clone(),
        !a.is_finite() || a.abs() > 25.0 || a.abs() <= limit_mm,
        || format!("amplitude {a} mm exceeds the position limit position_d_abs_m = {limit_mm} mm"),
    );
}

/// A path from a profile, relative to the profile's folder unless absolute.
pub fn resolve(dir: &Path, file: &str) -> PathBuf {
    let p = Path::new(file);
    if p.is_absolute() {
        p.into()
    } else {
        dir.join(p)
    }
}

/// A trajectory table that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error(transparent)]
    File(#[from] bench_config::located::ConfigError),
    #[error("{}: {source}", file.display())]
    Csv {
        file: PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("{}:1: the header must name the columns and their units: `t_s,x_mm` or `t_s,x_m`, got `{got}`", file.display())]
    Header { file: PathBuf, got: String },
    #[error("{}:{line}: expected two finite numbers {header}", file.display())]
    Number {
        file: PathBuf,
        line: usize,
        header: String,
    },
    #[error("{}:{line}: time must not be negative", file.display())]
    NegativeTime { file: PathBuf, line: usize },
    #[error("{}:{line}: time must increase", file.display())]
    NotIncreasing { file: PathBuf, line: usize },
    #[error("{}: needs at least two rows", file.display())]
    TooShort { file: PathBuf },
}

/// Reads a trajectory table: header `t_s,x_mm` or `t_s,x_m`, finite numbers, time from 0 or
/// later and strictly increasing, at least two rows.
pub fn load_table(file: &Path) -> Result<Trajectory, TableError> {
    let text = read_text(file)?;
    let csv_err = |source| TableError::Csv {
        file: file.into(),
        source,
    };
    let mut rd = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(text.as_bytes());
    let header: Vec<String> = rd
        .headers()
        .map_err(csv_err)?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let scale = match header.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        ["t_s", "x_mm"] => 1e-3,
        ["t_s", "x_m"] => 1.0,
        _ => {
            return Err(TableError::Header {
                file: file.into(),
                got: header.join(","),
            });
        }
    };
    let (mut t_s, mut x_m) = (Vec::new(), Vec::new());
    for (i, rec) in rd.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(csv_err)?;
        let num = |k: usize| {
            rec.get(k)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| TableError::Number {
                    file: file.into(),
                    line,
                    header: header.join(","),
                })
        };
        let (t, x) = (num(0)?, num(1)?);
        if t < 0.0 {
            return Err(TableError::NegativeTime {
                file: file.into(),
                line,
            });
        }
        if t_s.last().is_some_and(|&p| t <= p) {
            return Err(TableError::NotIncreasing {
                file: file.into(),
                line,
            });
        }
        t_s.push(t);
        x_m.push(x * scale);
    }
    if t_s.len() < 2 {
        return Err(TableError::TooShort { file: file.into() });
    }
    Ok(Trajectory::Table { t_s, x_m })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_keep_short_numbers_and_shorten_long_ones() {
        let c = Disturbance::Chirp {
            amplitude_mm: -0.968,
            f0_hz: 1.3202428078770992e-192,
            f1_hz: 4.9437999999999995,
            duration_s: 1.0,
            lead_in_s: None,
            lead_out_s: None,
        };
        assert_eq!(c.label(), "chirp--0.968mm-1.320e-192-4.944hz");
        let s = Disturbance::Sine {
            amplitude_mm: 1.0,
            frequency_hz: 0.5,
            cycles: Some(2),
            duration_s: None,
            lead_in_s: None,
            lead_out_s: None,
        };
        assert_eq!(s.label(), "sine-1mm-0.5hz");
    }

    #[test]
    fn csv_tables_name_their_units_and_refuse_bad_rows() {
        let dir = std::env::temp_dir().join(format!("hivc-ref-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, body: &str| {
            let p = dir.join(name);
            std::fs::write(&p, body).unwrap();
            p
        };
        let t = load_table(&write("ok.csv", "t_s,x_mm\n0,0\n1,2\n2,2\n")).unwrap();
        assert!((t.at(0.5).x_m - 1e-3).abs() < 1e-12);
        let t = load_table(&write("m.csv", "t_s,x_m\n0,0\n1,0.002\n")).unwrap();
        assert!((t.at(1.0).x_m - 2e-3).abs() < 1e-12);
        for (name, body, want) in [
            (
                "order.csv",
                "t_s,x_mm\n0,0\n0,1\n",
                "order.csv:3: time must increase",
            ),
            (
                "nan.csv",
                "t_s,x_mm\n0,0\n1,nan\n",
                "nan.csv:3: expected two finite numbers t_s,x_mm",
            ),
            (
                "inf.csv",
                "t_s,x_mm\n0,0\ninf,1\n",
                "inf.csv:3: expected two finite numbers t_s,x_mm",
            ),
            (
                "neg.csv",
                "t_s,x_mm\n-1,0\n1,1\n",
                "neg.csv:2: time must not be negative",
            ),
            (
                "hdr.csv",
                "time,pos\n0,0\n1,1\n",
                "hdr.csv:1: the header must name the columns and their units: `t_s,x_mm` or `t_s,x_m`, got `time,pos`",
            ),
            (
                "short.csv",
                "t_s,x_mm\n0,0\n",
                "short.csv: needs at least two rows",
            ),
        ] {
            let e = load_table(&write(name, body)).unwrap_err().to_string();
            assert!(e.ends_with(want), "{name}: {e}");
        }
        let e = load_table(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: a device, not a regular file; a configuration or trajectory file must be one"
        );
    }
}
