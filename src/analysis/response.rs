//! Broadband frequency response of the dynamic compliance: the H1 estimate
//! Z = S_xy / S_xx and the coherence γ² = |S_xy|² / (S_xx·S_yy), Welch-averaged over
//! segments of the evaluation window, x = X_L (m) and y = the force error (N).
//!
//! Pure functions of the recorded samples. The spectra are DFTs evaluated at the requested
//! frequencies only (a phasor recurrence per frequency, no FFT): the same bits on every CPU
//! (an FFT crate picks SIMD kernels at run time), and a chirp's few dozen frequencies cost
//! less than a full transform of a long segment.

use serde::{Deserialize, Serialize};

/// The model's Z_sf at one frequency, in the measurement's terms (force error over X_L).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModelPoint {
    pub magnitude_n_per_mm: f64,
    pub phase_deg: f64,
    /// |Z_sf¹|: the natural compliance (valve held still).
    pub natural_n_per_mm: f64,
    /// |Z_sf²|: the closed-loop part, from 1/Z_sf = 1/Z_sf¹ + 1/Z_sf².
    pub closed_loop_n_per_mm: f64,
}

/// How the window is cut into segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segments {
    /// Samples per segment.
    pub len: usize,
    /// Samples from one segment's start to the next (`len / 2`: 50 % overlap).
    pub hop: usize,
    /// A Hann window (a chirp); none (rectangular) for a periodic excitation whose
    /// segments are whole periods (a multisine: no leakage at its lines).
    pub hann: bool,
}

/// The excitation a broadband estimate was made from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    SteppedSine,
    Chirp,
    Multisine,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::SteppedSine => "stepped_sine",
            Method::Chirp => "chirp",
            Method::Multisine => "multisine",
        }
    }
}

/// Z_sf at one frequency from a broadband run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub frequency_hz: f64,
    pub magnitude_n_per_mm: f64,
    pub phase_deg: f64,
    /// γ² in 0..1 (1: the error at this frequency is all explained by X_L); none from a
    /// single segment (nothing to average).
    pub coherence: Option<f64>,
    /// The linearised bench's Z_sf at this frequency in this mode (`host::model`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelPoint>,
}

/// A broadband run's estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Broadband {
    pub method: Method,
    pub segments: usize,
    pub points: Vec<Point>,
}

/// A complex number as (re, im): only products and sums are needed.
#[derive(Debug, Clone, Copy, Default)]
struct C(f64, f64);

impl C {
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn norm2(self) -> f64 {
        self.0 * self.0 + self.1 * self.1
    }
}

/// Hann weight of sample `n` of `len` (periodic form, the one Welch uses).
fn hann(n: usize, len: usize) -> f64 {
    0.5 - 0.5 * libm::cos(std::f64::consts::TAU * n as f64 / len as f64)
}

/// `v` less its mean, weighted by `w` (one segment, prepared once for every frequency).
fn prepared(v: &[f64], w: &[f64]) -> Vec<f64> {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    v.iter().zip(w).map(|(x, wk)| (x - mean) * wk).collect()
}

/// The DFTs of two prepared segments at normalised frequency `f_hz / fs_hz`, in one pass
/// (they share the phasor).
fn dft2(x: &[f64], y: &[f64], f_over_fs: f64) -> (C, C) {
    let theta = -std::f64::consts::TAU * f_over_fs;
    let step = C(libm::cos(theta), libm::sin(theta));
    let mut rot = C(1.0, 0.0);
    let (mut ax, mut ay) = (C::default(), C::default());
    for (k, (a, b)) in x.iter().zip(y).enumerate() {
        ax = C(ax.0 + a * rot.0, ax.1 + a * rot.1);
        ay = C(ay.0 + b * rot.0, ay.1 + b * rot.1);
        rot = rot.mul(step);
        // the recurrence drifts by ~1e-16 per step; re-anchor it now and then
        if k % 1024 == 1023 {
            let t = theta * (k + 1) as f64;
            rot = C(libm::cos(t), libm::sin(t));
        }
    }
    (ax, ay)
}

