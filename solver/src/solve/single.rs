//! Backward induction over one PRU: `V_L = W`, `V_l(q, r) = max_j sum p V_{l+1}(q', r - cost)`
//! over the modules admissible in `(q, r)`.

use rayon::prelude::*;
use rover_model::Grid;

use super::rows::{best_row, step_level, write_below, Next, Rows, Separable, StepNext};
use super::runs::{RowRuns, RunPolicy};
use super::steps::{self, Steps};
use super::{PolicyTable, PruSolution};
use crate::pru::Pru;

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
    /// Never hold a level as runs ([`super::steps`]): every level through the dense
    /// kernel (to compare the two, and to measure the kernel alone).
    dense_only: bool,
    /// Levels solved as runs so far.
    run_levels: usize,
}

impl Workspace {
    /// A workspace whose solves run every level through the dense kernel.
    pub fn dense_only() -> Workspace {
        Workspace {
            dense_only: true,
            ..Workspace::default()
        }
    }

    /// How many levels the solves in this workspace held as runs ([`super::steps`]).
    pub fn run_levels(&self) -> usize {
        self.run_levels
    }
}

/// [`solve_pru_tol`] reusing `ws`; `V_0(0, ·)` is written into `value0` (resized to
/// the grid). The level arrays hold reachable rows only: every outcome of a reachable
/// `(l, q)` lands on a reachable `(l + 1, q')` (that is how
/// [`crate::pru::Pru::reachable`] is built) and skip lands on `q = 0`.
pub fn solve_pru_in(
    pru: &Pru,
    grid: &Grid,
    terminal: &[f64],
    tol: f64,
    ws: &mut Workspace,
    value0: &mut Vec<f64>,
) -> PolicyTable {
    solve_in(pru, grid, Next::Rows(terminal, None, None), tol, ws, value0)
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

/// [`solve_pru_separable_in`] with the policy made as runs along r row by row
/// ([`RunPolicy`]): no one-byte-per-state table is ever built (`rover solve`'s
/// default). `None` if a count does not fit the runs' u32 indices.
pub fn solve_pru_separable_runs_in(
    pru: &Pru,
    grid: &Grid,
    terminal: Separable<'_>,
    tol: f64,
    ws: &mut Workspace,
    value0: &mut Vec<f64>,
) -> Option<RunPolicy> {
    u32::try_from(grid.len()).ok()?;
    let states = grid.len();
    let mut form = Form::Runs(vec![Vec::new(); pru.level_count()]);
    backward(
        pru,
        grid,
        Next::Separable(terminal),
        tol,
        ws,
        &mut form,
        |l, v, rows| {
            if l == 0 {
                level0(v, rows, states, value0);
            }
        },
    );
    let Form::Runs(levels) = form else {
        unreachable!("backward keeps the form it is given")
    };
    // Level `l`'s runs are its reachable rows' in `q` order.
    let rows = pru.reachable.iter().zip(&levels).flat_map(|(reach, runs)| {
        let mut runs = runs.iter();
        reach
            .iter()
            .map(move |&r| if r { runs.next() } else { None })
    });
    RunPolicy::from_rows(pru.level_count(), pru.qualities, states, rows)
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
    let mut form = Form::Dense(PolicyTable::new(pru.level_count(), pru.qualities, states));
    backward(pru, grid, terminal, tol, ws, &mut form, |l, v, rows| {
        if l == 0 {
            level0(v, rows, states, value0);
        }
    });
    let Form::Dense(table) = form else {
        unreachable!("backward keeps the form it is given")
    };
    table
}

/// `V_0(q = 0, ·)` out of level 0's dense rows into `value0`.
fn level0(v: &[f64], rows: &Rows, states: usize, value0: &mut Vec<f64>) {
    let k = rows.index[0] as usize;
    value0.clear();
    value0.extend_from_slice(&v[k * states..(k + 1) * states]);
}

/// Like [`solve_pru`] but keeps the values of every level.
pub fn solve_pru_levels(pru: &Pru, grid: &Grid, terminal: &[f64]) -> PruLevels {
    let levels = pru.level_count();
    let states = grid.len();
    let mut values = vec![Vec::new(); levels + 1];
    values[levels] = terminal.to_vec();
    let mut form = Form::Dense(PolicyTable::new(levels, pru.qualities, states));
    backward(
        pru,
        grid,
        Next::Rows(terminal, None, None),
        tie_tolerance(terminal),
        &mut Workspace::default(),
        &mut form,
        |l, v, rows| {
            // The whole `Q x states` array, unreachable rows 0.
            let mut full = vec![0.0; pru.qualities * states];
            for (k, &q) in rows.q.iter().enumerate() {
                full[q * states..(q + 1) * states]
                    .copy_from_slice(&v[k * states..(k + 1) * states]);
            }
            values[l] = full;
        },
    );
    let Form::Dense(policy) = form else {
        unreachable!("backward keeps the form it is given")
    };
    PruLevels { values, policy }
}

/// What [`backward`] makes of each reachable row's decisions.
enum Form {
    /// One byte per state, every row (unreachable rows stay skip).
    Dense(PolicyTable),
    /// `runs[l][k]`: the runs of level `l`'s `k`-th reachable row ([`Rows`]).
    Runs(Vec<Vec<RowRuns>>),
}

/// The backward pass; `seen(l, values_l, rows_l)` is called for each level `l < L` as
/// soon as it is computed, with the level's reachable rows only (`values_l[k * states
/// + r]` for the `k`-th reachable `q`); only two level arrays are live at any time.
fn backward(
    pru: &Pru,
    grid: &Grid,
    terminal: Next<'_>,
    tol: f64,
    ws: &mut Workspace,
    form: &mut Form,
    mut seen: impl FnMut(usize, &[f64], &Rows),
) {
    let states = grid.len();
    check_terminal(pru, terminal, states);
    let levels = pru.level_count();
    if levels == 0 {
        return seen_terminal(pru, terminal, seen);
    }
    let rows: Vec<Rows> = pru.reachable[..levels]
        .iter()
        .map(|r| Rows::of(r))
        .collect();
    // Levels as runs (`steps`): one resource, and a separable terminal whose `g` has
    // few runs (the end of a plan: `V*(n, ·) = 0`); the levels above stay runs while
    // their rows do.
    let cap = steps::max_runs(states);
    let runs_ok = !ws.dense_only
        && grid.dims.len() == 1
        && (steps::MIN_STATES..=(u32::MAX / 2) as usize).contains(&states);
    let g_runs = match terminal {
        Next::Separable(t) if runs_ok => Steps::of(t.g, cap),
        _ => None,
    };
    // Level `l + 1` as runs, when it was solved as runs.
    let mut next_runs: Option<Vec<Steps>> = None;
    for l in (0..levels).rev() {
        let step_next = match (&g_runs, &next_runs, terminal) {
            (Some(g), _, Next::Separable(t)) if l + 1 == levels => {
                Some(StepNext::Separable(g, t.u))
            }
            (_, Some(r), _) => Some(StepNext::Rows(r, &rows[l + 1].index)),
            _ => None,
        };
        let parallel = rows[l].q.len() * states >= PARALLEL_STATES;
        if let Some(solved) =
            step_next.and_then(|sn| step_level(pru, l, &rows[l], grid, sn, tol, parallel))
        {
            next_runs = Some(keep_runs_level(
                l, &rows[l], solved, states, ws, form, &mut seen,
            ));
            continue;
        }
        let below = next_runs.take();
        let level = Level {
            pru,
            grid,
            l,
            rows: &rows,
            terminal,
            tol,
        };
        level.solve_dense(below.as_deref(), ws, form, &mut seen);
    }
}

/// The terminal has the shape the PRU's qualities and the grid give.
fn check_terminal(pru: &Pru, terminal: Next<'_>, states: usize) {
    let nq = pru.qualities;
    match terminal {
        Next::Rows(t, _, _) => assert_eq!(t.len(), nq * states, "terminal must be Q x states"),
        Next::Separable(t) => {
            assert_eq!(t.u.len(), nq, "terminal u must have one value per quality");
            assert_eq!(
                t.g.len(),
                states,
                "terminal g must have one value per state"
            );
        }
    }
}

/// A PRU without levels: its level 0 is the terminal.
fn seen_terminal(pru: &Pru, terminal: Next<'_>, mut seen: impl FnMut(usize, &[f64], &Rows)) {
    match terminal {
        Next::Rows(t, _, _) => seen(0, t, &Rows::of(&vec![true; pru.qualities])),
        Next::Separable(t) => {
            let only0 = Rows::of(&[true]);
            seen(
                0,
                &t.g.iter().map(|g| t.u[0] + g).collect::<Vec<_>>(),
                &only0,
            )
        }
    }
}

/// Keep level `l` solved on runs: its decisions into the policy, its values (written
/// out only for level 0, the one the caller reads) as the next level's runs.
fn keep_runs_level(
    l: usize,
    here: &Rows,
    solved: Vec<(Steps, RowRuns)>,
    states: usize,
    ws: &mut Workspace,
    form: &mut Form,
    seen: &mut impl FnMut(usize, &[f64], &Rows),
) -> Vec<Steps> {
    let (values, decisions): (Vec<Steps>, Vec<RowRuns>) = solved.into_iter().unzip();
    match form {
        Form::Dense(table) => {
            for (&q, d) in here.q.iter().zip(&decisions) {
                d.write(table.row_mut(l, q));
            }
        }
        Form::Runs(runs) => runs[l] = decisions,
    }
    if l == 0 {
        let n = here.q.len() * states;
        if ws.bufs[0].len() < n {
            ws.bufs[0] = vec![0.0; n];
        }
        let cur = &mut ws.bufs[0][..n];
        for (row, v) in cur.chunks_mut(states).zip(&values) {
            v.write(row);
        }
        seen(l, cur, here);
    }
    ws.run_levels += 1;
    values
}

/// One level solved by the dense kernel, over the level below (or the terminal).
struct Level<'a> {
    pru: &'a Pru,
    grid: &'a Grid,
    l: usize,
    rows: &'a [Rows],
    terminal: Next<'a>,
    tol: f64,
}

