//! Backward induction over one PRU: `V_L = W`, `V_l(q, r) = max_j sum p V_{l+1}(q', r - cost)`
//! over the modules admissible in `(q, r)`.

use rayon::prelude::*;
use rover_model::Grid;

use super::kernel::{best_line, LineModule, Tap};
use super::{for_each_line, PolicyTable, PruSolution};
use crate::pru::{Branch, Pru};

/// Near-ties: a module must beat the incumbent by more than `TIE_RELATIVE` times the
/// spread (max - min) of the terminal values to replace it. The spread is invariant
/// under adding a constant to the terminal, so the OC-policy (terminal shifted by
/// `V*(i+1, r_start)`) breaks exact ties exactly like the optimal policy instead of by
/// rounding noise (Theorem 3 then holds decision by decision, not only in value). The
/// value given up is at most this tolerance per decision: far below the 1e-9 the
/// values are checked to.
pub const TIE_RELATIVE: f64 = 1e-12;

/// The near-tie tolerance of a terminal (see [`TIE_RELATIVE`]).
pub fn tie_tolerance(terminal: &[f64]) -> f64 {
    let (lo, hi) = terminal
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if hi > lo {
        TIE_RELATIVE * (hi - lo)
    } else {
        0.0
    }
}

/// Rows x states of a level below which it is solved on one thread (`rover solve`
/// also reads it to decide whether to start a thread pool at all).
pub const PARALLEL_STATES: usize = 1 << 14;

/// Every level's values (for tests and for the Theorem 3 check), plus the policy.
#[derive(Debug, Clone, PartialEq)]
pub struct PruLevels {
    /// `values[l][q * states + r]` for `l in 0..=L` (`values[L]` is the terminal).
    /// Rows of unreachable `(l, q)` are 0.
    pub values: Vec<Vec<f64>>,
    pub policy: PolicyTable,
}

/// Solve one PRU with terminal value `terminal[q * states + r] = W(q, r)`.
pub fn solve_pru(pru: &Pru, grid: &Grid, terminal: &[f64]) -> PruSolution {
    solve_pru_tol(pru, grid, terminal, tie_tolerance(terminal))
}

/// [`solve_pru`] with an explicit near-tie tolerance (for solves on a sub-box of the
/// grid that must break ties like the full-grid solve: pass the full terminal's
/// [`tie_tolerance`]).
pub fn solve_pru_tol(pru: &Pru, grid: &Grid, terminal: &[f64], tol: f64) -> PruSolution {
    let mut value0 = Vec::new();
    let policy = solve_pru_in(
        pru,
        grid,
        terminal,
        tol,
        &mut Workspace::default(),
        &mut value0,
    );
    PruSolution { value0, policy }
}

/// The two level value arrays of a backward pass, kept between solves so that a plan
/// solve allocates (and page-faults) them once instead of once per activity.
#[derive(Debug, Default)]
pub struct Workspace {
    bufs: [Vec<f64>; 2],
}

/// [`solve_pru_tol`] reusing `ws`; `V_0(0, ·)` is written into `value0` (resized to
/// the grid). Unreachable rows of the level arrays are left as they are (stale values
/// from an earlier solve): no reachable row ever reads them, because every outcome of
/// a reachable `(l, q)` lands on a reachable `(l + 1, q')` (that is how
/// [`crate::pru::Pru::reachable`] is built) and skip lands on `q = 0`.
pub fn solve_pru_in(
    pru: &Pru,
    grid: &Grid,
    terminal: &[f64],
    tol: f64,
    ws: &mut Workspace,
    value0: &mut Vec<f64>,
) -> PolicyTable {
    solve_in(pru, grid, Next::Rows(terminal), tol, ws, value0)
}

/// [`solve_pru_in`] with a separable terminal `W(q, r) = u[q] + g[r]` (see
/// [`Separable`]): what a plan solve uses for every position. `value0` must not be
/// `terminal.g` (it is written while `g` is read).
pub fn solve_pru_separable_in(
    pru: &Pru,
    grid: &Grid,
    terminal: Separable<'_>,
    tol: f64,
    ws: &mut Workspace,
    value0: &mut Vec<f64>,
) -> PolicyTable {
    solve_in(pru, grid, Next::Separable(terminal), tol, ws, value0)
}

