//! `regions:N[:ESTIMATOR]` as a [`Controller`]: at the start of plan position `i` with
//! resources `r_start`, the store's estimator picks a region from the rest of the plan
//! and `r_start`; the position runs that region's policy for its activity type. The
//! key is the region, so exact evaluation includes the region switching.

use rover_model::Mission;

use crate::estimator::PlanSummary;
use crate::evaluate::{evaluate_pru, Controller};
use crate::library::RegionStore;
use crate::solve::{solve_plan_terminal, PolicyTable};

pub struct RegionController {
    store: RegionStore,
    /// `types[i]`: activity type of plan position `i`.
    types: Vec<usize>,
    /// `keys[i][r_start]`: region chosen.
    keys: Vec<Vec<u32>>,
}

impl RegionController {
    /// Region of every (position, start state), by the same rule as
    /// [`RegionStore::region_for`] computed for the whole grid at once: each region's
    /// policy is evaluated exactly against the terminal `w U(q) + V_hat(r)` built from
    /// the estimator, and the best one is taken at each start state (lowest region on
    /// ties, as in `region_for`).
    pub fn new(store: RegionStore, mission: &Mission) -> RegionController {
        Self::build(store, mission, true)
    }

    /// [`new`](Self::new) without folding regions whose policy for the activity type is
    /// identical: every region's policy is evaluated at every position. Kept as the
    /// reference the fast path is tested against (`regions_fast` test).
    #[doc(hidden)]
    pub fn new_reference(store: RegionStore, mission: &Mission) -> RegionController {
        Self::build(store, mission, false)
    }

    fn build(store: RegionStore, mission: &Mission, fold: bool) -> RegionController {
        let t0 = std::time::Instant::now();
        let grid = store.grid.clone();
        let states = grid.len();
        // Per activity type, the regions whose policies are distinct, lowest region
        // first: two regions with the same table have the same value everywhere, so
        // the lowest of them wins every tie exactly as in the unfolded loop, and the
        // rest need not be evaluated (the dominant cost of building the controller).
        let types = store.prus.len();
        let distinct: Vec<Vec<usize>> = (0..types)
            .map(|a| {
                let mut keep: Vec<usize> = Vec::new();
                for k in 0..store.tables.len() {
                    let dup = fold
                        && keep
                            .iter()
                            .any(|&j| store.tables[j][a].table == store.tables[k][a].table);
                    if !dup {
                        keep.push(k);
                    }
                }
                keep
            })
            .collect();
        let estimates = crate::evaluate::GridEstimates::new(&store.estimator, &grid);
        let mut evaluated = 0usize;
        let mut keys = Vec::with_capacity(mission.plan.len());
        for (i, e) in mission.plan.iter().enumerate() {
            if store.region_count() <= 1 {
                keys.push(vec![0u32; states]);
                continue;
            }
            let rest = PlanSummary::new(&mission.plan[i + 1..]);
            // The same grid for every N of this estimator: shared inside a
            // `evaluate::share_estimates` scope (`rover evaluate --controller all`).
            let vhat = estimates.values(&rest);
            let pru = &store.prus[e.activity];
            let w = solve_plan_terminal(pru, e.weight, &vhat);
            let mut best = vec![f64::NEG_INFINITY; states];
            let mut key = vec![0u32; states];
            for &k in &distinct[e.activity] {
                evaluated += 1;
                let v = evaluate_pru(pru, &grid, &store.tables[k][e.activity], &w);
                for r in 0..states {
                    if v[r] > best[r] {
                        best[r] = v[r];
                        key[r] = k as u32;
                    }
                }
            }
            keys.push(key);
        }
        tracing::info!(
            "regions:{}: controller built in {:.2} s ({evaluated} policy evaluations, {} without folding)",
            store.region_count(),
            t0.elapsed().as_secs_f64(),
            if store.region_count() <= 1 { 0 } else { mission.plan.len() * store.tables.len() }
        );
        RegionController {
            store,
            types: mission.plan.iter().map(|e| e.activity).collect(),
            keys,
        }
    }

    /// `keys()[i][r_start]`: the region chosen at plan position `i` from flat start state
    /// `r_start` (for tests and diagnostics).
    pub fn keys(&self) -> &[Vec<u32>] {
        &self.keys
    }

    pub fn store(&self) -> &RegionStore {
        &self.store
    }

    /// How many start states of each position picked each region (diagnostics).
    pub fn region_histogram(&self) -> Vec<usize> {
        let mut h = vec![0; self.store.region_count()];
        for k in self.keys.iter().flatten() {
            h[*k as usize] += 1;
        }
        h
    }
}

impl Controller for RegionController {
    fn policy_key(&self, i: usize, r_start: usize) -> usize {
        self.keys[i][r_start] as usize
    }
    fn policy(&self, i: usize, key: usize) -> &PolicyTable {
        &self.store.tables[key][self.types[i]]
    }
    fn library_bytes(&self) -> Option<usize> {
        Some(self.store.table_bytes())
    }
    fn compile_seconds(&self) -> Option<f64> {
        Some(self.store.build_seconds)
    }
}
