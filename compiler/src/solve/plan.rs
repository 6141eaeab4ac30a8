//! The whole plan, backward over activities (Theorem 2):
//! `W_i(q, r) = weight_i * U_i(q) + V*(i+1, r)`, `V*(n, ·) = 0` (0-based positions).

use std::time::Instant;

use rover_model::{Grid, Mission};

use super::{solve_pru, PolicyTable};
use crate::pru::{discretise, Pru};

/// The optimal controller of a plan.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanSolution {
    /// `v_star[i][r] = V*(i, r)` for `i in 0..=n`; `v_star[n]` is all zeros.
    pub v_star: Vec<Vec<f64>>,
    /// The optimal policy of each plan position.
    pub policies: Vec<PolicyTable>,
    /// Decision states solved: the sum over plan positions and levels `l < L` of
    /// (reachable qualities at `l`) x (grid points). Unreachable `(l, q)` rows — at
    /// level 0 every `q > 0` — are not solved and not counted.
    pub states: usize,
    /// Wall time of the solve (discretisation included), seconds.
    pub seconds: f64,
}

/// Solve the mission's plan on `grid`.
pub fn solve_plan(mission: &Mission, grid: &Grid) -> PlanSolution {
    let start = Instant::now();
    let prus = discretise(mission, grid);
    let mut sol = solve_plan_with(mission, &prus, grid);
    sol.seconds = start.elapsed().as_secs_f64();
    sol
}

/// `W_i(q, r) = weight * U(q) + next[r]`, laid out `[q * states + r]`.
pub fn terminal(pru: &Pru, weight: f64, next: &[f64]) -> Vec<f64> {
    let mut w = Vec::with_capacity(pru.qualities * next.len());
    for q in 0..pru.qualities {
        let u = weight * pru.reward[q];
        w.extend(next.iter().map(|v| u + v));
    }
    w
}

/// [`solve_plan`] on already discretised PRUs (`prus[a]` for activity type `a`).
pub fn solve_plan_with(mission: &Mission, prus: &[Pru], grid: &Grid) -> PlanSolution {
    let start = Instant::now();
    let n = mission.plan.len();
    let states = grid.len();
    let mut v_star = vec![Vec::new(); n + 1];
    v_star[n] = vec![0.0; states];
    let mut policies = vec![None; n];
    let mut solved = 0usize;
    for i in (0..n).rev() {
        let entry = &mission.plan[i];
        let pru = &prus[entry.activity];
        let w = terminal(pru, entry.weight, &v_star[i + 1]);
        let sol = solve_pru(pru, grid, &w);
        solved += pru.reachable[..pru.level_count()]
            .iter()
            .map(|r| r.iter().filter(|&&x| x).count())
            .sum::<usize>()
            * states;
        v_star[i] = sol.value0;
        policies[i] = Some(sol.policy);
    }
    PlanSolution {
        v_star,
        policies: policies.into_iter().map(|p| p.expect("solved")).collect(),
        states: solved,
        seconds: start.elapsed().as_secs_f64(),
    }
}
