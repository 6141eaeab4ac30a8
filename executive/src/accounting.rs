//! What a step does to the resources, in the grid model the policies were compiled
//! for (`rover_model::mission::extensions` gives the semantics), so that the executive
//! follows the solver step for step (which is what makes the Monte-Carlo mean of
//! `rover up --policy exact` agree with the solver's value):
//! - **allotment**: a module is given `min(left, budget * step)` per resource, and the
//!   hardware cuts it short when it would spend more (the sim's abort). So "the row
//!   does not fit" is exactly the grid's `ceil(use/step) > budget`.
//! - **abort** (level `abort = true`: any module may start): the outcome comes back
//!   `Aborted`, quality 0, each resource having lost `min(use, allotment)`, no renewal.
//! - **renewal**: after a completed row, `left = min(left - use + renew, capacity)`;
//!   the budget gains `floor(renew/step)`, clamped to the grid.
//! - **retry** (level `retries = K`): a declared module with output quality 0 at
//!   attempt `a < K` leaves the level open: attempt `a + 1`, same input quality.
//!
//! A base mission is the case of no renewal, no abort and no retry: `left - use`, and
//! the budget `b - ceil(use/step)`, never above the grid point of what is left.

use rover_model::{Grid, Mission};

/// The grid point of the allocation: the top of the grid for a base mission; below it
/// when the grid reaches up to a renewable resource's capacity.
pub fn initial_budget(mission: &Mission, grid: &Grid) -> Vec<u64> {
    grid.point(&mission.initial())
        .into_iter()
        .map(|p| p as u64)
        .collect()
}

/// What a module is given: `min(left, budget * step)` per resource.
pub fn allotment(grid: &Grid, left: &[u64], budget: &[u64]) -> Vec<u64> {
    left.iter()
        .zip(budget)
        .zip(&grid.steps)
        .map(|((&l, &b), &s)| l.min(b.saturating_mul(s)))
        .collect()
}

/// Resources actually left after an outcome: `min(left - used + renewed, capacity)`.
pub fn left_after(left: &[u64], used: &[u64], renewed: &[u64], capacity: &[u64]) -> Vec<u64> {
    left.iter()
        .zip(used)
        .zip(renewed)
        .zip(capacity)
        .map(|(((&l, &u), &n), &c)| l.saturating_sub(u).saturating_add(n).min(c.max(l)))
        .collect()
}

/// The grid budget after an outcome: `min(b - ceil(used/step) + floor(renewed/step),
/// top of the grid)`, never above the grid point of what is actually left.
pub fn budget_after(
    grid: &Grid,
    budget: &[u64],
    used: &[u64],
    renewed: &[u64],
    left: &[u64],
) -> Vec<u64> {
    let cost = grid.cost(used);
    let point = grid.point(left);
    budget
        .iter()
        .enumerate()
        .map(|(k, &b)| {
            let gain = renewed[k] / grid.steps[k].max(1);
            let top = (grid.dims[k] - 1) as u64;
            b.saturating_sub(cost[k] as u64)
                .saturating_add(gain)
                .min(top)
                .min(point[k] as u64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn abort_and_renew_follow_the_grid() {
        // time step 10 (0..=90), energy step 1 up to capacity 40.
        let grid = Grid::from_dims(vec![91, 41], vec![10, 1]);
        let left = vec![900, 20];
        let budget = vec![90, 20];
        assert_eq!(allotment(&grid, &left, &budget), vec![900, 20]);
        // A recharge: 120 s, +24 Wh (clamped at 40).
        let after = left_after(&left, &[120, 0], &[0, 24], &[900, 40]);
        assert_eq!(after, vec![780, 40]);
        assert_eq!(
            budget_after(&grid, &budget, &[120, 0], &[0, 24], &after),
            vec![78, 40]
        );
        // Abort: the exhausted resource goes to 0, the other loses its use.
        let after = left_after(&[35, 20], &[35, 5], &[0, 0], &[900, 40]);
        assert_eq!(after, vec![0, 15]);
        assert_eq!(
            budget_after(&grid, &[3, 20], &[35, 5], &[0, 0], &after),
            vec![0, 15]
        );
        // The allotment is the budget when the actual amount is off the grid.
        assert_eq!(allotment(&grid, &[37, 20], &[3, 20]), vec![30, 20]);
    }
}
