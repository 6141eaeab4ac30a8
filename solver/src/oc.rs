//! Opportunity cost of resources (paper, Definitions 8-9; docs/solver.md).
//!
//! `OC(r, dr) = V*(i+1, r) - V*(i+1, r - dr)`: what the rest of the plan loses when
//! activity `i` leaves `r - dr` instead of `r`. The OC-policy of activity `i` started
//! with `r_start` uses the terminal `W(q, r) = weight_i * U_i(q) - OC(r_start, r_start - r)`
//! `= weight_i * U_i(q) + V*(i+1, r) - V*(i+1, r_start)`, which differs from the
//! optimal terminal by the constant `V*(i+1, r_start)` only (Theorem 3). States with
//! some `r[k] > r_start[k]` cannot be reached from `r_start`; the same formula is used
//! there so that the table is defined everywhere.

use rover_model::Grid;

use crate::pru::Pru;
use crate::solve::{solve_pru, PruSolution};

/// `OC(r, dr)` with both resource vectors as flat grid indices: `r` and `r - dr`.
pub fn opportunity_cost(v_next: &[f64], r: usize, r_minus_dr: usize) -> f64 {
    v_next[r] - v_next[r_minus_dr]
}

/// Terminal of the OC-policy: `W(q, r) = weight * U(q) - OC(r_start, r_start - r)`.
pub fn oc_terminal(pru: &Pru, weight: f64, v_next: &[f64], r_start: usize) -> Vec<f64> {
    let states = v_next.len();
    let mut w = Vec::with_capacity(pru.qualities * states);
    for q in 0..pru.qualities {
        let u = weight * pru.reward[q];
        w.extend((0..states).map(|r| u - opportunity_cost(v_next, r_start, r)));
    }
    w
}

/// The OC-policy of an activity started with `r_start` (flat), given `V*(i+1, ·)`.
pub fn oc_policy(
    pru: &Pru,
    grid: &Grid,
    weight: f64,
    v_next: &[f64],
    r_start: usize,
) -> PruSolution {
    solve_pru(pru, grid, &oc_terminal(pru, weight, v_next, r_start))
}
