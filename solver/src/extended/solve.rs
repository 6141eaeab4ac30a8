//! Exact backward induction for the extended model, written plainly (no kernels):
//! per plan position, per level from the last, per attempt from the last, per input
//! quality and grid point, the best admissible module. Ties go to the lowest module
//! index (a module replaces the incumbent only if strictly better), as in the base
//! solver.
//!
//! Level `l` with `retries = K` has states `(a, q, r)`, `a in 0..=K` attempts used:
//! `V_l(a, q, r) = max_j Σ p · next`, where `next` is `V_l(a+1, q, r')` when `j` is a
//! declared module, the outcome's quality is 0 and `a < K`, and `V_{l+1}(0, q', r')`
//! otherwise (`V_L(0, q, r) = W(q, r)`). A level with `retries = "unbounded"` has one
//! stationary row, solved as a fixed point by [`super::unbounded_retry`].

use std::time::Instant;

use rover_model::mission::Extensions;
use rover_model::{Grid, Mission};

use super::model::{discretise, ext_grid, step, ExtLevel, ExtPru};
use super::unbounded_retry;
use super::ExtError;
use crate::solve::PolicyTable;

/// The policy of one plan position: decision at (level, attempt, quality, flat r).
#[derive(Debug, Clone, PartialEq)]
pub struct ExtPolicy {
    /// First table row of each level (`row_of[l] + a` is the row of attempt `a`).
    pub row_of: Vec<usize>,
    /// `table.levels` counts (level, attempt) rows.
    pub table: PolicyTable,
}

impl ExtPolicy {
    /// The module at level `l`, attempt `a` (0 = first), input quality `q`, flat `r`.
    /// `a` is clamped to the level's rows, so an unbounded level (one stationary row)
    /// answers for any attempt number.
    pub fn decide(&self, l: usize, a: usize, q: usize, r: usize) -> u8 {
        let end = self.row_of.get(l + 1).copied().unwrap_or(self.table.levels);
        let rows = end.saturating_sub(self.row_of[l]).max(1);
        self.table.decide(self.row_of[l] + a.min(rows - 1), q, r)
    }
}

/// The optimal controller of the extended plan.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtSolution {
    /// `V*(i, r0)`: the optimal value from the start allocation.
    pub value: f64,
    /// `v_star[i][r]` on [`ExtSolution::grid`], `v_star[n] = 0`.
    pub v_star: Vec<Vec<f64>>,
    pub policies: Vec<ExtPolicy>,
    /// The grid up to the capacities.
    pub grid: Grid,
    /// Flat index of the start allocation.
    pub start: usize,
    /// Decision states solved (positions x levels x attempts x qualities x points).
    pub states: usize,
    /// Bytes of all policy tables.
    pub policy_bytes: usize,
    pub seconds: f64,
}

/// `W(q, r) = weight·U(q) + next(r)` laid out `[q * states + r]`.
pub(crate) fn terminal(pru: &ExtPru, weight: f64, next: &[f64]) -> Vec<f64> {
    pru.reward
        .iter()
        .flat_map(|u| next.iter().map(move |v| weight * u + v))
        .collect()
}

/// Check the pair, build the grid and the discretised model (structured missions
/// included: the caller decides whether it can run them).
pub(crate) fn prepare(
    mission: &Mission,
    ext: &Extensions,
) -> Result<(Grid, Vec<ExtPru>, usize), ExtError> {
    if !ext.fits(mission) {
        return Err(ExtError::Mismatch);
    }
    // Checked before the grid is built, so `Grid::len` cannot overflow.
    rover_model::mission::validate::grid_points(
        ext.capacity
            .iter()
            .copied()
            .zip(mission.resources.iter().map(|r| r.step)),
    )
    .ok_or(ExtError::TooLarge)?;
    let grid = ext_grid(mission, ext);
    let start = grid.flat(&grid.point(&mission.initial()));
    let prus = discretise(mission, ext, &grid);
    Ok((grid, prus, start))
}

