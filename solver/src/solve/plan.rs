//! The whole plan, backward over activities (Theorem 2):
//! `W_i(q, r) = weight_i * U_i(q) + V*(i+1, r)`, `V*(n, ·) = 0` (0-based positions).
//!
//! [`solve_plan`] keeps `V*(i, ·)` of every position (the OC controllers and the
//! region compiler read them); [`solve_plan_policy`] keeps only what is live during
//! backward induction — the two level arrays of the PRU being solved, its terminal and
//! `V*(i+1, ·)` — and returns `V*(0, ·)` with the policies (what `rover solve` needs).

use std::time::Instant;

use rover_model::{Grid, Mission};

use super::rows::Separable;
use super::single::{solve_pru_separable_in, solve_pru_separable_runs_in, Workspace, TIE_RELATIVE};
use super::{PolicyTable, PruSolution, RunPolicy};
use crate::pru::{discretise_reachable, Pru};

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

/// The optimal policy of a plan and its value from the start, without the
/// value-to-go of later positions (see [`solve_plan_policy`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanPolicy {
    /// `V*(0, r)` for every flat `r`.
    pub value0: Vec<f64>,
    pub policies: Vec<PolicyTable>,
    /// As [`PlanSolution::states`].
    pub states: usize,
    /// Wall time of the solve (discretisation included), seconds.
    pub seconds: f64,
}

/// [`PlanPolicy`] with each policy table compressed to runs along `r` as soon as it
/// is made ([`RunPolicy`]), so at most one dense table is resident.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRuns {
    pub value0: Vec<f64>,
    pub policies: Vec<RunPolicy>,
    pub states: usize,
    pub seconds: f64,
}

/// Solve the mission's plan on `grid`.
pub fn solve_plan(mission: &Mission, grid: &Grid) -> PlanSolution {
    let start = Instant::now();
    let prus = discretise_reachable(mission, grid);
    let mut sol = solve_plan_with(mission, &prus, grid);
    sol.seconds = start.elapsed().as_secs_f64();
    sol
}

