//! Disturbance profiles and their trajectories: pure functions of bench time. Trigonometry
//! comes from the `libm` crate so the references are the same bits on every CPU.
//!
//! Positions are the disturbance rod's displacement x_D from mid-stroke, positive toward the
//! tested cylinder (compressing the sensor); the paper's X_L is −x_D.

use serde::{Deserialize, Serialize};

use crate::config::BenchConfig;

/// A disturbance as a profile writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Disturbance {
    Sine {
        amplitude_mm: f64,
        frequency_hz: f64,
        cycles: u32,
    },
    Step {
        amplitude_mm: f64,
        at_s: f64,
        hold_s: f64,
    },
    Ramp {
        amplitude_mm: f64,
        duration_s: f64,
        hold_s: f64,
    },
    Chirp {
        amplitude_mm: f64,
        f0_hz: f64,
        f1_hz: f64,
        duration_s: f64,
    },
    /// Two columns `t_s,x_mm`, linearly interpolated; the file is read before the run.
    Csv { file: String },
}

impl Disturbance {
    /// A short label for file names and tables.
    pub fn label(&self) -> String {
        match self {
            Disturbance::Sine {
                amplitude_mm,
                frequency_hz,
                ..
            } => format!("sine-{amplitude_mm}mm-{frequency_hz}hz"),
            Disturbance::Step { amplitude_mm, .. } => format!("step-{amplitude_mm}mm"),
            Disturbance::Ramp {
                amplitude_mm,
                duration_s,
                ..
            } => format!("ramp-{amplitude_mm}mm-{duration_s}s"),
            Disturbance::Chirp {
                amplitude_mm,
                f0_hz,
                f1_hz,
                ..
            } => format!("chirp-{amplitude_mm}mm-{f0_hz}-{f1_hz}hz"),
            Disturbance::Csv { file } => format!("csv-{}", file.rsplit('/').next().unwrap_or(file)),
        }
    }

