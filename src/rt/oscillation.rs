//! The force loop's oscillation, watched while it happens: a limit cycle (K × 2 made Gcf2 +
//! Gcf3 ring at 72 Hz with 300–410 N rms for the rest of a run) is force-error power far
//! above the disturbance's frequencies. The error goes through a second-order Butterworth
//! high-pass at five times the disturbance's highest frequency (at least `MIN_CORNER_HZ`);
//! its rms over blocks of `BLOCK_S` is what the `oscillation_rms_n` limit bounds, taken as
//! the quietest of the last `PERSIST_BLOCKS` blocks: the bound trips only when 0.25 s in a
//! row are above it (a step's transient rings for tens of milliseconds, a limit cycle for
//! ever). The campaign's validity check (`analysis::oscillation`) uses the same filter and
//! blocks over the evaluation window afterwards. Pure and allocation-free.

/// Length of one block of the window, seconds.
pub const BLOCK_S: f64 = 0.05;
/// Blocks in a row above the threshold that make an oscillation (0.25 s).
pub const PERSIST_BLOCKS: u32 = 5;
/// The lowest corner of the high-pass, Hz.
pub const MIN_CORNER_HZ: f64 = 20.0;

/// The highest frequency a trajectory moves at, Hz (0 for a step or a ramp); none for a
/// table, whose content is not known (the detector is off for it).
pub fn highest_hz(t: &super::reference::Trajectory) -> Option<f64> {
    use super::reference::Trajectory;
    match t {
        Trajectory::Sine { f_hz, .. } => Some(*f_hz),
        Trajectory::Step { .. } | Trajectory::Ramp { .. } => Some(0.0),
        Trajectory::Chirp { f0_hz, f1_hz, .. } => Some(f0_hz.max(*f1_hz)),
        Trajectory::Multisine { lines, .. } => lines.iter().map(|l| l.0).reduce(f64::max),
        Trajectory::Table { .. } => None,
    }
}

/// A second-order Butterworth high-pass (bilinear transform, RBJ's cookbook form).
#[derive(Debug, Clone, Copy)]
pub struct HighPass {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl HighPass {
    /// Corner `corner_hz` at sample rate `rate_hz` (corner below rate / 2).
    pub fn new(corner_hz: f64, rate_hz: f64) -> Self {
        let w0 = 2.0 * std::f64::consts::PI * corner_hz / rate_hz;
        let (cos, alpha) = (w0.cos(), w0.sin() / (2.0 * std::f64::consts::FRAC_1_SQRT_2));
        let a0 = 1.0 + alpha;
        let b0 = (1.0 + cos) / 2.0 / a0;
        Self {
            b: [b0, -2.0 * b0, b0],
            a: [-2.0 * cos / a0, (1.0 - alpha) / a0],
            x: [0.0; 2],
            y: [0.0; 2],
        }
    }

    /// The next output.
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [x, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
}

/// The high-pass corner for a disturbance reaching `highest_hz` at loop rate `rate_hz`;
/// none when it would not sit well below the Nyquist frequency (a sweep that high leaves no
/// band above it to watch).
pub fn corner_hz(highest_hz: f64, rate_hz: f64) -> Option<f64> {
    let corner_hz = (5.0 * highest_hz).max(MIN_CORNER_HZ);
    (corner_hz.is_finite() && rate_hz.is_finite() && corner_hz < 0.3 * rate_hz).then_some(corner_hz)
}

/// The online watch: one force error per cycle in, the value the limit bounds out.
#[derive(Debug, Clone, Copy)]
pub struct OscillationWatch {
    hp: HighPass,
    block_cycles: u32,
    sum: f64,
    n: u32,
    /// The last `PERSIST_BLOCKS` blocks' rms, a ring.
    blocks: [f64; PERSIST_BLOCKS as usize],
    filled: usize,
    next: usize,
    value_n: f64,
}

impl OscillationWatch {
    /// A watch with its high-pass at `corner_hz` (from `corner_hz`), at `rate_hz`.
    pub fn new(corner_hz: f64, rate_hz: f64) -> Self {
        Self {
            hp: HighPass::new(corner_hz, rate_hz),
            block_cycles: (BLOCK_S * rate_hz).round().clamp(1.0, 1e6) as u32,
            sum: 0.0,
            n: 0,
            blocks: [0.0; PERSIST_BLOCKS as usize],
            filled: 0,
            next: 0,
            value_n: 0.0,
        }
    }

    /// One cycle's force error (a reading that is not finite counts as 0: plausibility
    /// trips on it). Blocks count only while `armed` (the loop closed); disarmed, the
    /// blocks start again. The value: the quietest of the last `PERSIST_BLOCKS` whole
    /// blocks' high-passed rms, N (0 until there are that many).
    pub fn sample(&mut self, error_n: f64, armed: bool) -> f64 {
        let y = self
            .hp
            .step(if error_n.is_finite() { error_n } else { 0.0 });
        if !armed {
            (self.sum, self.n, self.filled, self.value_n) = (0.0, 0, 0, 0.0);
            return 0.0;
        }
        self.sum += y * y;
        self.n += 1;
        if self.n == self.block_cycles {
            self.blocks[self.next] = (self.sum / self.n as f64).sqrt();
            self.next = (self.next + 1) % self.blocks.len();
            self.filled = (self.filled + 1).min(self.blocks.len());
            (self.sum, self.n) = (0.0, 0);
            if self.filled == self.blocks.len() {
                self.value_n = self.blocks.iter().copied().fold(f64::INFINITY, f64::min);
            }
        }
        self.value_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: f64 = 1000.0;

    /// A 72 Hz, 300 N rms cycle on a 1 Hz sine's error: the value rises to its rms after
    /// five blocks (0.25 s); a 30 ms ring of 600 N every 0.5 s never lifts it; disarming
    /// starts it again.
    #[test]
    fn the_value_is_a_sustained_rms_above_the_disturbance() {
        let two_pi = 2.0 * std::f64::consts::PI;
        let mut w = OscillationWatch::new(corner_hz(1.0, RATE).unwrap(), RATE);
        let mut first = None;
        let mut v = 0.0;
        for k in 0..1000 {
            let t = k as f64 / RATE;
            let e = 300.0 * std::f64::consts::SQRT_2 * (two_pi * 72.0 * t).sin()
                + 500.0 * (two_pi * t).sin();
            v = w.sample(e, true);
            if v > 0.0 && first.is_none() {
                first = Some(k);
            }
        }
        assert_eq!(first, Some(249), "after five whole blocks");
        assert!((v - 300.0).abs() < 30.0, "{v}");
        assert_eq!(w.sample(0.0, false), 0.0);
        assert_eq!(w.sample(1e3, true), 0.0, "the blocks start again");
        let mut w = OscillationWatch::new(corner_hz(0.0, RATE).unwrap(), RATE);
        let mut top: f64 = 0.0;
        for k in 0..3000 {
            let s = (k as f64 / RATE) % 0.5;
            let e = 600.0 * (-s / 0.03).exp() * (two_pi * 40.0 * s).sin();
            top = top.max(w.sample(e, true));
        }
        assert!(top < 5.0, "a step's ring: {top}");
        assert!(corner_hz(100.0, RATE).is_none());
        assert_eq!(corner_hz(2.0, RATE), Some(20.0));
        assert_eq!(corner_hz(10.0, RATE), Some(50.0));
    }
}
