//! oc-exact: plan position `i` started with `r_start` runs the OC-policy built from the
//! exact opportunity cost `OC(r_start, ·)` of the rest of the plan (Definition 9).
//!
//! The OC-policy genuinely depends on `r_start`, so one is solved for every start
//! vector. Only states `r <= r_start` (componentwise) can be reached from `r_start`,
//! so each OC-policy is solved on that sub-box of the grid, which is exact and keeps
//! the cost at `sum over r_start of |box(r_start)|` instead of `|grid|^2`. A table
//! that agrees with the optimal table on its box (Theorem 3 says it must, up to exact
//! ties) shares key 0 with it; any OC-policy that differs is kept as its own table
//! under its own key, so the controller is the OC-policies, never the optimum in
//! disguise.
//!
//! **Budget.** Solving every start vector costs `prod_k d_k (d_k + 1) / 2` states per
//! position (quadratic in the grid). Up to [`FULL_BUDGET`] box states per position
//! every start vector gets its own OC-policy. Above it (large grids), the OC-policy is
//! solved for [`SAMPLED_STARTS`] start vectors per position (the grid's top corner,
//! the initial allocation and evenly spaced ones) and checked against the optimal
//! table on their boxes; the other start vectors use key 0. That shortcut rests on
//! Theorem 3, which `tests/solver_theorem3.rs` and `tests/solver_controllers.rs` check
//! state by state for every start vector on hundreds of random missions;
//! [`OcExact::sampled`] says when it was taken.

use std::time::Instant;

use rayon::prelude::*;
use rover_model::{Grid, Mission};

use super::{table_bytes, Controller};
use crate::oc::oc_terminal;
use crate::pru::{discretise, Pru};
use crate::solve::{solve_pru_tol, tie_tolerance, PlanSolution, PolicyTable};

/// Box states per position up to which every start vector is solved.
pub const FULL_BUDGET: f64 = 3e6;
/// Start vectors solved per position above the budget.
pub const SAMPLED_STARTS: usize = 8;

pub struct OcExact {
    /// `tables[i][0]` is the optimal table of position `i`; further entries are
    /// OC-policies that differ from it somewhere on their box.
    tables: Vec<Vec<PolicyTable>>,
    /// `keys[i][r_start]`.
    keys: Vec<Vec<usize>>,
    seconds: f64,
    /// Start vectors per position whose OC-policy was solved, if not all of them.
    pub sampled: Option<usize>,
}

impl OcExact {
    pub fn new(mission: &Mission, grid: &Grid, plan: &PlanSolution) -> OcExact {
        let start = Instant::now();
        let prus = discretise(mission, grid);
        let states = grid.len();
        let mut tables = Vec::new();
        let mut keys = Vec::new();
        let box_states: f64 = grid
            .dims
            .iter()
            .map(|&d| (d * (d + 1)) as f64 / 2.0)
            .product();
        let r0 = grid.flat(&grid.point(&mission.initial()));
        let starts: Vec<usize> = if box_states <= FULL_BUDGET {
            (0..states).collect()
        } else {
            let mut s: Vec<usize> = (0..SAMPLED_STARTS.saturating_sub(2))
                .map(|k| k * states / SAMPLED_STARTS.saturating_sub(2).max(1))
                .collect();
            s.push(states - 1);
            s.push(r0);
            s.sort_unstable();
            s.dedup();
            tracing::info!(
                box_states,
                solved = s.len(),
                "oc-exact: sampling start vectors"
            );
            s
        };
        let sampled = (starts.len() < states).then_some(starts.len());
        for (i, e) in mission.plan.iter().enumerate() {
            let pru = &prus[e.activity];
            let opt = &plan.policies[i];
            let v_next = &plan.v_star[i + 1];
            let differing: Vec<Option<PolicyTable>> = starts
                .par_iter()
                .map(|&r_start| box_policy(pru, grid, e.weight, v_next, r_start, opt))
                .collect();
            let mut t = vec![opt.clone()];
            let mut k = vec![0; states];
            for (&r_start, d) in starts.iter().zip(differing) {
                if let Some(table) = d {
                    // exact ties tend to recur: keep each distinct table once
                    k[r_start] = match t.iter().position(|x| *x == table) {
                        Some(idx) => idx,
                        None => {
                            t.push(table);
                            t.len() - 1
                        }
                    };
                }
            }
            tables.push(t);
            keys.push(k);
        }
        OcExact {
            tables,
            keys,
            seconds: start.elapsed().as_secs_f64(),
            sampled,
        }
    }

    /// Number of start vectors whose OC-policy differs from the optimal table (over
    /// all positions); Theorem 3 predicts 0 up to exact ties.
    pub fn differing_policies(&self) -> usize {
        self.tables.iter().map(|t| t.len() - 1).sum()
    }
}

/// Solve the OC-policy of `r_start` on the box `r <= r_start`; `None` if it agrees
/// with `opt` on every reachable state of the box, else the full-grid table (the box
/// holds the OC-policy, states outside it keep `opt`'s decisions: they cannot occur).
fn box_policy(
    pru: &Pru,
    grid: &Grid,
    weight: f64,
    v_next: &[f64],
    r_start: usize,
    opt: &PolicyTable,
) -> Option<PolicyTable> {
    let corner = grid.unflat(r_start);
    let sub = Grid::from_dims(corner.iter().map(|c| c + 1).collect(), grid.steps.clone());
    let n = sub.len();
    // map[b] = flat index on `grid` of the box's flat index b
    let map: Vec<usize> = (0..n).map(|b| grid.flat(&sub.unflat(b))).collect();
    let full_w = oc_terminal(pru, weight, v_next, r_start);
    let states = grid.len();
    let mut w = Vec::with_capacity(pru.qualities * n);
    for q in 0..pru.qualities {
        w.extend(map.iter().map(|&r| full_w[q * states + r]));
    }
    // break near-ties with the full grid's tolerance, as the optimal solve did
    let sol = solve_pru_tol(pru, &sub, &w, tie_tolerance(&full_w));
    let mut same = true;
    'outer: for l in 0..pru.level_count() {
        for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
            let (bs, os) = (sol.policy.row(l, q), opt.row(l, q));
            if map.iter().enumerate().any(|(b, &r)| bs[b] != os[r]) {
                same = false;
                break 'outer;
            }
        }
    }
    if same {
        return None;
    }
    let mut table = opt.clone();
    for l in 0..pru.level_count() {
        for q in 0..pru.qualities {
            let bs = sol.policy.row(l, q).to_vec();
            let row = table.row_mut(l, q);
            for (b, &r) in map.iter().enumerate() {
                row[r] = bs[b];
            }
        }
    }
    Some(table)
}

impl Controller for OcExact {
    fn policy_key(&self, i: usize, r_start: usize) -> usize {
        self.keys[i][r_start]
    }
    fn policy(&self, i: usize, key: usize) -> &PolicyTable {
        &self.tables[i][key]
    }
    fn library_bytes(&self) -> Option<usize> {
        Some(self.tables.iter().map(table_bytes).sum())
    }
    fn compile_seconds(&self) -> Option<f64> {
        Some(self.seconds)
    }
}
