//! The extended model (`rover_model::mission::extensions`) discretised on the compiler's grid, and
//! its one transition rule, shared by the solver and the evaluator so both read the
//! same semantics.
//!
//! Grid: resource `k` spans `0..=floor(capacity_k/step_k)` (`== initial` unless
//! renewable), so with no extension it is exactly `Grid::new`. A use costs
//! `ceil(use/step)`, a renewal is worth `floor(renew/step)`: both round against the
//! controller, so a coarse policy never counts on resources it may not have.

use rover_model::mission::Extensions;
use rover_model::{Grid, Mission};

/// One outcome row on the grid (rows with `p == 0` only count for the worst case).
#[derive(Debug, Clone, PartialEq)]
pub struct ExtOutcome {
    pub q_out: usize,
    pub p: f64,
    pub cost: Vec<usize>,
    pub renew: Vec<usize>,
}

/// Module `j` from one input quality.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtBranch {
    pub outcomes: Vec<ExtOutcome>,
    /// Largest grid cost per resource over every applicable row.
    pub worst: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExtLevel {
    /// `modules[j].branches[q]`; `j = 0` is skip.
    pub modules: Vec<Vec<ExtBranch>>,
    pub abort: bool,
    pub retries: usize,
    /// `retries = "unbounded"`: one stationary row, solved as a fixed point.
    pub unbounded: bool,
}

/// One activity type of the extended model.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtPru {
    pub reward: Vec<f64>,
    pub levels: Vec<ExtLevel>,
}

/// Where an outcome leads from a grid point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Step {
    /// The level's output quality (0 when aborted).
    pub q: usize,
    /// Flat index of the resources after the outcome.
    pub dest: usize,
}

/// The grid up to the capacities.
pub fn ext_grid(mission: &Mission, ext: &Extensions) -> Grid {
    let dims = mission
        .resources
        .iter()
        .zip(&ext.capacity)
        .map(|(r, &c)| {
            usize::try_from(c / r.step)
                .unwrap_or(usize::MAX)
                .saturating_add(1)
        })
        .collect();
    Grid::from_dims(dims, mission.resources.iter().map(|r| r.step).collect())
}

/// Grid units of base-unit amounts, rounded up (uses) or down (renewals).
fn units(amounts: &[u64], steps: &[u64], up: bool) -> Vec<usize> {
    amounts
        .iter()
        .zip(steps)
        .map(|(&a, &s)| {
            let u = if up { a.div_ceil(s) } else { a / s };
            usize::try_from(u).unwrap_or(usize::MAX)
        })
        .collect()
}

/// Discretise every activity type (`Extensions::fits(mission)` must hold).
pub fn discretise(mission: &Mission, ext: &Extensions, grid: &Grid) -> Vec<ExtPru> {
    let nq = mission.quality_levels;
    let nres = grid.dims.len();
    let skip = vec![
        ExtBranch {
            outcomes: vec![ExtOutcome {
                q_out: 0,
                p: 1.0,
                cost: vec![0; nres],
                renew: vec![0; nres],
            }],
            worst: vec![0; nres],
        };
        nq
    ];
    mission
        .activities
        .iter()
        .enumerate()
        .map(|(a, act)| ExtPru {
            reward: act.reward.clone(),
            levels: act
                .levels
                .iter()
                .enumerate()
                .map(|(l, level)| {
                    let le = ext.level(a, l);
                    let mut modules = vec![skip.clone()];
                    for (jm, m) in level.modules.iter().enumerate() {
                        let mut branches = vec![
                            ExtBranch {
                                outcomes: Vec::new(),
                                worst: vec![0; nres],
                            };
                            nq
                        ];
                        for (k, row) in m.outcomes.iter().enumerate() {
                            let cost = units(&row.use_, &grid.steps, true);
                            let zero = vec![0; nres];
                            let renew_base = ext.renew(a, l, jm + 1, k).unwrap_or(&zero);
                            let renew = units(renew_base, &grid.steps, false);
                            for b in branches
                                .iter_mut()
                                .take(row.from.hi.saturating_add(1))
                                .skip(row.from.lo)
                            {
                                for (w, c) in b.worst.iter_mut().zip(&cost) {
                                    *w = (*w).max(*c);
                                }
                                if row.p > 0.0 {
                                    b.outcomes.push(ExtOutcome {
                                        q_out: row.q,
                                        p: row.p,
                                        cost: cost.clone(),
                                        renew: renew.clone(),
                                    });
                                }
                            }
                        }
                        modules.push(branches);
                    }
                    ExtLevel {
                        modules,
                        abort: le.abort,
                        retries: if le.unbounded { 0 } else { le.retries as usize },
                        unbounded: le.unbounded,
                    }
                })
                .collect(),
        })
        .collect()
}

impl ExtLevel {
    /// May module `j` start from input quality `q` at grid point `point`? Skip always;
    /// a declared module if its worst case fits, or whatever the resources when the
    /// level allows abort. Out-of-range `j` or `q`: no.
    pub fn admits(&self, j: usize, q: usize, point: &[usize]) -> bool {
        let Some(b) = self.modules.get(j).and_then(|m| m.get(q)) else {
            return false;
        };
        j == 0 || self.abort || b.worst.iter().zip(point).all(|(w, r)| w <= r)
    }
}

/// The transition of one outcome from `point` (flat `at`): the row's use if it fits,
/// then its renewal clamped at the capacity; an abort (quality 0, every resource
/// losing `min(use, left)`, no renewal) if it does not.
pub fn step(grid: &Grid, point: &[usize], o: &ExtOutcome) -> Step {
    let fits = o.cost.iter().zip(point).all(|(c, r)| c <= r);
    let mut dest = 0usize;
    for (k, &r) in point.iter().enumerate() {
        let left = r.saturating_sub(o.cost[k]);
        let after = if fits {
            left.saturating_add(o.renew[k])
                .min(grid.dims[k].saturating_sub(1))
        } else {
            left
        };
        dest = dest.saturating_add(after.saturating_mul(grid.strides[k]));
    }
    Step {
        q: if fits { o.q_out } else { 0 },
        dest,
    }
}
