//! Exact value of any controller in the extended world: the solver's backward pass
//! with the `max` replaced by the controller's decision. A decision that is not
//! admissible (or names no module) runs skip, as the on-board executive must.

use rover_model::mission::Extensions;
use rover_model::{Grid, Mission};

use super::solve::{module_value, prepare, terminal};
use super::unbounded_retry;
use super::ExtError;
use crate::solve::PlanSolution;

/// A controller of the extended plan: the module at (plan position, level, attempt,
/// quality, flat r on the extended grid).
pub trait ExtController {
    fn decide(&self, i: usize, l: usize, a: usize, q: usize, r: usize) -> u8;
}

impl ExtController for super::ExtSolution {
    fn decide(&self, i: usize, l: usize, a: usize, q: usize, r: usize) -> u8 {
        self.policies[i].decide(l, a, q, r)
    }
}

/// A base-model policy (`solve_plan` on the base grid) run in the extended world: it
/// sees each resource clamped to its base allocation (its table covers no more), it
/// never retries (at an attempt above 0 it gives up: skip), and it never starts a
/// module whose worst case does not fit (it knows nothing of abort).
pub struct BaseInExt<'a> {
    pub base: &'a PlanSolution,
    pub base_grid: &'a Grid,
    pub ext_grid: &'a Grid,
}

impl ExtController for BaseInExt<'_> {
    fn decide(&self, i: usize, l: usize, a: usize, q: usize, r: usize) -> u8 {
        if a > 0 {
            return 0;
        }
        let point: Vec<usize> = self
            .ext_grid
            .unflat(r)
            .iter()
            .zip(&self.base_grid.dims)
            .map(|(&x, &d)| x.min(d.saturating_sub(1)))
            .collect();
        let Some(p) = self.base.policies.get(i) else {
            return 0;
        };
        if l >= p.levels || q >= p.qualities {
            return 0;
        }
        p.decide(l, q, self.base_grid.flat(&point))
    }
}

/// `values[i][r]`: the controller's value from the start of plan position `i` at
/// every flat `r` of the extended grid; `values[n] = 0`. Returns also the start index.
pub fn evaluate_values(
    mission: &Mission,
    ext: &Extensions,
    c: &dyn ExtController,
) -> Result<(Vec<Vec<f64>>, usize), ExtError> {
    if ext.is_structured() {
        return Err(ExtError::Structured);
    }
    let (grid, prus, start) = prepare(mission, ext)?;
    let n = mission.plan.len();
    let states = grid.len();
    let points: Vec<Vec<usize>> = (0..states).map(|r| grid.unflat(r)).collect();
    let mut values = vec![Vec::new(); n + 1];
    values[n] = vec![0.0; states];
    for i in (0..n).rev() {
        let entry = &mission.plan[i];
        let pru = prus.get(entry.activity).ok_or(ExtError::Mismatch)?;
        let nq = pru.reward.len();
        let mut next = terminal(pru, entry.weight, &values[i + 1]);
        for (l, level) in pru.levels.iter().enumerate().rev() {
            if level.unbounded {
                let choose = |q: usize, r: usize| c.decide(i, l, 0, q, r);
                let (values, _, _) =
                    unbounded_retry::solve_level(level, &grid, &points, &next, Some(&choose))?;
                next = values;
                continue;
            }
            let mut by_attempt = vec![vec![0.0; nq * states]; level.retries + 1];
            for a in (0..=level.retries).rev() {
                let (done, later) = by_attempt.split_at_mut(a + 1);
                let retry = later.first().map(|v| v.as_slice());
                for q in 0..nq {
                    for (r, point) in points.iter().enumerate() {
                        let mut j = usize::from(c.decide(i, l, a, q, r));
                        if !level.admits(j, q, point) {
                            j = 0;
                        }
                        done[a][q * states + r] =
                            module_value(level, &grid, point, q, j, &next, retry);
                    }
                }
            }
            next = by_attempt.swap_remove(0);
        }
        next.truncate(states);
        values[i] = next;
    }
    Ok((values, start))
}

/// `V(1, r0)` of the controller in the extended world.
pub fn evaluate(
    mission: &Mission,
    ext: &Extensions,
    c: &dyn ExtController,
) -> Result<f64, ExtError> {
    let (values, start) = evaluate_values(mission, ext, c)?;
    Ok(values[0][start])
}