    /// The kind name (`sine`, `step`, ...).
    pub fn kind(&self) -> &'static str {
        match self {
            Disturbance::Sine { .. } => "sine",
            Disturbance::Step { .. } => "step",
            Disturbance::Ramp { .. } => "ramp",
            Disturbance::Chirp { .. } => "chirp",
            Disturbance::Csv { .. } => "csv",
        }
    }

    /// Amplitude in mm (largest |x| of a csv file is only known after loading).
    pub fn amplitude_mm(&self) -> Option<f64> {
        match *self {
            Disturbance::Sine { amplitude_mm, .. }
            | Disturbance::Step { amplitude_mm, .. }
            | Disturbance::Ramp { amplitude_mm, .. }
            | Disturbance::Chirp { amplitude_mm, .. } => Some(amplitude_mm),
            Disturbance::Csv { .. } => None,
        }
    }

    /// Refuses amplitudes outside the stroke or the position limit, and nonsense timing.
    pub fn validate(&self, bench: &BenchConfig) -> Result<(), String> {
        let limit_mm = bench
            .limits
            .get("position_d_abs_m")
            .and_then(|l| l.max)
            .unwrap_or(0.025)
            * 1e3;
        if let Some(a) = self.amplitude_mm() {
            if !a.is_finite() || a == 0.0 {
                return Err(format!("amplitude_mm must be a non-zero number, got {a}"));
            }
            if a.abs() > 25.0 {
                return Err(format!(
                    "amplitude {a} mm is outside the ±25 mm stroke half"
                ));
            }
            if a.abs() > limit_mm {
                return Err(format!(
                    "amplitude {a} mm exceeds the position limit position_d_abs_m = {limit_mm} mm"
                ));
            }
        }
        let positive = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be positive, got {v}"))
            }
        };
        match *self {
            Disturbance::Sine {
                frequency_hz,
                cycles,
                ..
            } => {
                positive("frequency_hz", frequency_hz)?;
                if frequency_hz > 0.25 * bench.loop_.rate_hz {
                    return Err(format!(
                        "frequency {frequency_hz} Hz is above a quarter of the loop rate"
                    ));
                }
                if cycles == 0 {
                    return Err("cycles must be at least 1".into());
                }
            }
            Disturbance::Step { at_s, hold_s, .. } => {
                if at_s < 0.0 {
                    return Err(format!("at_s must not be negative, got {at_s}"));
                }
                positive("hold_s", hold_s)?;
            }
            Disturbance::Ramp {
                duration_s, hold_s, ..
            } => {
                positive("duration_s", duration_s)?;
                if hold_s < 0.0 {
                    return Err(format!("hold_s must not be negative, got {hold_s}"));
                }
            }
            Disturbance::Chirp {
                f0_hz,
                f1_hz,
                duration_s,
                ..
            } => {
                positive("f0_hz", f0_hz)?;
                positive("f1_hz", f1_hz)?;
                positive("duration_s", duration_s)?;
            }
            Disturbance::Csv { ref file } => {
                let t = Trajectory::load_csv(file)?;
                if let Trajectory::Table { x_m, .. } = &t {
                    let peak_mm = x_m.iter().fold(0.0f64, |m, x| m.max(x.abs())) * 1e3;
                    if peak_mm > limit_mm.min(25.0) {
                        return Err(format!(
                            "{file}: |x| reaches {peak_mm} mm, beyond the position limit {limit_mm} mm"
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// A disturbance ready to evaluate (a csv file loaded).
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    Sine {
        a_m: f64,
        f_hz: f64,
        duration_s: f64,
    },
    Step {
        a_m: f64,
        at_s: f64,
        duration_s: f64,
    },
    Ramp {
        a_m: f64,
        ramp_s: f64,
        duration_s: f64,
    },
    Chirp {
        a_m: f64,
        f0_hz: f64,
        f1_hz: f64,
        duration_s: f64,
    },
    Table {
        t_s: Vec<f64>,
        x_m: Vec<f64>,
    },
}

/// Position and velocity of the reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefPoint {
    pub x_m: f64,
    pub v_m_s: f64,
}

impl Trajectory {
    /// Prepares a disturbance (reads a csv file).
    pub fn new(d: &Disturbance) -> Result<Self, String> {
        Ok(match *d {
            Disturbance::Sine {
                amplitude_mm,
                frequency_hz,
                cycles,
            } => Trajectory::Sine {
                a_m: amplitude_mm * 1e-3,
                f_hz: frequency_hz,
                duration_s: cycles as f64 / frequency_hz,
            },
            Disturbance::Step {
                amplitude_mm,
                at_s,
                hold_s,
            } => Trajectory::Step {
                a_m: amplitude_mm * 1e-3,
                at_s,
                duration_s: at_s + hold_s,
            },
            Disturbance::Ramp {
                amplitude_mm,
                duration_s,
                hold_s,
            } => Trajectory::Ramp {
                a_m: amplitude_mm * 1e-3,
                ramp_s: duration_s,
                duration_s: duration_s + hold_s,
            },
            Disturbance::Chirp {
                amplitude_mm,
                f0_hz,
                f1_hz,
                duration_s,
            } => Trajectory::Chirp {
                a_m: amplitude_mm * 1e-3,
                f0_hz,
                f1_hz,
                duration_s,
            },
            Disturbance::Csv { ref file } => Self::load_csv(file)?,
        })
    }

    fn load_csv(file: &str) -> Result<Self, String> {
        let mut rd = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_path(file)
            .map_err(|e| format!("{file}: {e}"))?;
        let (mut t_s, mut x_m) = (Vec::new(), Vec::new());
        for (i, rec) in rd.records().enumerate() {
            let rec = rec.map_err(|e| format!("{file}: {e}"))?;
            let num = |k: usize| -> Result<f64, String> {
                rec.get(k)
                    .and_then(|s| s.trim().parse().ok())
                    .ok_or_else(|| format!("{file}:{}: expected two numbers t_s,x_mm", i + 2))
            };
            let (t, x) = (num(0)?, num(1)?);
            if t_s.last().is_some_and(|&p| t <= p) {
                return Err(format!("{file}:{}: time must increase", i + 2));
            }
            t_s.push(t);
            x_m.push(x * 1e-3);
        }
        if t_s.len() < 2 {
            return Err(format!("{file}: needs at least two rows"));
        }
        Ok(Trajectory::Table { t_s, x_m })
    }

    /// Length of the disturbance window.
    pub fn duration_s(&self) -> f64 {
        match self {
            Trajectory::Sine { duration_s, .. }
            | Trajectory::Step { duration_s, .. }
            | Trajectory::Ramp { duration_s, .. }
            | Trajectory::Chirp { duration_s, .. } => *duration_s,
            Trajectory::Table { t_s, .. } => *t_s.last().unwrap_or(&0.0),
        }
    }

    /// The reference at `t_s` into the window (held at its last value after the end).
    pub fn at(&self, t_s: f64) -> RefPoint {
        use std::f64::consts::TAU;
        let t = t_s.clamp(0.0, self.duration_s());
        let moving = t_s >= 0.0 && t_s <= self.duration_s();
        let p = match *self {
            Trajectory::Sine { a_m, f_hz, .. } => RefPoint {
                x_m: a_m * libm::sin(TAU * f_hz * t),
                v_m_s: a_m * TAU * f_hz * libm::cos(TAU * f_hz * t),
            },
            Trajectory::Step { a_m, at_s, .. } => RefPoint {
                x_m: if t >= at_s { a_m } else { 0.0 },
                v_m_s: 0.0,
            },
            Trajectory::Ramp { a_m, ramp_s, .. } => {
                if t < ramp_s {
                    RefPoint {
                        x_m: a_m * t / ramp_s,
                        v_m_s: a_m / ramp_s,
                    }
                } else {
                    RefPoint {
                        x_m: a_m,
                        v_m_s: 0.0,
                    }
                }
            }
            Trajectory::Chirp {
                a_m,
                f0_hz,
                f1_hz,
                duration_s,
            } => {
                let k = (f1_hz - f0_hz) / duration_s;
                let phase = TAU * (f0_hz * t + 0.5 * k * t * t);
                RefPoint {
                    x_m: a_m * libm::sin(phase),
                    v_m_s: a_m * TAU * (f0_hz + k * t) * libm::cos(phase),
                }
            }
            Trajectory::Table { ref t_s, ref x_m } => {
                let i = t_s.partition_point(|&x| x <= t).clamp(1, t_s.len() - 1);
                let (t0, t1, x0, x1) = (t_s[i - 1], t_s[i], x_m[i - 1], x_m[i]);
                let v = (x1 - x0) / (t1 - t0);
                RefPoint {
                    x_m: x0 + v * (t - t0).clamp(0.0, t1 - t0),
                    v_m_s: v,
                }
            }
        };
        if moving {
            p
        } else {
            RefPoint {
                x_m: p.x_m,
                v_m_s: 0.0,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sine_velocity_is_the_derivative_of_position() {
        let t = Trajectory::new(&Disturbance::Sine {
            amplitude_mm: 2.0,
            frequency_hz: 1.0,
            cycles: 3,
        })
        .unwrap();
        assert_eq!(t.duration_s(), 3.0);
        for k in 1..200 {
            let s = k as f64 * 0.0137;
            let h = 1e-6;
            let num = (t.at(s + h).x_m - t.at(s - h).x_m) / (2.0 * h);
            assert!((num - t.at(s).v_m_s).abs() < 1e-6);
        }
        assert_eq!(t.at(5.0).v_m_s, 0.0);
    }

    #[test]
    fn step_ramp_and_chirp_shapes() {
        let s = Trajectory::new(&Disturbance::Step {
            amplitude_mm: 1.0,
            at_s: 0.5,
            hold_s: 1.0,
        })
        .unwrap();
        assert_eq!(
            (s.at(0.49).x_m, s.at(0.5).x_m, s.duration_s()),
            (0.0, 1e-3, 1.5)
        );
        let r = Trajectory::new(&Disturbance::Ramp {
            amplitude_mm: 2.0,
            duration_s: 1.0,
            hold_s: 0.5,
        })
        .unwrap();
        assert!((r.at(0.5).x_m - 1e-3).abs() < 1e-12 && (r.at(0.5).v_m_s - 2e-3).abs() < 1e-12);
        let c = Trajectory::new(&Disturbance::Chirp {
            amplitude_mm: 1.0,
            f0_hz: 0.5,
            f1_hz: 2.0,
            duration_s: 4.0,
        })
        .unwrap();
        assert!(c.at(1.3).x_m.abs() <= 1e-3);
    }

    #[test]
    fn csv_trajectories_interpolate_and_refuse_bad_files() {
        let dir = std::env::temp_dir().join(format!("hivc-ref-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ok = dir.join("ok.csv");
        std::fs::write(&ok, "t_s,x_mm\n0,0\n1,2\n2,2\n").unwrap();
        let t = Trajectory::new(&Disturbance::Csv {
            file: ok.display().to_string(),
        })
        .unwrap();
        assert!((t.at(0.5).x_m - 1e-3).abs() < 1e-12);
        assert!((t.at(0.5).v_m_s - 2e-3).abs() < 1e-12);
        let bad = dir.join("bad.csv");
        std::fs::write(&bad, "t_s,x_mm\n0,0\n0,1\n").unwrap();
        let e = Trajectory::new(&Disturbance::Csv {
            file: bad.display().to_string(),
        })
        .unwrap_err();
        assert!(e.ends_with("bad.csv:3: time must increase"), "{e}");
    }
}
