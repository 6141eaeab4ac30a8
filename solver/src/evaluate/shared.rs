//! Estimates over the whole grid shared between the controllers of one evaluation.
//!
//! Building a `regions:N:E` controller evaluates the estimator `E` at every grid point
//! for the rest of the plan at every position (the terminal its region policies are
//! compared against). That grid of estimates depends on the estimator and the rest of
//! the plan only, not on N, so the six `regions:N:E` of `rover evaluate --controller
//! all` computed the same grids six times: with the Lagrangian estimator that was two
//! thirds of the command's time. Inside a [`SharingScope`] the grids are computed once
//! per (estimator, rest of the plan, grid) and handed out again; outside one, nothing
//! is kept, so libraries and tests behave exactly as before.
//!
//! Sharing cannot change a value: a grid is a pure function of its key, the estimator
//! is identified by a hash of its whole serialised form (and its kind), and the grid
//! handed out is the same vector the first controller computed.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use rayon::prelude::*;
use rover_model::Grid;

use crate::estimator::{Estimator, PlanSummary};

/// What one grid of estimates is a function of.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct Key {
    /// xxh3 of the estimator's postcard encoding.
    estimator: u64,
    kind: &'static str,
    dims: Vec<usize>,
    /// The rest of the plan: `(type, weight bits, count)` per group, and its length.
    groups: Vec<(usize, u64, usize)>,
    len: usize,
}

#[derive(Default)]
struct Shared {
    /// Open scopes (nested scopes share one cache; it is dropped with the last).
    depth: usize,
    grids: HashMap<Key, Arc<Vec<f64>>>,
    /// Grids handed out again instead of being recomputed (diagnostics, tests).
    hits: usize,
}

static SHARED: OnceLock<Mutex<Shared>> = OnceLock::new();

fn shared() -> std::sync::MutexGuard<'static, Shared> {
    // A panic while holding the lock leaves only a cache behind: keep using it.
    SHARED
        .get_or_init(Mutex::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner())
}

/// While a scope is alive, [`GridEstimates::values`] keeps and shares what it computes
/// (process-wide). Dropping the last scope frees every kept grid.
#[must_use = "sharing stops when the scope is dropped"]
pub struct SharingScope {
    _private: (),
}

/// Open a [`SharingScope`] (for one mission: the kept grids are freed with it).
pub fn share_estimates() -> SharingScope {
    shared().depth += 1;
    SharingScope { _private: () }
}

impl SharingScope {
    /// Grids handed out from the cache so far (in every open scope).
    pub fn hits(&self) -> usize {
        shared().hits
    }
}

impl Drop for SharingScope {
    fn drop(&mut self) {
        let mut s = shared();
        s.depth = s.depth.saturating_sub(1);
        if s.depth == 0 {
            s.grids = HashMap::new();
            s.hits = 0;
        }
    }
}

/// The estimator of one store over the grid, for any rest of the plan.
pub struct GridEstimates<'a> {
    estimator: &'a Estimator,
    grid: &'a Grid,
    /// Hash of the estimator; `None` when no scope was open at construction (nothing
    /// is shared, and the estimator is not serialised for nothing).
    fingerprint: Option<u64>,
}

impl<'a> GridEstimates<'a> {
    pub fn new(estimator: &'a Estimator, grid: &'a Grid) -> GridEstimates<'a> {
        let sharing = shared().depth > 0;
        // Serialising cannot fail for these plain data types; if it ever did, the
        // grids are simply not shared.
        let fingerprint = sharing
            .then(|| postcard::to_allocvec(estimator).ok())
            .flatten()
            .map(|bytes| xxhash_rust::xxh3::xxh3_64(&bytes));
        GridEstimates {
            estimator,
            grid,
            fingerprint,
        }
    }

    /// `V_hat(rest, r)` at every flat grid point `r`.
    pub fn values(&self, rest: &PlanSummary) -> Arc<Vec<f64>> {
        let key = self.fingerprint.map(|estimator| Key {
            estimator,
            kind: self.estimator.kind().name(),
            dims: self.grid.dims.clone(),
            groups: rest
                .groups
                .iter()
                .map(|&(a, w, c)| (a, w.to_bits(), c))
                .collect(),
            len: rest.len,
        });
        if let Some(k) = &key {
            let mut s = shared();
            if let Some(v) = s.grids.get(k).cloned() {
                s.hits += 1;
                return v;
            }
        }
        // Computed outside the lock: two controllers built at once may both compute
        // the same grid (same values); the first one kept wins.
        let est = self.estimator.prepare(rest);
        let grid = self.grid;
        let v: Arc<Vec<f64>> = Arc::new(
            (0..grid.len())
                .into_par_iter()
                .map(|r| est.value(&grid.unflat(r)))
                .collect(),
        );
        if let Some(k) = key {
            let mut s = shared();
            if s.depth > 0 {
                return s.grids.entry(k).or_insert(v).clone();
            }
        }
        v
    }
}
