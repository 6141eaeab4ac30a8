//! Plan repair by value curves: the value of each remaining activity as a
//! function of the resources given to it, `v_a(x)` = the optimal value of one run of
//! type `a` alone with budget `x`, from the compiler's own exact per-PRU solve
//! ([`rover_solver::estimator::TypeModel`], the curves the estimators split
//! resources with), on the grid of what is left.
//!
//! Why computed here and not shipped in the library: the curves depend on what is
//! left (the grid of the repair is that of the resources at the repair, as the exact
//! evaluation of `rover up`'s summary uses), a repair is rare (after an uplink or an
//! unexplained outcome, and only when the plan is infeasible), and the same solver
//! code gives them with no second model of the activities and no change to the
//! library format. The cost is one PRU solve per activity type, once per repair.
//!
//! - **Drop**: an activity whose curve is flat on what is left (no budget up to all
//!   of it earns more than nothing, `w (v(B) - v(0)) <= 0`) and whose quality-0 reward
//!   is not positive: the optimal policy would skip all of it, so dropping it never
//!   loses value. This includes every activity that cannot start its cheapest
//!   module, and also one that can but gains nothing in expectation.
//! - **Order**, short plans (at most [`EXACT_ORDERS`] distinct orders of the kept
//!   activities, 5 entries): every order valued exactly by the compiler's
//!   `solve_plan` of that plan from what is left, the best kept (ties: the uplinked
//!   order, then the first found). This is the value a repair is judged by, so it is
//!   never worse than any other order of the same activities.
//! - **Order**, longer plans: the best by exact value (three plan solves) of the
//!   uplinked order, the descriptor-density order and the greedy order by marginal
//!   value per resource on the curves, so never worse than the density rule. The
//!   greedy order alone is weaker than it looks: used alone on 60 generated plans of
//!   7-8 entries (seed 9 of `tests/repair_curves.rs`) it was better than the density
//!   order on 1, worse on 3 (by up to 29.9 %), mean exact value 10.444 against
//!   10.560: an optimal policy already reserves for what follows, so a curve read
//!   alone says little about the order. The greedy: from the budget
//!   `b = B`, repeatedly take the activity whose curve has the best ratio
//!   `w (v(y) - v(0)) / |y|` over the grid points `0 < y <= b` (`|y|` the sum of each
//!   resource as a fraction of what is left), place it next and take its `y` from
//!   `b`; the ones no point of `b` gains anything for follow in their uplinked order.
//!   Unlike the descriptor density (`super::value_per_resource`, one greedy module
//!   chain at unlimited resources), each activity is valued on what the ones before it
//!   leave and by its optimal policy, so a module chain that pays only with more than
//!   is left, or a cheap lower-quality module, is valued as it would actually run.

use std::collections::HashSet;

use rover_model::{Grid, Mission, PlanEntry};
use rover_solver::estimator::TypeModel;

/// Most distinct orders valued exactly (5! = 120 plan solves of at most 5 entries on
/// the grid of what is left); beyond, the greedy order on the curves.
pub const EXACT_ORDERS: usize = 120;

/// Exact value of the plan `rest` from `left` (base units): `V*` of the compiler's
/// backward induction on the grid of what is left.
pub fn exact_value(mission: &Mission, rest: &[PlanEntry], left: &[u64]) -> f64 {
    if rest.is_empty() {
        return 0.0;
    }
    let mut sub = mission.clone();
    sub.plan = rest.to_vec();
    for (r, &l) in sub.resources.iter_mut().zip(left) {
        r.initial = l;
    }
    let grid = Grid::new(&sub);
    let r0 = grid.flat(&grid.point(&sub.initial()));
    rover_solver::solve::solve_plan(&sub, &grid)
        .v_star
        .first()
        .and_then(|v| v.get(r0))
        .copied()
        .unwrap_or(0.0)
}

/// The best order of `keep` by exact value from `left`, or `None` when it has more
/// than [`EXACT_ORDERS`] distinct orders.
pub fn exact_order(mission: &Mission, keep: &[PlanEntry], left: &[u64]) -> Option<Vec<PlanEntry>> {
    let n = keep.len();
    // More than EXACT_ORDERS permutations (repeated entries may still make few
    // distinct orders, but plans that long are left to the greedy rule).
    let perms = (1..=n).try_fold(1usize, |a, k| a.checked_mul(k));
    if perms.is_none_or(|p| p > EXACT_ORDERS) {
        return None;
    }
    let key = |o: &[usize]| -> Vec<(usize, u64)> {
        o.iter()
            .map(|&i| (keep[i].activity, keep[i].weight.to_bits()))
            .collect()
    };
    let mut idx: Vec<usize> = (0..n).collect();
    let mut seen = HashSet::new();
    let mut best = (exact_value(mission, keep, left), idx.clone());
    seen.insert(key(&idx));
    while next_permutation(&mut idx) {
        if !seen.insert(key(&idx)) {
            continue;
        }
        let order: Vec<PlanEntry> = idx.iter().map(|&i| keep[i].clone()).collect();
        let v = exact_value(mission, &order, left);
        if v > best.0 + 1e-9 * best.0.abs().max(1.0) {
            best = (v, idx.clone());
        }
    }
    Some(best.1.iter().map(|&i| keep[i].clone()).collect())
}

