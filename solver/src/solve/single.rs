//! Backward induction over one PRU: `V_L = W`, `V_l(q, r) = max_j sum p V_{l+1}(q', r - cost)`
//! over the modules admissible in `(q, r)`.

use rayon::prelude::*;
use rover_model::Grid;

use super::kernel::{accumulate_outcomes, best_line, fused, LineModule, Tap};
use super::runs::{RowRuns, RunPolicy};
use super::steps::{self, Steps};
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

/// The reachable rows `(l, q)` of one level, numbered densely in `q` order: a level
/// array holds only these rows (Figure 2's level arrays over all 101
/// qualities are 8 MB each, of which 73 and 31 rows are reachable, and with huge
/// pages a touched row faults in the whole 2 MiB around it).
#[derive(Debug)]
struct Rows {
    /// `q` of each dense row, ascending.
    q: Vec<usize>,
    /// Dense row of each `q` (`u32::MAX` if unreachable).
    index: Vec<u32>,
}

impl Rows {
    fn of(reach: &[bool]) -> Rows {
        let q: Vec<usize> = (0..reach.len()).filter(|&q| reach[q]).collect();
        let mut index = vec![u32::MAX; reach.len()];
        for (k, &q) in q.iter().enumerate() {
            // At most MAX_QUALITY_LEVELS (256) rows.
            index[q] = k as u32;
        }
        Rows { q, index }
    }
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
    let levels = pru.level_count();
    if levels == 0 {
        let all = Rows::of(&vec![true; nq]);
        match terminal {
            Next::Rows(t, _, _) => seen(0, t, &all),
            Next::Separable(t) => {
                let only0 = Rows::of(&[true]);
                seen(
                    0,
                    &t.g.iter().map(|g| t.u[0] + g).collect::<Vec<_>>(),
                    &only0,
                )
            }
        }
        return;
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
        let n = rows[l].q.len() * states;
        let here = &rows[l];
        let parallel = n >= PARALLEL_STATES;
        let step_next = match (&g_runs, &next_runs, terminal) {
            (Some(g), _, Next::Separable(t)) if l + 1 == levels => {
                Some(StepNext::Separable(g, t.u))
            }
            (_, Some(r), _) => Some(StepNext::Rows(r, &rows[l + 1].index)),
            _ => None,
        };
        if let Some(solved) =
            step_next.and_then(|sn| step_level(pru, l, here, grid, sn, tol, parallel))
        {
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
            next_runs = Some(values);
            continue;
        }
        // Every reachable row is written whole before it is read, so a buffer is only
        // replaced when too short (zeroed by the allocator: fresh pages stay unmapped
        // until written), never cleared.
        if ws.bufs[0].len() < n {
            ws.bufs[0] = vec![0.0; n];
        }
        let below = next_runs.take();
        let skip_index = match &below {
            Some(r) => write_below(pru, l, here, r, &rows[l + 1], states, &mut ws.bufs[1]),
            None => Vec::new(),
        };
        let (a, b) = ws.bufs.split_at_mut(1);
        let cur: &mut [f64] = &mut a[0][..n];
        let next = if l + 1 == levels {
            terminal
        } else {
            let index = &rows[l + 1].index;
            match &below {
                None => Next::Rows(&b[0][..rows[l + 1].q.len() * states], Some(index), None),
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

/// Taps of a branch on `grid` for a next-level array with `states` per quality row.
pub fn taps(branch: &Branch, grid: &Grid) -> Vec<Tap> {
    taps_on(branch, grid, |q| q, 0)
}

/// Taps of a branch for a next-level array whose quality `q` is row `row_of(q)`, read
/// from lines that start in row `from` (the skip row).
fn taps_on(branch: &Branch, grid: &Grid, row_of: impl Fn(usize) -> usize, from: usize) -> Vec<Tap> {
    let states = grid.len() as isize;
    branch
        .outcomes
        .iter()
        .map(|o| Tap {
            base: (row_of(o.q_out) as isize - from as isize) * states - grid.flat(&o.cost) as isize,
            p: o.p,
        })
        .collect()
}

/// What the level below looks like to [`best_row`].
#[derive(Debug, Clone, Copy)]
enum Next<'a> {
    /// Rows of `states` values: quality `q` is row `index[q]` (row `q` if `None`:
    /// a `Q x states` terminal). With the level's runs (`steps`; row `index[q]` of
    /// them for quality `q`), factored modules mix from those, and the dense rows may
    /// hold only what is read directly.
    Rows(
        &'a [f64],
        Option<&'a [u32]>,
        Option<(&'a [Steps], &'a [u32])>,
    ),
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
/// in. The values equal the explicit terminal's up to rounding (the sums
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

/// How [`best_row`] sums one module: its taps, the constant added, and the row they
/// read if not the next level's values (a factored branch's mixed row).
struct ModuleSum {
    taps: Vec<Tap>,
    c: f64,
    mixed: Option<Vec<f64>>,
}

/// A module's sum against next-level rows ([`Next::Rows`]): a factored branch
/// ([`super::factor`]) mixes its output qualities' rows into one row over every state
/// first and is summed over its costs on that row; any other over its outcomes.
fn row_sum(
    b: &Branch,
    grid: &Grid,
    values: &[f64],
    row_of: impl Fn(usize) -> usize,
    from: usize,
    runs: Option<(&[Steps], &[u32])>,
) -> ModuleSum {
    let states = grid.len();
    let Some(f) = &b.factors else {
        return ModuleSum {
            taps: taps_on(b, grid, row_of, from),
            c: 0.0,
            mixed: None,
        };
    };
    let mut mixed = vec![0.0; states];
    match runs {
        Some((rows, index)) => {
            let terms: Vec<(&Steps, f64)> = f
                .qualities
                .iter()
                .map(|&(q, a)| (&rows[index[q] as usize], a))
                .collect();
            steps::mix_into(&terms, fused(), &mut mixed);
        }
        None => {
            let mix: Vec<Tap> = f
                .qualities
                .iter()
                .map(|&(q, a)| Tap {
                    base: (row_of(q) as isize - from as isize) * states as isize,
                    p: a,
                })
                .collect();
            accumulate_outcomes(values, &mix, from * states, &mut mixed);
        }
    }
    // The kernel reads a module's row at `base + line_start + t`, and lines start at
    // `from * states` in `values`: the mixed row starts at 0.
    let taps = f
        .costs
        .iter()
        .map(|&(d, b)| Tap {
            base: -(d as isize) - (from * states) as isize,
            p: b,
        })
        .collect();
    ModuleSum {
        taps,
        c: 0.0,
        mixed: Some(mixed),
    }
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
    // Lines read `values` from `skip_row * states` on: skip lands on `q = 0`.
    let (values, skip_row, skip_c, all_taps): (&[f64], usize, Option<f64>, Vec<ModuleSum>) =
        match next {
            Next::Rows(v, index, runs) => {
                let row_of = |q: usize| index.map_or(q, |ix| ix[q] as usize);
                let from = row_of(0);
                (
                    v,
                    from,
                    None,
                    branches
                        .iter()
                        .map(|b| row_sum(b, grid, v, row_of, from, runs))
                        .collect(),
                )
            }
            Next::Separable(t) => (
                t.g,
                0,
                Some(t.u[0]),
                branches
                    .iter()
                    .map(|b| {
                        let (taps, c) = separable_taps(b, grid, t.u);
                        ModuleSum {
                            taps,
                            c,
                            mixed: None,
                        }
                    })
                    .collect(),
            ),
        };
    let line = grid.dims.last().copied().unwrap_or(1);
    let inner = grid.dims.len() - 1;
    let mut mods: Vec<LineModule<'_>> = Vec::with_capacity(branches.len());
    for_each_line(grid, |point, start| {
        mods.clear();
        for (b, sum) in branches.iter().zip(&all_taps) {
            let w = &b.worst;
            let outer_ok = (0..inner).all(|k| w[k] <= point[k]);
            let lo = if outer_ok && !b.outcomes.is_empty() {
                w[inner].min(line)
            } else {
                line
            };
            mods.push(LineModule {
                taps: &sum.taps,
                lo,
                c: sum.c,
                src: sum.mixed.as_deref(),
            });
        }
        best_line(
            values,
            skip_row * grid.len() + start,
            skip_c,
            &mods,
            tol,
            &mut row[start..start + line],
            &mut pol[start..start + line],
        );
    });
}

/// A dense level `l` over a level below held as runs (`below`, its reachable rows
/// `rows_below`): factored modules mix from the runs, so only the rows read directly
/// are written out into `buf`: the skip row (`q = 0`) alone, or every row if some
/// module of a reachable row sums its outcomes unfactored. Returns the quality-to-row
/// index of the skip row alone (`q = 0` is row 0, no other quality is written), or an
/// empty index if every row was written (in `rows_below` order).
fn write_below(
    pru: &Pru,
    l: usize,
    here: &Rows,
    below: &[Steps],
    rows_below: &Rows,
    states: usize,
    buf: &mut Vec<f64>,
) -> Vec<u32> {
    let reads_rows = here.q.iter().any(|&q| {
        pru.levels[l].modules[1..]
            .iter()
            .any(|m| m.branches[q].factors.is_none() && !m.branches[q].outcomes.is_empty())
    });
    let (written, skip_index): (Vec<&Steps>, Vec<u32>) = if reads_rows {
        (below.iter().collect(), Vec::new())
    } else {
        let mut index = vec![u32::MAX; pru.qualities];
        index[0] = 0;
        (vec![&below[rows_below.index[0] as usize]], index)
    };
    let m = written.len() * states;
    if buf.len() < m {
        *buf = vec![0.0; m];
    }
    for (row, v) in buf.chunks_mut(states).zip(written) {
        v.write(row);
    }
    skip_index
}

/// The level below as [`step_level`] reads it.
#[derive(Clone, Copy)]
enum StepNext<'a> {
    /// A separable terminal: `g` as runs, and `u`.
    Separable(&'a Steps, &'a [f64]),
    /// The next level's reachable rows as runs; quality `q` is row `index[q]`.
    Rows(&'a [Steps], &'a [u32]),
}

/// Level `l` solved row by row on runs ([`super::steps`]), for one resource: each
/// row's values and decisions, or `None` as soon as a row (or a sum on the way)
/// would have more than [`steps::max_runs`] runs. Same sums, in the same order, and
/// the same tie rule as [`best_row`].
fn step_level(
    pru: &Pru,
    l: usize,
    here: &Rows,
    grid: &Grid,
    next: StepNext<'_>,
    tol: f64,
    parallel: bool,
) -> Option<Vec<(Steps, RowRuns)>> {
    let row = |&q: &usize| {
        let modules = pru.levels[l].modules.iter().map(|m| &m.branches[q]);
        step_row(grid, next, tol, modules)
    };
    if parallel {
        here.q.par_iter().map(row).collect()
    } else {
        here.q.iter().map(row).collect()
    }
}

/// One row `(l, q)` on runs (see [`step_level`]).
fn step_row<'a>(
    grid: &Grid,
    next: StepNext<'_>,
    tol: f64,
    mut modules: impl Iterator<Item = &'a Branch>,
) -> Option<(Steps, RowRuns)> {
    let states = grid.len();
    let end = states as u32;
    let (cap, fused) = (steps::max_runs(states), fused());
    let _skip = modules.next().expect("skip is module 0");
    let (skip, skip_c) = match next {
        StepNext::Separable(g, u) => (g, Some(u[0])),
        StepNext::Rows(rows, index) => (&rows[index[0] as usize], None),
    };
    let mut sums = Vec::new();
    for b in modules {
        // As in `best_row`: admissible from `worst` on, nowhere without outcomes.
        let lo = if b.outcomes.is_empty() {
            states
        } else {
            b.worst[0].min(states)
        };
        if lo >= states {
            sums.push(None);
            continue;
        }
        let lo = lo as u32;
        let sum = match (next, &b.factors) {
            (StepNext::Separable(g, u), _) => {
                let (taps, c) = separable_taps(b, grid, u);
                let terms: Vec<(&Steps, u32, f64)> =
                    taps.iter().map(|t| (g, (-t.base) as u32, t.p)).collect();
                steps::sum(&terms, c, lo, end, fused, cap)?
            }
            (StepNext::Rows(rows, index), Some(f)) => {
                let mix: Vec<(&Steps, u32, f64)> = f
                    .qualities
                    .iter()
                    .map(|&(q, a)| (&rows[index[q] as usize], 0, a))
                    .collect();
                let mixed = steps::sum(&mix, 0.0, 0, end, fused, cap)?;
                let terms: Vec<(&Steps, u32, f64)> = f
                    .costs
                    .iter()
                    .map(|&(d, p)| (&mixed, d as u32, p))
                    .collect();
                steps::sum(&terms, 0.0, lo, end, fused, cap)?
            }
            (StepNext::Rows(rows, index), None) => {
                let terms: Vec<(&Steps, u32, f64)> = b
                    .outcomes
                    .iter()
                    .map(|o| (&rows[index[o.q_out] as usize], o.offset as u32, o.p))
                    .collect();
                steps::sum(&terms, 0.0, lo, end, fused, cap)?
            }
        };
        sums.push(Some(sum));
    }
    steps::best(skip, skip_c, &sums, tol, cap)
}