fn solve_in(
    pru: &Pru,
    grid: &Grid,
    terminal: Next<'_>,
    tol: f64,
    ws: &mut Workspace,
    value0: &mut Vec<f64>,
) -> PolicyTable {
    let states = grid.len();
    let mut got = false;
    let policy = backward(pru, grid, terminal, tol, ws, false, |l, v| {
        if l == 0 {
            value0.clear();
            value0.extend_from_slice(&v[..states]);
            got = true;
        }
    });
    debug_assert!(got, "level 0 is always seen");
    policy
}

/// `v.resize(n, 0.0)`, except that a fresh (empty) vector is allocated zeroed by the
/// allocator (`calloc`: untouched pages stay unmapped) instead of written with zeros,
/// so the pages of rows no solve ever writes are never faulted in (issue 3: in a
/// one-shot `rover solve` of a Figure-2 file, first-touch page faults of rows that stay
/// unreachable were a visible part of the process).
pub(crate) fn resize_zeroed(v: &mut Vec<f64>, n: usize) {
    if v.is_empty() {
        *v = vec![0.0; n];
    } else {
        v.resize(n, 0.0);
    }
}

/// Like [`solve_pru`] but keeps the values of every level.
pub fn solve_pru_levels(pru: &Pru, grid: &Grid, terminal: &[f64]) -> PruLevels {
    let levels = pru.level_count();
    let mut values = vec![Vec::new(); levels + 1];
    values[levels] = terminal.to_vec();
    let policy = backward(
        pru,
        grid,
        Next::Rows(terminal),
        tie_tolerance(terminal),
        &mut Workspace::default(),
        true,
        |l, v| values[l] = v.to_vec(),
    );
    PruLevels { values, policy }
}

/// The backward pass; `seen(l, values_l)` is called for each level `l < L` as soon as
/// it is computed (only two value arrays are live at any time). With
/// `zero_unreachable`, unreachable rows are set to 0 (callers that expose whole level
/// arrays); otherwise they are not touched.
fn backward(
    pru: &Pru,
    grid: &Grid,
    terminal: Next<'_>,
    tol: f64,
    ws: &mut Workspace,
    zero_unreachable: bool,
    mut seen: impl FnMut(usize, &[f64]),
) -> PolicyTable {
    let states = grid.len();
    let nq = pru.qualities;
    match terminal {
        Next::Rows(t) => assert_eq!(t.len(), nq * states, "terminal must be Q x states"),
        Next::Separable(t) => {
            assert_eq!(t.u.len(), nq, "terminal u must have one value per quality");
            assert_eq!(
                t.g.len(),
                states,
                "terminal g must have one value per state"
            );
        }
    }
    let levels = pru.level_count();
    let mut policy = PolicyTable::new(levels, nq, states);
    if levels == 0 {
        match terminal {
            Next::Rows(t) => seen(0, t),
            Next::Separable(t) => seen(0, &t.g.iter().map(|g| t.u[0] + g).collect::<Vec<_>>()),
        }
        return policy;
    }
    // One level array for a one-level PRU, else two; a fresh buffer is zeroed, a
    // reused one keeps its (never read) stale rows.
    for b in ws.bufs.iter_mut().take(levels.min(2)) {
        resize_zeroed(b, nq * states);
    }
    for l in (0..levels).rev() {
        let level_policy = &mut policy.table[l * nq * states..(l + 1) * nq * states];
        let reach = &pru.reachable[l];
        let (a, b) = ws.bufs.split_at_mut(1);
        // cur = bufs[0], next = bufs[1] (the level just solved) or the terminal
        let cur: &mut [f64] = &mut a[0];
        let next = if l + 1 == levels {
            terminal
        } else {
            Next::Rows(&b[0])
        };
        let work = |(q, (row, pol)): (usize, (&mut [f64], &mut [u8]))| {
            if !reach[q] {
                if zero_unreachable {
                    row.fill(0.0);
                }
                return;
            }
            let modules = pru.levels[l].modules.iter().map(|m| &m.branches[q]);
            best_row(grid, next, tol, modules, row, pol);
        };
        // Threads only pay off on big rows: small PRUs stay on the calling thread.
        if states * reach.iter().filter(|&&x| x).count() >= PARALLEL_STATES {
            cur.par_chunks_mut(states)
                .zip(level_policy.par_chunks_mut(states))
                .enumerate()
                .for_each(work);
        } else {
            cur.chunks_mut(states)
                .zip(level_policy.chunks_mut(states))
                .enumerate()
                .for_each(work);
        }
        seen(l, cur);
        ws.bufs.swap(0, 1);
    }
    policy
}