impl Level<'_> {
    /// Solve every reachable row of the level into `ws.bufs[0]` (then swapped to be
    /// the next level's `bufs[1]`); `below` is the level below when it was solved on
    /// runs.
    fn solve_dense(
        &self,
        below: Option<&[Steps]>,
        ws: &mut Workspace,
        form: &mut Form,
        seen: &mut impl FnMut(usize, &[f64], &Rows),
    ) {
        let (pru, grid, l, tol) = (self.pru, self.grid, self.l, self.tol);
        let states = grid.len();
        let nq = pru.qualities;
        let levels = pru.level_count();
        let here = &self.rows[l];
        let n = here.q.len() * states;
        let parallel = n >= PARALLEL_STATES;
        // Every reachable row is written whole before it is read, so a buffer is only
        // replaced when too short (zeroed by the allocator: fresh pages stay unmapped
        // until written), never cleared.
        if ws.bufs[0].len() < n {
            ws.bufs[0] = vec![0.0; n];
        }
        let skip_index = match below {
            Some(r) => write_below(pru, l, here, r, &self.rows[l + 1], states, &mut ws.bufs[1]),
            None => Vec::new(),
        };
        let (a, b) = ws.bufs.split_at_mut(1);
        let cur: &mut [f64] = &mut a[0][..n];
        let next = if l + 1 == levels {
            self.terminal
        } else {
            let index = &self.rows[l + 1].index;
            match below {
                None => Next::Rows(
                    &b[0][..self.rows[l + 1].q.len() * states],
                    Some(index),
                    None,
                ),
                Some(r) if skip_index.is_empty() => {
                    Next::Rows(&b[0][..r.len() * states], Some(index), Some((r, index)))
                }
                Some(r) => Next::Rows(&b[0][..states], Some(&skip_index), Some((r, index))),
            }
        };
        let work = |k: usize, row: &mut [f64], pol: &mut [u8]| {
            let q = here.q[k];
            let modules = pru.levels[l].modules.iter().map(|m| &m.branches[q]);
            best_row(grid, next, tol, modules, row, pol);
        };
        // Threads only pay off on big rows: small PRUs stay on the calling thread.
        match form {
            Form::Dense(table) => {
                let level_policy = &mut table.table[l * nq * states..(l + 1) * nq * states];
                let mut pols: Vec<&mut [u8]> = level_policy
                    .chunks_mut(states)
                    .zip(&pru.reachable[l])
                    .filter_map(|(p, &r)| r.then_some(p))
                    .collect();
                if parallel {
                    cur.par_chunks_mut(states)
                        .zip(pols.par_iter_mut())
                        .enumerate()
                        .for_each(|(k, (row, pol))| work(k, row, pol));
                } else {
                    cur.chunks_mut(states)
                        .zip(pols.iter_mut())
                        .enumerate()
                        .for_each(|(k, (row, pol))| work(k, row, pol));
                }
            }
            Form::Runs(runs) => {
                // Each row's decisions go through a scratch row and leave as runs.
                let encode = |pol: &mut Vec<u8>, (k, row): (usize, &mut [f64])| {
                    work(k, row, pol);
                    RowRuns::of(pol)
                };
                runs[l] = if parallel {
                    cur.par_chunks_mut(states)
                        .enumerate()
                        .map_init(|| vec![0u8; states], encode)
                        .collect()
                } else {
                    let mut pol = vec![0u8; states];
                    cur.chunks_mut(states)
                        .enumerate()
                        .map(|x| encode(&mut pol, x))
                        .collect()
                };
            }
        }
        seen(l, cur, here);
        ws.bufs.swap(0, 1);
    }
}
