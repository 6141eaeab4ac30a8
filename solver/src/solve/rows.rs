//! One level's rows in backward induction: which rows of a level are reachable
//! ([`Rows`]), what the level below looks like to them ([`Next`], [`StepNext`]), and
//! the best module of each state of a row, by the dense vector kernel
//! ([`best_row`]) or on runs for one resource ([`step_level`]).

use rayon::prelude::*;
use rover_model::Grid;

use super::for_each_line;
use super::kernel::{accumulate_outcomes, best_line, fused, LineModule, Tap};
use super::runs::RowRuns;
use super::steps::{self, Steps};
use crate::pru::{Branch, Pru};

/// The reachable rows `(l, q)` of one level, numbered densely in `q` order: a level
/// array holds only these rows (Figure 2's level arrays over all 101
/// qualities are 8 MB each, of which 73 and 31 rows are reachable, and with huge
/// pages a touched row faults in the whole 2 MiB around it).
#[derive(Debug)]
pub(super) struct Rows {
    /// `q` of each dense row, ascending.
    pub(super) q: Vec<usize>,
    /// Dense row of each `q` (`u32::MAX` if unreachable).
    pub(super) index: Vec<u32>,
}

impl Rows {
    pub(super) fn of(reach: &[bool]) -> Rows {
        let q: Vec<usize> = (0..reach.len()).filter(|&q| reach[q]).collect();
        let mut index = vec![u32::MAX; reach.len()];
        for (k, &q) in q.iter().enumerate() {
            // At most MAX_QUALITY_LEVELS (256) rows.
            index[q] = k as u32;
        }
        Rows { q, index }
    }
}

/// Taps of a branch on `grid` for a next-level array with `states` per quality row.
pub fn taps(branch: &Branch, grid: &Grid) -> Vec<Tap> {
    taps_on(branch, grid, |q| q, 0)
}

/// Taps of a branch for a next-level array whose quality `q` is row `row_of(q)`, read
/// from lines that start in row `from` (the skip row).
#[inline]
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
pub(super) enum Next<'a> {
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
#[inline]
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
#[inline]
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
#[inline]
pub(super) fn best_row<'a>(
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
#[inline]
pub(super) fn write_below(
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
pub(super) enum StepNext<'a> {
    /// A separable terminal: `g` as runs, and `u`.
    Separable(&'a Steps, &'a [f64]),
    /// The next level's reachable rows as runs; quality `q` is row `index[q]`.
    Rows(&'a [Steps], &'a [u32]),
}

/// Level `l` solved row by row on runs ([`super::steps`]), for one resource: each
/// row's values and decisions, or `None` as soon as a row (or a sum on the way)
/// would have more than [`steps::max_runs`] runs. Same sums, in the same order, and
/// the same tie rule as [`best_row`].
#[inline]
pub(super) fn step_level(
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
#[inline]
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