/// [`solve_plan`] keeping only the live value arrays: the same policies and the same
/// `V*(0, ·)`, bit for bit, with `n` fewer value arrays resident.
pub fn solve_plan_policy(mission: &Mission, grid: &Grid) -> PlanPolicy {
    let start = Instant::now();
    let prus = discretise_reachable(mission, grid);
    let mut value0 = vec![0.0; grid.len()];
    let mut policies = Vec::with_capacity(mission.plan.len());
    let states = backward_plan(
        mission,
        &prus,
        grid,
        &mut value0,
        &mut Workspace::default(),
        |_, _| {},
        |pru, w, tol, ws, value| {
            policies.push(solve_pru_separable_in(pru, grid, w, tol, ws, value))
        },
    );
    policies.reverse();
    PlanPolicy {
        value0,
        policies,
        states,
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// [`solve_plan_policy`] keeping the policies as runs ([`PlanRuns`]); `None` if the
/// grid has more states than the runs' u32 indices hold.
pub fn solve_plan_runs(mission: &Mission, grid: &Grid) -> Option<PlanRuns> {
    u32::try_from(grid.len()).ok()?;
    let start = Instant::now();
    let prus = discretise_reachable(mission, grid);
    let mut value0 = vec![0.0; grid.len()];
    let mut policies = Vec::with_capacity(mission.plan.len());
    let mut fits = true;
    let states = backward_plan(
        mission,
        &prus,
        grid,
        &mut value0,
        &mut Workspace::default(),
        |_, _| {},
        // Each row leaves the solver as runs: no one-byte-per-state table is built.
        |pru, w, tol, ws, value| match solve_pru_separable_runs_in(pru, grid, w, tol, ws, value) {
            Some(r) => policies.push(r),
            None => fits = false,
        },
    );
    policies.reverse();
    fits.then(|| PlanRuns {
        value0,
        policies,
        states,
        seconds: start.elapsed().as_secs_f64(),
    })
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

/// One plan position alone: the optimal policy of `pru` with the terminal
/// `weight * U(q) + next[r]` ([`terminal`]), solved exactly as [`solve_plan`] solves
/// that position (the separable terminal and the same near-tie tolerance), so its
/// policy and `V_0` are bit-identical to the plan's when `next` is `V*(i + 1, ·)`.
pub fn solve_position(pru: &Pru, grid: &Grid, weight: f64, next: &[f64]) -> PruSolution {
    solve_position_in(pru, grid, weight, next, &mut Workspace::default())
}

/// [`solve_position`] in a given workspace (for instance [`Workspace::dense_only`]).
pub fn solve_position_in(
    pru: &Pru,
    grid: &Grid,
    weight: f64,
    next: &[f64],
    ws: &mut Workspace,
) -> PruSolution {
    let mut u = Vec::new();
    weighted_reward(pru, weight, &mut u);
    let tol = terminal_tolerance(pru, weight, next);
    let mut value0 = Vec::new();
    let policy = solve_pru_separable_in(
        pru,
        grid,
        Separable { u: &u, g: next },
        tol,
        ws,
        &mut value0,
    );
    PruSolution { value0, policy }
}

/// `u[q] = weight * U(q)`, the quality part of a position's separable terminal (the
/// same products as [`terminal`], so the two agree bit for bit).
fn weighted_reward(pru: &Pru, weight: f64, u: &mut Vec<f64>) {
    u.clear();
    u.extend(pru.reward.iter().map(|r| weight * r));
}

/// `tie_tolerance(&terminal(pru, weight, next))` without building or scanning the
/// terminal: rounding is monotone, so the smallest (largest) `fl(u_q + v_r)` over all
/// pairs is `fl(min u + min v)` (`fl(max u + max v)`), bit for bit.
fn terminal_tolerance(pru: &Pru, weight: f64, next: &[f64]) -> f64 {
    let (vlo, vhi) = min_max(next.iter().copied());
    let (ulo, uhi) = min_max(pru.reward.iter().map(|r| weight * r));
    let (lo, hi) = (ulo + vlo, uhi + vhi);
    if hi > lo {
        TIE_RELATIVE * (hi - lo)
    } else {
        0.0
    }
}

/// Min and max of finite values; plain comparisons so the loop vectorises.
fn min_max(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (if x < lo { x } else { lo }, if x > hi { x } else { hi })
    })
}

/// [`solve_plan`] with every level through the dense kernel, none held as runs
/// (`solve::steps`): the same values and policies bit for bit; for benchmarks of the
/// kernel itself.
pub fn solve_plan_dense(mission: &Mission, grid: &Grid) -> PlanSolution {
    let start = Instant::now();
    let prus = discretise_reachable(mission, grid);
    let mut sol = solve_plan_in(mission, &prus, grid, Workspace::dense_only());
    sol.seconds = start.elapsed().as_secs_f64();
    sol
}

/// [`solve_plan`] on already discretised PRUs (`prus[a]` for activity type `a`).
pub fn solve_plan_with(mission: &Mission, prus: &[Pru], grid: &Grid) -> PlanSolution {
    solve_plan_in(mission, prus, grid, Workspace::default())
}

fn solve_plan_in(mission: &Mission, prus: &[Pru], grid: &Grid, mut ws: Workspace) -> PlanSolution {
    let start = Instant::now();
    let n = mission.plan.len();
    let mut v_star = vec![Vec::new(); n + 1];
    v_star[n] = vec![0.0; grid.len()];
    let mut value0 = vec![0.0; grid.len()];
    let mut policies = Vec::with_capacity(n);
    let states = backward_plan(
        mission,
        prus,
        grid,
        &mut value0,
        &mut ws,
        |i, v| v_star[i] = v.to_vec(),
        |pru, w, tol, ws, value| {
            policies.push(solve_pru_separable_in(pru, grid, w, tol, ws, value))
        },
    );
    policies.reverse();
    PlanSolution {
        v_star,
        policies,
        states,
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// Backward over the plan. `value` comes in as `V*(n, ·)` (zeros) and leaves as
/// `V*(0, ·)`; `keep(i, V*(i, ·))` sees every position's values as they are made.
/// `solve(pru, terminal, tol, ws, value)` solves each position, last first, writing
/// its `V*(i, ·)` into `value` and keeping its policy in the form the caller wants.
/// Returns the number of decision states solved.
fn backward_plan(
    mission: &Mission,
    prus: &[Pru],
    grid: &Grid,
    value: &mut Vec<f64>,
    ws: &mut Workspace,
    mut keep: impl FnMut(usize, &[f64]),
    mut solve: impl FnMut(&Pru, Separable<'_>, f64, &mut Workspace, &mut Vec<f64>),
) -> usize {
    let n = mission.plan.len();
    let states = grid.len();
    let mut solved = 0usize;
    // V*(i + 1, ·), read while V*(i, ·) is written into `value`.
    let mut g = Vec::with_capacity(states);
    let mut u = Vec::new();
    for i in (0..n).rev() {
        let entry = &mission.plan[i];
        let pru = &prus[entry.activity];
        std::mem::swap(value, &mut g);
        let tol = terminal_tolerance(pru, entry.weight, &g);
        debug_assert_eq!(
            tol.to_bits(),
            super::tie_tolerance(&terminal(pru, entry.weight, &g)).to_bits()
        );
        weighted_reward(pru, entry.weight, &mut u);
        solve(pru, Separable { u: &u, g: &g }, tol, ws, value);
        solved += pru.reachable[..pru.level_count()]
            .iter()
            .map(|r| r.iter().filter(|&&x| x).count())
            .sum::<usize>()
            * states;
        keep(i, value);
    }
    solved
}
