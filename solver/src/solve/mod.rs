//! Backward induction (docs/solver.md): one PRU with any terminal value
//! ([`solve_pru`]) and the whole plan backward over activities ([`solve_plan`]).
//!
//! Ties between modules are broken towards the **lowest module index** (skip first):
//! a module replaces the incumbent only if its value is greater by more than a tiny
//! tolerance (`TIE_RELATIVE` x the spread of the terminal values), so exact ties that
//! rounding would otherwise split at random go to the lowest index, deterministically.
//!
//! A level's rows go through the dense vector kernel (`kernel`, factored modules via
//! `factor`) or, with one resource and few runs of equal values along r, run by run
//! (`steps`); both give the same bits, and the policy leaves as runs (`runs`) or one
//! byte per state.

mod boxes;
mod count;
mod factor;
mod kernel;
mod plan;
mod rows;
mod runs;
mod single;
mod steps;

pub use boxes::{for_each_line, for_each_segment, Segment};
pub use count::{plan_backups, plan_fmas, pru_backups, pru_fmas};
pub use factor::{factor, factored, Factors};
pub use kernel::{accumulate_outcomes, best_line, isa_lanes, isa_name, LineModule, Tap};
pub use plan::{
    solve_plan, solve_plan_dense, solve_plan_policy, solve_plan_runs, solve_plan_with,
    solve_position, solve_position_in, terminal as solve_plan_terminal, PlanPolicy, PlanRuns,
    PlanSolution,
};
pub use rows::{taps, Separable};
pub use runs::RunPolicy;
pub use single::{
    solve_pru, solve_pru_in, solve_pru_levels, solve_pru_separable_in, solve_pru_separable_runs_in,
    solve_pru_tol, tie_tolerance, PruLevels, Workspace, PARALLEL_STATES, TIE_RELATIVE,
};

use serde::{Deserialize, Serialize};

/// A policy: module index per state, one byte each.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyTable {
    pub levels: usize,
    pub qualities: usize,
    pub states: usize,
    /// Decision at (level `l`, quality `q`, flat `r`) = `table[(l*qualities + q)*states + r]`.
    /// Rows of unreachable `(l, q)` (see [`crate::pru::Pru::reachable`]) hold skip (0).
    pub table: Vec<u8>,
}

impl PolicyTable {
    /// An all-skip table of the given shape.
    pub fn new(levels: usize, qualities: usize, states: usize) -> PolicyTable {
        PolicyTable {
            levels,
            qualities,
            states,
            table: vec![0; levels * qualities * states],
        }
    }

    pub fn decide(&self, l: usize, q: usize, r: usize) -> u8 {
        self.table[(l * self.qualities + q) * self.states + r]
    }

    /// The decisions of row `(l, q)` over every flat `r`.
    pub fn row(&self, l: usize, q: usize) -> &[u8] {
        let s = (l * self.qualities + q) * self.states;
        &self.table[s..s + self.states]
    }

    pub fn row_mut(&mut self, l: usize, q: usize) -> &mut [u8] {
        let s = (l * self.qualities + q) * self.states;
        &mut self.table[s..s + self.states]
    }

    /// Size of the table in bytes (one byte per state).
    pub fn bytes(&self) -> usize {
        self.table.len()
    }
}

/// The solution of one PRU.
#[derive(Debug, Clone, PartialEq)]
pub struct PruSolution {
    /// `V_0(q = 0, r)` for every flat `r`.
    pub value0: Vec<f64>,
    pub policy: PolicyTable,
}
