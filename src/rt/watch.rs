//! Small pure watchdogs of the loop, kept apart so each is unit-tested.

/// Trips when `burst` overruns fall within `window` cycles (a sliding window).
#[derive(Debug, Clone, Copy)]
pub struct OverrunWatch {
    times: [u64; 64],
    len: usize,
    next: usize,
    burst: usize,
    window: u64,
}

impl OverrunWatch {
    /// A watch for `burst` (at most 64) overruns within `window` cycles.
    pub fn new(burst: u32, window: u64) -> Self {
        Self {
            times: [0; 64],
            len: 0,
            next: 0,
            burst: (burst as usize).clamp(1, 64),
            window,
        }
    }

    /// Notes an overrun at `cycle`; true when the burst is complete.
    pub fn overrun(&mut self, cycle: u64) -> bool {
        self.times[self.next] = cycle;
        self.next = (self.next + 1) % self.burst;
        self.len = (self.len + 1).min(self.burst);
        // the oldest of the last `burst` overruns
        let oldest = self.times[self.next % self.burst];
        self.len == self.burst && cycle.saturating_sub(oldest) < self.window
    }

    /// Cycles from the oldest of the last `burst` overruns to `cycle`, both counted.
    pub fn span(&self, cycle: u64) -> u64 {
        let oldest = if self.len < self.burst {
            self.times[0]
        } else {
            self.times[self.next % self.burst]
        };
        cycle.saturating_sub(oldest) + 1
    }
}

/// Trips when a reading stays bit-identical for `limit` samples in a row: a live sensor's
/// noise is larger than its resolution, so a frozen value is a fault.
#[derive(Debug, Clone, Copy)]
pub struct StuckWatch {
    last: Option<u64>,
    same: u32,
    limit: u32,
}

impl StuckWatch {
    /// A watch that trips after `limit` identical samples.
    pub fn new(limit: u32) -> Self {
        Self {
            last: None,
            same: 0,
            limit: limit.max(2),
        }
    }

    /// Feeds a sample (when `armed`); true when it has been stuck `limit` samples.
    pub fn sample(&mut self, value: f64, armed: bool) -> bool {
        let bits = value.to_bits();
        if !armed || self.last != Some(bits) {
            self.same = 1;
            self.last = Some(bits);
            return false;
        }
        self.same += 1;
        self.same >= self.limit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overruns_trip_only_as_a_burst() {
        let mut w = OverrunWatch::new(3, 1000);
        assert!(!w.overrun(10));
        assert!(!w.overrun(500));
        assert!(w.overrun(900), "three within 1000 cycles");
        let mut w = OverrunWatch::new(3, 1000);
        assert!(!w.overrun(10));
        assert!(!w.overrun(600));
        assert!(!w.overrun(1200), "spread over 1190 cycles");
        assert!(w.overrun(1300));
    }

    #[test]
    fn a_frozen_reading_trips_a_noisy_one_does_not() {
        let mut w = StuckWatch::new(5);
        for k in 0..100 {
            assert!(!w.sample(k as f64 * 0.01, true));
        }
        for k in 0..4 {
            assert!(!w.sample(42.0, true), "{k}");
        }
        assert!(w.sample(42.0, true));
        let mut d = StuckWatch::new(5);
        for _ in 0..10 {
            assert!(!d.sample(1.0, false), "disarmed");
        }
    }
}
