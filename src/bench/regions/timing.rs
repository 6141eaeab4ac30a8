//! Batched timing of short calls: one sample is the mean time of `batch` consecutive
//! calls (on consecutive queries), so that calls of a few nanoseconds are measured
//! above the clock's own cost (about 20 ns for `Instant::now` on this VM). Samples are
//! kept in an HdrHistogram in picoseconds per call.

use std::time::Instant;

use hdrhistogram::Histogram;
use serde::Serialize;

/// Percentiles of the per-call time, nanoseconds.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Timing {
    pub p50_ns: f64,
    pub p99_ns: f64,
    pub max_ns: f64,
    /// Calls per sample (1: every call timed on its own).
    pub batch: usize,
    /// Samples (batches) recorded.
    pub samples: u64,
}

/// Time `samples` batches of `batch` calls of `f(query)`, the queries taken in turn
/// from `0..queries` (wrapping). One untimed pass over every query first warms the
/// caches the way a running controller has them warm.
pub fn measure(queries: usize, batch: usize, samples: usize, mut f: impl FnMut(usize)) -> Timing {
    let queries = queries.max(1);
    let batch = batch.max(1);
    for q in 0..queries {
        f(q);
    }
    // 1 ps .. 1 s per call, 3 significant digits: constant bounds hdrhistogram accepts.
    let mut h = Histogram::<u64>::new_with_bounds(1, 1_000_000_000_000, 3)
        .expect("constant histogram bounds");
    let mut q = 0usize;
    for _ in 0..samples {
        let t = Instant::now();
        for _ in 0..batch {
            f(q);
            q += 1;
            if q == queries {
                q = 0;
            }
        }
        let ps = t.elapsed().as_nanos().saturating_mul(1000) / batch as u128;
        h.saturating_record(u64::try_from(ps).unwrap_or(u64::MAX).max(1));
    }
    let ns = |ps: u64| (ps as f64 / 10.0).round() / 100.0;
    Timing {
        p50_ns: ns(h.value_at_quantile(0.50)),
        p99_ns: ns(h.value_at_quantile(0.99)),
        max_ns: ns(h.max()),
        batch,
        samples: h.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_samples_and_orders_percentiles() {
        let mut calls = 0usize;
        let t = measure(7, 4, 50, |q| {
            assert!(q < 7);
            calls += 1;
            std::hint::black_box(q);
        });
        assert_eq!(t.samples, 50);
        assert_eq!(calls, 7 + 4 * 50);
        assert!(t.p50_ns <= t.p99_ns && t.p99_ns <= t.max_ns);
    }
}