/// Taps of a branch on `grid` for a next-level array with `states` per quality row.
pub fn taps(branch: &Branch, grid: &Grid) -> Vec<Tap> {
    let states = grid.len() as isize;
    branch
        .outcomes
        .iter()
        .map(|o| Tap {
            base: o.q_out as isize * states - grid.flat(&o.cost) as isize,
            p: o.p,
        })
        .collect()
}

/// What the level below looks like to [`best_row`].
#[derive(Debug, Clone, Copy)]
enum Next<'a> {
    /// A `Q x states` array: `next[q * states + r]`.
    Rows(&'a [f64]),
    /// A separable terminal (see [`Separable`]).
    Separable(Separable<'a>),
}

/// A terminal of the form `W(q, r) = u[q] + g[r]`, which is what every plan position
/// has: `u[q] = weight * U(q)` and `g = V*(i + 1, ·)` (the OC-policy's terminal has the
/// same form with `g` shifted by a constant, but is still solved through the explicit
/// array by `oc::oc_policy`). The last level then needs no `Q x states`
/// terminal array: a module's sum is
/// `sum_o p_o W(q_o, r - d_o) = sum_o p_o u[q_o] + sum_d P_d g[r - d]`,
/// where `P_d` adds the probabilities of the outcomes with the same cost `d`. That is
/// one tap per distinct cost instead of one per outcome (Figure 2: 5 instead of 30)
/// reading one row instead of six, and `Q x states` doubles never written or faulted
/// in (issue 3). The values equal the explicit terminal's up to rounding (the sums
/// are associated differently; `tests/solver_mdp_export.rs` bounds it at 1e-12
/// relative, with the same policies).
#[derive(Debug, Clone, Copy)]
pub struct Separable<'a> {
    /// `u[q]` for every quality.
    pub u: &'a [f64],
    /// `g[r]` for every flat `r`.
    pub g: &'a [f64],
}

/// Taps of a branch against a separable terminal: one per distinct cost, in the order
/// of first appearance, and the constant `sum_o p_o u[q_o]`.
fn separable_taps(branch: &Branch, grid: &Grid, u: &[f64]) -> (Vec<Tap>, f64) {
    let mut c = 0.0;
    let mut taps: Vec<Tap> = Vec::with_capacity(branch.outcomes.len());
    for o in &branch.outcomes {
        c += o.p * u[o.q_out];
        let base = -(grid.flat(&o.cost) as isize);
        match taps.iter_mut().find(|t| t.base == base) {
            Some(t) => t.p += o.p,
            None => taps.push(Tap { base, p: o.p }),
        }
    }
    (taps, c)
}

/// One row `(l, q)`: the best module at every `r`, skip (module 0) first, a later
/// module replacing the incumbent only if strictly better (lowest index wins ties).
/// Works line by line along the innermost resource; on each line a module is
/// admissible from `worst[inner]` on if the outer coordinates admit it.
fn best_row<'a>(
    grid: &Grid,
    next: Next<'_>,
    tol: f64,
    mut modules: impl Iterator<Item = &'a Branch>,
    row: &mut [f64],
    pol: &mut [u8],
) {
    let skip = modules.next().expect("skip is module 0");
    debug_assert!(skip.outcomes.len() == 1 && skip.outcomes[0].q_out == 0);
    let branches: Vec<&Branch> = modules.collect();
    let (values, skip_c, all_taps): (&[f64], Option<f64>, Vec<(Vec<Tap>, f64)>) = match next {
        Next::Rows(v) => (
            v,
            None,
            branches.iter().map(|b| (taps(b, grid), 0.0)).collect(),
        ),
        Next::Separable(t) => (
            t.g,
            Some(t.u[0]),
            branches
                .iter()
                .map(|b| separable_taps(b, grid, t.u))
                .collect(),
        ),
    };
    let line = grid.dims.last().copied().unwrap_or(1);
    let inner = grid.dims.len() - 1;
    let mut mods: Vec<LineModule<'_>> = Vec::with_capacity(branches.len());
    for_each_line(grid, |point, start| {
        mods.clear();
        for (b, (t, c)) in branches.iter().zip(&all_taps) {
            let w = &b.worst;
            let outer_ok = (0..inner).all(|k| w[k] <= point[k]);
            let lo = if outer_ok && !b.outcomes.is_empty() {
                w[inner].min(line)
            } else {
                line
            };
            mods.push(LineModule { taps: t, lo, c: *c });
        }
        best_line(
            values,
            start,
            skip_c,
            &mods,
            tol,
            &mut row[start..start + line],
            &mut pol[start..start + line],
        );
    });
}
