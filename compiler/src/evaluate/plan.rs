//! The value of a whole plan under a [`Controller`], with the controller's policy
//! chosen at each activity's start from the resources actually left.

use std::collections::BTreeMap;

use rover_model::{Grid, Mission};

use super::{evaluate_pru, Controller};
use crate::pru::discretise;
use crate::solve::solve_plan_terminal;

/// `V(1, r0)` of the controller, exact (no sampling).
pub fn evaluate_plan(mission: &Mission, grid: &Grid, c: &dyn Controller) -> f64 {
    let values = evaluate_plan_values(mission, grid, c);
    values[0][grid.flat(&grid.point(&mission.initial()))]
}

/// The controller's value from the start of every plan position and every flat
/// resource vector: `values[i][r]`, `values[n] = 0`.
pub fn evaluate_plan_values(mission: &Mission, grid: &Grid, c: &dyn Controller) -> Vec<Vec<f64>> {
    let prus = discretise(mission, grid);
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
            by_key.entry(c.policy_key(i, r)).or_default().push(r);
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
