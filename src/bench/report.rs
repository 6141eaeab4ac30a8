//! Latency samples -> HdrHistogram -> the percentile summary the JSON and the
//! table print. Samples are recorded in nanoseconds (the round trips are a few
//! microseconds, so microsecond buckets would lose the shape of the fast paths)
//! and reported in microseconds, as the keys (`p50_us`, ...) say.

use hdrhistogram::Histogram;
use serde::Serialize;

/// Highest value a histogram accepts: 60 s. Anything slower saturates to it,
/// which the `max_us` then shows plainly.
const HIGHEST_NS: u64 = 60_000_000_000;

/// A histogram of durations in nanoseconds, 3 significant digits.
pub struct Recorder {
    hist: Histogram<u64>,
}

impl Default for Recorder {
    fn default() -> Self {
        Self::new()
    }
}

impl Recorder {
    pub fn new() -> Self {
        // Bounds are constants that hdrhistogram accepts (low >= 1, high >= 2*low,
        // sigfig <= 5), so this cannot fail.
        let hist = Histogram::new_with_bounds(1, HIGHEST_NS, 3).expect("constant histogram bounds");
        Self { hist }
    }

    /// Record one duration; values out of range saturate instead of being lost.
    pub fn record_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns.max(1));
    }

    pub fn record(&mut self, d: std::time::Duration) {
        self.record_ns(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
    }

    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    pub fn histogram(&self) -> &Histogram<u64> {
        &self.hist
    }

    pub fn summary(&self) -> Summary {
        let q = |p: f64| ns_to_us(self.hist.value_at_quantile(p));
        let empty = self.hist.is_empty();
        Summary {
            p50_us: if empty { 0.0 } else { q(0.50) },
            p90_us: if empty { 0.0 } else { q(0.90) },
            p99_us: if empty { 0.0 } else { q(0.99) },
            p999_us: if empty { 0.0 } else { q(0.999) },
            max_us: if empty {
                0.0
            } else {
                ns_to_us(self.hist.max())
            },
            count: self.count(),
        }
    }
}

fn ns_to_us(ns: u64) -> f64 {
    // Round to 0.01 us: the histogram keeps 3 significant digits anyway.
    (ns as f64 / 10.0).round() / 100.0
}

/// The percentile keys of one path, exactly as the issue names them.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Summary {
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub count: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_ordered_and_counted() {
        let mut r = Recorder::new();
        for ns in 1..=10_000u64 {
            r.record_ns(ns * 100);
        }
        let s = r.summary();
        assert_eq!(s.count, 10_000);
        assert!(s.p50_us <= s.p90_us && s.p90_us <= s.p99_us);
        assert!(s.p99_us <= s.p999_us && s.p999_us <= s.max_us);
        // 3 significant digits: the median of 100 ns..1 ms is 500 us within 0.1 %.
        assert!((s.p50_us - 500.0).abs() <= 0.5, "{}", s.p50_us);
    }

    #[test]
    fn empty_recorder_reports_zeros() {
        let s = Recorder::new().summary();
        assert_eq!(s.count, 0);
        assert_eq!(s.max_us, 0.0);
    }

    #[test]
    fn out_of_range_saturates() {
        let mut r = Recorder::new();
        r.record_ns(u64::MAX);
        r.record_ns(0);
        assert_eq!(r.count(), 2);
    }
}