/// Lexicographic next permutation in place; false after the last.
fn next_permutation(v: &mut [usize]) -> bool {
    let Some(i) = (1..v.len()).rev().find(|&i| v[i - 1] < v[i]) else {
        return false;
    };
    let j = (i..v.len())
        .rev()
        .find(|&j| v[j] > v[i - 1])
        .expect("a larger element");
    v.swap(i - 1, j);
    v[i..].reverse();
    true
}

/// The value curves of the activity types of `mission` with `left` resources: the
/// grid of what is left and `v[a][flat]` for every type.
pub struct Curves {
    pub grid: Grid,
    pub alone: Vec<Vec<f64>>,
}

impl Curves {
    pub fn new(mission: &Mission, left: &[u64]) -> Curves {
        let mut sub = mission.clone();
        for (r, &l) in sub.resources.iter_mut().zip(left) {
            r.initial = l;
        }
        let grid = Grid::new(&sub);
        let model = TypeModel::new(&sub, &grid);
        Curves {
            grid,
            alone: model.alone,
        }
    }

    /// The whole budget: the last grid point.
    fn top(&self) -> Vec<usize> {
        self.grid.dims.iter().map(|&d| d - 1).collect()
    }

    /// `w (v(y) - v(0))` of entry `e` at grid point `y`.
    fn gain(&self, e: &PlanEntry, y: &[usize]) -> f64 {
        let v = &self.alone[e.activity];
        e.weight * (v[self.grid.flat(y)] - v[0])
    }

    /// Whether `e` earns nothing with all that is left.
    pub fn flat(&self, e: &PlanEntry) -> bool {
        self.gain(e, &self.top()) <= 1e-12
    }

    /// Best `(ratio, point)` of `e` within budget `b` (`None` when no point gains).
    fn best_ratio(&self, e: &PlanEntry, b: &[usize]) -> Option<(f64, Vec<usize>)> {
        let dims: Vec<usize> = b.iter().map(|&x| x + 1).collect();
        let count: usize = dims.iter().product();
        let scale: Vec<f64> = self
            .grid
            .dims
            .iter()
            .map(|&d| (d.max(2) - 1) as f64)
            .collect();
        let mut best: Option<(f64, f64, Vec<usize>)> = None;
        let mut y = vec![0usize; b.len()];
        for mut i in 0..count {
            for k in (0..dims.len()).rev() {
                y[k] = i % dims[k];
                i /= dims[k];
            }
            let size: f64 = y.iter().zip(&scale).map(|(&a, s)| a as f64 / s).sum();
            if size <= 0.0 {
                continue;
            }
            let g = self.gain(e, &y);
            if g <= 1e-12 {
                continue;
            }
            let ratio = g / size;
            // Equal ratios: the larger gain (more value at the same density).
            let better = best
                .as_ref()
                .is_none_or(|(r, bg, _)| ratio > *r + 1e-12 || (ratio > *r - 1e-12 && g > *bg));
            if better {
                best = Some((ratio, g, y.clone()));
            }
        }
        best.map(|(r, _, y)| (r, y))
    }

    /// The repaired order of `keep` (module doc): exact over every order when short,
    /// else the best by exact value of the uplinked, `density` and greedy orders.
    pub fn best_order(
        &self,
        mission: &Mission,
        keep: &[PlanEntry],
        left: &[u64],
        density: Vec<PlanEntry>,
    ) -> Vec<PlanEntry> {
        if let Some(o) = exact_order(mission, keep, left) {
            return o;
        }
        let mut best = (exact_value(mission, keep, left), keep.to_vec());
        for cand in [density, self.order(keep)] {
            if cand == best.1 {
                continue;
            }
            let v = exact_value(mission, &cand, left);
            if v > best.0 + 1e-9 * best.0.abs().max(1.0) {
                best = (v, cand);
            }
        }
        best.1
    }

    /// The order of `keep` by marginal value per resource (module doc); stable for
    /// equal ratios and for the activities that gain nothing.
    pub fn order(&self, keep: &[PlanEntry]) -> Vec<PlanEntry> {
        let mut b = self.top();
        let mut left: Vec<usize> = (0..keep.len()).collect();
        let mut out = Vec::with_capacity(keep.len());
        while !left.is_empty() {
            let mut pick: Option<(usize, f64, Vec<usize>)> = None;
            for (slot, &i) in left.iter().enumerate() {
                if let Some((r, y)) = self.best_ratio(&keep[i], &b) {
                    if pick.as_ref().is_none_or(|(_, pr, _)| r > *pr + 1e-12) {
                        pick = Some((slot, r, y));
                    }
                }
            }
            let Some((slot, _, y)) = pick else {
                break;
            };
            let i = left.remove(slot);
            out.push(keep[i].clone());
            b.iter_mut().zip(&y).for_each(|(a, &u)| *a -= u);
        }
        out.extend(left.into_iter().map(|i| keep[i].clone()));
        out
    }
}
