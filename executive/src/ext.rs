//! Extension missions in the executive: the journal records and the
//! resource arithmetic of renewals, aborts and retries, kept out of the base loop.
//!
//! Semantics (`rover_model::ext`), applied so the executive follows the extended
//! solver's grid model step for step (which is what makes the Monte-Carlo mean of
//! `rover up --policy exact` agree with `rover_solver::ext::solve`'s value):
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
//! Each level attempt is one [`ExtRecord::Step`] (never a base `Record::Step`), so a
//! resumed executive replays attempts, renewals and aborts exactly. Base journals are
//! unchanged: the records are a new variant appended to `Record`.

use rover_model::{Grid, PlanEntry};
use serde::{Deserialize, Serialize};

use crate::record::Step;
use crate::state::State;

/// Journal records of extension missions and of plan repair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ExtRecord {
    /// One attempt of a level of an extension mission.
    Step(ExtStep),
    /// The executive repaired the plan (`crate::repair`); applies `plan`.
    Repair(crate::repair::Repair),
    /// One level of a task-graph activity finished (run or skipped; see
    /// `crate::run::graph`). New variants go last so earlier journals decode unchanged.
    Graph(GraphStep),
    /// The executive chose the next entry of a partially ordered plan
    /// (`crate::order`); moves to the chosen pair's position.
    Order(crate::order::OrderChoice),
}

impl ExtRecord {
    /// The level step this record journals, if it is one (an attempt of a sequence
    /// level, or a level of a task graph).
    pub fn step(&self) -> Option<&ExtStep> {
        match self {
            ExtRecord::Step(s) => Some(s),
            ExtRecord::Graph(g) => Some(&g.ext),
            ExtRecord::Repair(_) | ExtRecord::Order(_) => None,
        }
    }
}

/// One level of a task-graph activity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphStep {
    /// `step.level` / `step.module` / `step.proposed` are the real level and modules
    /// (not wire choices); `attempt` is 0 and `retry` false (no retries in a graph).
    pub ext: ExtStep,
    /// Frontier state (`rover_model::ext::frontier::GraphStates` index) the level was
    /// chosen in, and the one it led to.
    pub frontier: u32,
    pub frontier_after: u32,
    /// The wire choice commanded (`rover_model::ext::frontier::Choices`); 0 when the
    /// level was skipped (nothing commanded).
    pub choice: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtStep {
    /// As a base step; `level` is the real level, `resources_after` includes the
    /// renewal, `status` says whether the module was aborted.
    pub step: Step,
    /// Attempt number at this level (0 = first).
    pub attempt: u32,
    /// What the outcome renewed (base units, before the capacity clamp).
    pub renewed: Vec<u64>,
    /// The level stays open for another attempt.
    pub retry: bool,
}

/// Replay of an [`ExtRecord`] (called from `State::apply`).
pub fn apply(s: &mut State, rec: &ExtRecord) {
    match rec {
        ExtRecord::Step(e) => {
            let st = &e.step;
            s.next_command_id = s.next_command_id.max(st.command_id + 1);
            s.in_flight = None;
            s.resources = st.resources_after.clone();
            s.budget = st.budget_after.clone();
            if e.retry {
                s.attempt = e.attempt as usize + 1;
            } else {
                s.quality = st.quality_out as usize;
                s.level += 1;
                s.attempt = 0;
            }
        }
        ExtRecord::Graph(g) => {
            // A graph step finishes one level; the activity's quality is the output of
            // its last level, which is always the last to finish (the only sink).
            apply(s, &ExtRecord::Step(g.ext.clone()));
            s.frontier = g.frontier_after as usize;
        }
        ExtRecord::Order(c) => crate::order::apply(s, c),
        ExtRecord::Repair(r) => {
            s.plan = r
                .plan
                .iter()
                .map(|&(activity, weight)| PlanEntry {
                    activity: activity as usize,
                    weight,
                })
                .collect();
            s.plan_version = r.plan_version;
        }
    }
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