/// H1 and coherence of y against x at each of `freqs_hz`, Welch-averaged over the segments
/// of `seg`; none when not even one segment fits or a spectrum is empty. With a single
/// segment there is no average, so no coherence (it would be 1 whatever the noise).
pub fn h1(
    x: &[f64],
    y: &[f64],
    fs_hz: f64,
    seg: Segments,
    freqs_hz: &[f64],
    method: Method,
) -> Option<Broadband> {
    let n = x.len().min(y.len());
    if seg.len < 2 || seg.hop == 0 || n < seg.len {
        return None;
    }
    let w: Vec<f64> = (0..seg.len)
        .map(|k| if seg.hann { hann(k, seg.len) } else { 1.0 })
        .collect();
    let segments: Vec<(Vec<f64>, Vec<f64>)> = (0..=(n - seg.len))
        .step_by(seg.hop)
        .map(|s| {
            (
                prepared(&x[s..s + seg.len], &w),
                prepared(&y[s..s + seg.len], &w),
            )
        })
        .collect();
    let averaged = segments.len() >= 2;
    let mut points = Vec::with_capacity(freqs_hz.len());
    for &f in freqs_hz {
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, C::default());
        for (xs, ys) in &segments {
            let (xf, yf) = dft2(xs, ys, f / fs_hz);
            sxx += xf.norm2();
            syy += yf.norm2();
            // conj(X)·Y
            sxy = C(
                sxy.0 + xf.0 * yf.0 + xf.1 * yf.1,
                sxy.1 + xf.0 * yf.1 - xf.1 * yf.0,
            );
        }
        if !(sxx > 0.0 && syy.is_finite() && sxx.is_finite()) {
            continue;
        }
        let z = C(sxy.0 / sxx, sxy.1 / sxx);
        let coherence = if syy > 0.0 {
            (sxy.norm2() / (sxx * syy)).min(1.0)
        } else {
            0.0
        };
        points.push(Point {
            frequency_hz: f,
            magnitude_n_per_mm: z.norm2().sqrt() * 1e-3,
            phase_deg: libm::atan2(z.1, z.0).to_degrees(),
            coherence: averaged.then_some(coherence),
            model: None,
        });
    }
    (!points.is_empty()).then_some(Broadband {
        method,
        segments: segments.len(),
        points,
    })
}

