//! `regions:N[:ESTIMATOR]` as a [`Controller`]: at the start of plan position `i` with
//! resources `r_start`, the store's estimator picks a region from the rest of the plan
//! and `r_start`; the position runs that region's policy for its activity type. The
//! key is the region, so exact evaluation includes the region switching.

use rayon::prelude::*;
use rover_model::Mission;

use crate::estimator::PlanSummary;
use crate::evaluate::{evaluate_pru, Controller};
use crate::region::store::{ChoiceRule, RegionStore};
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
        Self::build(store, mission, true, None)
    }

    /// The mean choice rule with the estimate replaced by given value-to-go arrays
    /// (`v_next[i]`: the value of what follows position `i`, over the flat grid). With
    /// the exact `V*(i + 1, ·)` this separates the two sources of loss: what remains is
    /// the choice and the regions themselves, not the estimate. For measurement only.
    #[doc(hidden)]
    pub fn with_continuation(
        store: RegionStore,
        mission: &Mission,
        v_next: &[Vec<f64>],
    ) -> RegionController {
        Self::build(store, mission, true, Some(v_next))
    }

    /// [`new`](Self::new) without folding regions whose policy for the activity type is
    /// identical: every region's policy is evaluated at every position. Kept as the
    /// reference the fast path is tested against (`regions_fast` test).
    #[doc(hidden)]
    pub fn new_reference(store: RegionStore, mission: &Mission) -> RegionController {
        Self::build(store, mission, false, None)
    }

    fn build(
        store: RegionStore,
        mission: &Mission,
        fold: bool,
        given: Option<&[Vec<f64>]>,
    ) -> RegionController {
        let t0 = std::time::Instant::now();
        let grid = store.grid.clone();
        let states = grid.len();
        let all: Vec<u32> = (0..store.tables.len() as u32).collect();
        let estimates = crate::evaluate::GridEstimates::new(&store.estimator, &grid);
        let mut evaluated = 0usize;
        let mut keys = Vec::with_capacity(mission.plan.len());
        for (i, e) in mission.plan.iter().enumerate() {
            if store.region_count() <= 1 {
                keys.push(vec![0u32; states]);
                continue;
            }
            // The regions whose policies are distinct ([`RegionStore::distinct_regions`]):
            // the same candidates, in the same order, as the run-time choice.
            let candidates: &[u32] = if fold {
                store.distinct_regions(e.activity)
            } else {
                &all
            };
            let rest = PlanSummary::new(&mission.plan[i + 1..]);
            let est = store.estimator.prepare(&rest);
            let rule = if given.is_some() {
                ChoiceRule::Mean
            } else {
                store.choice
            };
            let terms = rule.terms(&est);
            let weights: Vec<f64> = (0..terms).map(|j| rule.term_weight(&est, j)).collect();
            let pru = &store.prus[e.activity];
            // vals[c][j][r]: candidate c's value against term j, every start state.
            let mut vals: Vec<Vec<Vec<f64>>> = vec![Vec::with_capacity(terms); candidates.len()];
            for j in 0..terms {
                // The mean rule's one term is the estimate itself: the same grid for
                // every N of this estimator, shared inside an
                // `evaluate::share_estimates` scope (`rover evaluate --controller all`).
                let vhat: std::sync::Arc<Vec<f64>> = if let Some(v) = given {
                    std::sync::Arc::new(v[i].clone())
                } else if rule == ChoiceRule::Mean {
                    estimates.values(&rest)
                } else {
                    std::sync::Arc::new(
                        (0..states)
                            .into_par_iter()
                            .map(|r| rule.term_value(&est, j, &grid.unflat(r)))
                            .collect(),
                    )
                };
                let w = solve_plan_terminal(pru, e.weight, &vhat);
                for (c, &k) in candidates.iter().enumerate() {
                    evaluated += 1;
                    vals[c].push(evaluate_pru(
                        pru,
                        &grid,
                        &store.tables[k as usize][e.activity],
                        &w,
                    ));
                }
            }
            let key: Vec<u32> = (0..states)
                .into_par_iter()
                .map_init(Vec::new, |row, r| {
                    row.clear();
                    for per_c in &vals {
                        row.extend(per_c.iter().map(|v| v[r]));
                    }
                    rule.pick(&weights, row, candidates)
                })
                .collect();
            keys.push(key);
        }
        tracing::info!(
            "regions:{} ({}): controller built in {:.2} s ({evaluated} policy evaluations)",
            store.region_count(),
            store.choice.name(),
            t0.elapsed().as_secs_f64(),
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
