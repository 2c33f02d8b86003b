//! Loop timing statistics kept inside the real-time thread: fixed-size histograms, no
//! allocation per sample.

use serde::Serialize;

/// Log-spaced histogram of durations in nanoseconds (buckets of 2^(1/16), about 4.4 %, from
/// 100 ns to beyond 100 ms).
#[derive(Debug, Clone, Copy)]
pub struct Histogram {
    buckets: [u64; BUCKETS],
    count: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            buckets: [0; BUCKETS],
            count: 0,
            max_ns: 0,
        }
    }
}

const BUCKETS: usize = 336;
const PER_OCTAVE: f64 = 16.0;

fn bucket(ns: u64) -> usize {
    if ns <= 100 {
        return 0;
    }
    ((((ns as f64) / 100.0).log2() * PER_OCTAVE).floor() as usize + 1).min(BUCKETS - 1)
}

fn bucket_upper_ns(i: usize) -> u64 {
    if i == 0 {
        100
    } else {
        (100.0 * 2f64.powf(i as f64 / PER_OCTAVE)) as u64
    }
}

impl Histogram {
    /// Adds one sample.
    pub fn add(&mut self, ns: u64) {
        self.buckets[bucket(ns)] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The q-quantile (upper edge of its bucket, at most the max).
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let target = (q * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, &c) in self.buckets.iter().enumerate() {
            seen += c;
            if seen >= target {
                return bucket_upper_ns(i).min(self.max_ns);
            }
        }
        self.max_ns
    }

    /// Summary numbers.
    pub fn summary(&self) -> TimingSummary {
        TimingSummary {
            samples: self.count,
            p50_us: self.quantile_ns(0.5) as f64 / 1e3,
            p99_us: self.quantile_ns(0.99) as f64 / 1e3,
            max_us: self.max_ns as f64 / 1e3,
        }
    }
}

/// p50 / p99 / max of a histogram.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct TimingSummary {
    pub samples: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_within_one_bucket() {
        let mut h = Histogram::default();
        for ns in 1..=10_000u64 {
            h.add(ns * 100);
        }
        let p50 = h.quantile_ns(0.5) as f64;
        assert!(
            p50 >= 500_000.0 && p50 <= 500_000.0 * 2f64.powf(1.0 / 16.0) * 1.01,
            "{p50}"
        );
        assert_eq!(h.summary().max_us, 1000.0);
        assert_eq!(Histogram::default().quantile_ns(0.99), 0);
    }
}