/// Solve the extended plan exactly (renewable resources, abort, bounded and unbounded
/// retries). A mission with task graphs or a partially ordered plan needs a different
/// controller state: [`ExtError::Structured`] (see `super::solve_structured`).
pub fn solve(mission: &Mission, ext: &Extensions) -> Result<ExtSolution, ExtError> {
    if ext.is_structured() {
        return Err(ExtError::Structured);
    }
    let t0 = Instant::now();
    let (grid, prus, start) = prepare(mission, ext)?;
    let n = mission.plan.len();
    let states = grid.len();
    let points: Vec<Vec<usize>> = (0..states).map(|r| grid.unflat(r)).collect();
    let mut v_star = vec![Vec::new(); n + 1];
    v_star[n] = vec![0.0; states];
    let mut policies = Vec::with_capacity(n);
    let mut solved = 0usize;
    for i in (0..n).rev() {
        let entry = &mission.plan[i];
        let pru = prus.get(entry.activity).ok_or(ExtError::Mismatch)?;
        let w = terminal(pru, entry.weight, &v_star[i + 1]);
        let (v0, policy, count) = solve_pru(pru, &grid, &points, &w)?;
        solved = solved.saturating_add(count);
        v_star[i] = v0;
        policies.push(policy);
    }
    policies.reverse();
    let policy_bytes = policies.iter().map(|p| p.table.bytes()).sum();
    Ok(ExtSolution {
        value: v_star[0][start],
        v_star,
        policies,
        grid,
        start,
        states: solved,
        policy_bytes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// One activity: `V_0(0, 0, r)` for every `r`, the policy, the states solved.
pub(crate) fn solve_pru(
    pru: &ExtPru,
    grid: &Grid,
    points: &[Vec<usize>],
    terminal: &[f64],
) -> Result<(Vec<f64>, ExtPolicy, usize), ExtError> {
    let states = grid.len();
    let nq = pru.reward.len();
    let mut row_of = Vec::with_capacity(pru.levels.len());
    let mut rows = 0;
    for level in &pru.levels {
        row_of.push(rows);
        rows += level.retries + 1;
    }
    let mut table = PolicyTable::new(rows, nq, states);
    // `next` holds V_{l+1}(attempt 0, q, r) as [q * states + r].
    let mut next = terminal.to_vec();
    for (l, level) in pru.levels.iter().enumerate().rev() {
        if level.unbounded {
            let (values, decisions, _) =
                unbounded_retry::solve_level(level, grid, points, &next, None)?;
            for q in 0..nq {
                table
                    .row_mut(row_of[l], q)
                    .copy_from_slice(&decisions[q * states..(q + 1) * states]);
            }
            next = values;
            continue;
        }
        // values[a] = V_l(a, ·, ·); filled from the last attempt down.
        let mut values = vec![vec![0.0; nq * states]; level.retries + 1];
        for a in (0..=level.retries).rev() {
            let (done, later) = values.split_at_mut(a + 1);
            let retry = later.first().map(|v| v.as_slice());
            let row = row_of[l] + a;
            for q in 0..nq {
                for (r, point) in points.iter().enumerate() {
                    let (best, j) = best_module(level, grid, point, q, &next, retry);
                    done[a][q * states + r] = best;
                    table.row_mut(row, q)[r] = j;
                }
            }
        }
        next = values.swap_remove(0);
    }
    next.truncate(states);
    let count = (rows * nq).saturating_mul(states);
    Ok((next, ExtPolicy { row_of, table }, count))
}

/// The best module at `(l, a, q, point)` and its value.
fn best_module(
    level: &ExtLevel,
    grid: &Grid,
    point: &[usize],
    q: usize,
    next: &[f64],
    retry: Option<&[f64]>,
) -> (f64, u8) {
    let mut best = f64::NEG_INFINITY;
    let mut arg = 0u8;
    for j in 0..level.modules.len() {
        if !level.admits(j, q, point) {
            continue;
        }
        let v = module_value(level, grid, point, q, j, next, retry);
        if v > best {
            best = v;
            arg = u8::try_from(j).unwrap_or(0);
        }
    }
    (best, arg)
}

/// `Σ p · next` of module `j` (admissible) at `(a, q, point)`; `retry` is
/// `V_l(a + 1, ·, ·)` when `a < K`, `None` on the last attempt.
pub(crate) fn module_value(
    level: &ExtLevel,
    grid: &Grid,
    point: &[usize],
    q: usize,
    j: usize,
    next: &[f64],
    retry: Option<&[f64]>,
) -> f64 {
    let states = grid.len();
    level.modules[j][q]
        .outcomes
        .iter()
        .map(|o| {
            let s = step(grid, point, o);
            let v = match retry {
                Some(again) if j != 0 && s.q == 0 => again[q * states + s.dest],
                _ => next[s.q * states + s.dest],
            };
            o.p * v
        })
        .sum()
}
