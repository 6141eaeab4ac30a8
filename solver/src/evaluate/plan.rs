//! The value of a whole plan under a [`Controller`], with the controller's policy
//! chosen at each activity's start from the resources actually left.

use std::collections::BTreeMap;

use rover_model::{Grid, Mission};

use super::reach::reachable_starts;
use super::{evaluate_pru, Controller};
use crate::pru::{discretise, Pru};
use crate::solve::solve_plan_terminal;

/// `V(1, r0)` of the controller, exact (no sampling). Only the start states the
/// controller can meet from `r0` are evaluated ([`reachable_starts`]); the value is
/// bit-identical to `evaluate_plan_values(..)[0][r0]` (the `evaluate_reach` test).
pub fn evaluate_plan(mission: &Mission, grid: &Grid, c: &dyn Controller) -> f64 {
    let prus = discretise(mission, grid);
    let reach = reachable_starts(mission, grid, &prus, c);
    let values = backward(mission, grid, &prus, c, Some(&reach));
    values[0][grid.flat(&grid.point(&mission.initial()))]
}

/// The controller's value from the start of every plan position and every flat
/// resource vector: `values[i][r]`, `values[n] = 0`.
pub fn evaluate_plan_values(mission: &Mission, grid: &Grid, c: &dyn Controller) -> Vec<Vec<f64>> {
    let prus = discretise(mission, grid);
    backward(mission, grid, &prus, c, None)
}

/// The backward pass; with `reach`, only the policies picked at reachable start
/// states are evaluated and every other start state is left at 0 (never read by a
/// reachable one: reachability follows every state evaluation reads).
fn backward(
    mission: &Mission,
    grid: &Grid,
    prus: &[Pru],
    c: &dyn Controller,
    reach: Option<&[Vec<bool>]>,
) -> Vec<Vec<f64>> {
    let n = mission.plan.len();
    let states = grid.len();
    let mut values = vec![Vec::new(); n + 1];
    values[n] = vec![0.0; states];
    for i in (0..n).rev() {
        let entry = &mission.plan[i];
        let pru = &prus[entry.activity];
        let w = solve_plan_terminal(pru, entry.weight, &values[i + 1]);
        let mut by_key: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for r in 0..states {
            if reach.is_none_or(|m| m[i][r]) {
                by_key.entry(c.policy_key(i, r)).or_default().push(r);
            }
        }
        let mut cur = vec![0.0; states];
        for (key, starts) in by_key {
            let v = evaluate_pru(pru, grid, c.policy(i, key), &w);
            for r in starts {
                cur[r] = v[r];
            }
        }
        values[i] = cur;
    }
    values
}