/// Frequencies from `f0` to `f1` (Hz), `per_decade` per decade on a log scale, both ends in.
pub fn log_grid(f0_hz: f64, f1_hz: f64, per_decade: usize) -> Vec<f64> {
    if !(f0_hz > 0.0 && f1_hz >= f0_hz && f1_hz.is_finite()) || per_decade == 0 {
        return Vec::new();
    }
    let decades = libm::log10(f1_hz / f0_hz);
    let steps = (decades * per_decade as f64).ceil().max(1.0) as usize;
    (0..=steps)
        .map(|k| f0_hz * libm::pow(10.0, decades * k as f64 / steps as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// A deterministic ±0.5 uniform noise (an LCG), no crate needed for a test.
    fn noise(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }

    /// A known linear system: a first-order lag G(s) = K/(1 + s/ωc) driven by a chirp and by
    /// a multisine, noise on the output: H1 is within 0.5 dB and 3° of G, the coherence high
    /// where the input has power and low where it has none.
    #[test]
    fn h1_recovers_a_known_first_order_system() {
        let (fs, k_n_per_m, wc) = (1000.0, 50e3, TAU * 2.0);
        let g = |f: f64| {
            let (re, im) = (1.0, f * TAU / wc);
            let d = re * re + im * im;
            (k_n_per_m * re / d, -k_n_per_m * im / d)
        };
        // the system, discretised by Tustin: y' = ωc (K x − y)
        let simulate = |x: &[f64], seed: &mut u64| -> Vec<f64> {
            let (a, mut y, mut xp) = (wc / fs / 2.0, 0.0f64, 0.0);
            x.iter()
                .map(|&xk| {
                    let yn = (y * (1.0 - a) + a * k_n_per_m * (xk + xp)) / (1.0 + a);
                    (y, xp) = (yn, xk);
                    yn + 5.0 * noise(seed)
                })
                .collect()
        };
        let mut seed = 7;
        // a chirp 0.2 → 10 Hz over 100 s, 1 mm
        let n = 100_000;
        let x: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 / fs;
                1e-3 * libm::sin(TAU * (0.2 * t + 0.5 * (9.8 / 100.0) * t * t))
            })
            .collect();
        let y = simulate(&x, &mut seed);
        let seg = Segments {
            len: n * 2 / 9,
            hop: n / 9,
            hann: true,
        };
        let freqs = log_grid(0.5, 8.0, 10);
        let b = h1(&x, &y, fs, seg, &freqs, Method::Chirp).unwrap();
        assert_eq!(b.segments, 8);
        for p in &b.points {
            let (re, im) = g(p.frequency_hz);
            let (mag, ph) = ((re * re + im * im).sqrt() * 1e-3, im.atan2(re).to_degrees());
            let db = 20.0 * (p.magnitude_n_per_mm / mag).log10();
            assert!(db.abs() < 0.5, "{} Hz: {db} dB", p.frequency_hz);
            assert!(
                (p.phase_deg - ph).abs() < 3.0,
                "{} Hz: {} vs {ph}",
                p.frequency_hz,
                p.phase_deg
            );
            assert!(
                p.coherence.unwrap() > 0.9,
                "{} Hz: {:?}",
                p.frequency_hz,
                p.coherence
            );
        }
        // a multisine of whole periods with rectangular segments: exact at its lines
        let lines = [0.5, 1.0, 2.0, 4.0];
        let x: Vec<f64> = (0..40_000)
            .map(|k| {
                let t = k as f64 / fs;
                lines
                    .iter()
                    .enumerate()
                    .map(|(i, f)| 0.4e-3 * libm::sin(TAU * f * t + i as f64))
                    .sum()
            })
            .collect();
        let y = simulate(&x, &mut seed);
        let seg = Segments {
            len: 2000,
            hop: 2000,
            hann: false,
        };
        let b = h1(
            &x[4000..],
            &y[4000..],
            fs,
            seg,
            &[0.5, 1.0, 2.0, 4.0, 3.0],
            Method::Multisine,
        )
        .unwrap();
        for p in &b.points[..4] {
            let (re, im) = g(p.frequency_hz);
            let (mag, ph) = ((re * re + im * im).sqrt() * 1e-3, im.atan2(re).to_degrees());
            assert!((20.0 * (p.magnitude_n_per_mm / mag).log10()).abs() < 0.5);
            assert!((p.phase_deg - ph).abs() < 3.0);
            assert!(p.coherence.unwrap() > 0.95, "{p:?}");
        }
        // 3 Hz is not excited: noise only, low coherence
        assert!(b.points[4].coherence.unwrap() < 0.5, "{:?}", b.points[4]);
        // one segment: no average, no coherence
        let one = h1(
            &x[4000..6000],
            &y[4000..6000],
            fs,
            seg,
            &[1.0],
            Method::Multisine,
        )
        .unwrap();
        assert_eq!((one.segments, one.points[0].coherence), (1, None));
    }

    #[test]
    fn too_short_or_silent_inputs_give_no_estimate() {
        let seg = Segments {
            len: 100,
            hop: 50,
            hann: true,
        };
        assert!(h1(&[0.0; 50], &[0.0; 50], 1000.0, seg, &[1.0], Method::Chirp).is_none());
        assert!(h1(&[0.0; 500], &[1.0; 500], 1000.0, seg, &[1.0], Method::Chirp).is_none());
        assert!(log_grid(0.0, 1.0, 10).is_empty());
        let g = log_grid(0.1, 20.0, 10);
        assert!((g[0] - 0.1).abs() < 1e-12 && (g[g.len() - 1] - 20.0).abs() < 1e-9);
    }
}
