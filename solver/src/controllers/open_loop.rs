//! Open-loop: a non-reactive plan. Every plan position gets one module per level, fixed
//! ahead of time, such that the **worst case of the whole plan fits in the allocation**;
//! among all such fixed choices, the one of highest expected value, found by dynamic
//! programming over worst-case use.
//!
//! - The worst case of a fixed module sequence of one activity is, per resource, the
//!   sum over its levels of the largest grid cost of any row applicable to an input
//!   quality the sequence can actually produce there (`p > 0` outcomes).
//! - Because the plan's total worst case fits, every fixed module is admissible when it
//!   is reached from the initial allocation, so the sequence runs as planned and its
//!   value is `sum_i weight_i * E[U_i(q_final)]`.
//! - The tables are also defined off that path (the evaluation visits every start
//!   vector): a fixed module that is inadmissible in some state `(q, r)` is replaced
//!   by skip there, the same guard the executive applies.
//! - The DP: `F_n(b) = 0`, `F_i(b) = max over sequences s with worst(s) <= b of
//!   weight_i * value(s) + F_{i+1}(b - worst(s))` over grid budgets `b`; ties go to
//!   the lexicographically lowest module sequence. Dominated sequences (no cheaper in
//!   every resource and no better) are pruned first.
//! - Sequences are enumerated exhaustively (product of the levels' module counts); an
//!   activity type with more than [`MAX_SEQUENCES`] sequences only considers the first
//!   [`MAX_SEQUENCES`] in lexicographic order (a warning is logged).

use std::time::Instant;

use rover_model::{Grid, Mission};

use super::{table_bytes, Controller};
use crate::pru::{discretise, Pru};
use crate::solve::PolicyTable;

/// Cap on the module sequences considered per activity type.
pub const MAX_SEQUENCES: usize = 200_000;

/// A fixed module sequence of one activity type.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    pub modules: Vec<u8>,
    /// Worst-case grid cost per resource.
    pub worst: Vec<usize>,
    /// Expected unweighted reward `E[U(q_final)]`.
    pub value: f64,
}

pub struct OpenLoop {
    tables: Vec<PolicyTable>,
    /// The chosen sequence of each plan position.
    pub chosen: Vec<Sequence>,
    /// The DP's value `F_0(r0)` (equals the exact evaluation of the controller).
    pub planned_value: f64,
    seconds: f64,
}

impl OpenLoop {
    pub fn new(mission: &Mission, grid: &Grid) -> OpenLoop {
        let start = Instant::now();
        let prus = discretise(mission, grid);
        let seqs: Vec<Vec<Sequence>> = prus
            .iter()
            .enumerate()
            .map(|(a, pru)| {
                let all = sequences(pru);
                let nonneg = mission
                    .plan
                    .iter()
                    .filter(|e| e.activity == a)
                    .all(|e| e.weight >= 0.0);
                if nonneg {
                    prune(all)
                } else {
                    all
                }
            })
            .collect();
        let n = mission.plan.len();
        let states = grid.len();
        // f[i][b] and the argmax per (i, b)
        let mut f = vec![vec![0.0; states]; n + 1];
        let mut arg = vec![vec![0usize; states]; n];
        for i in (0..n).rev() {
            let e = &mission.plan[i];
            let cands = &seqs[e.activity];
            let offsets: Vec<usize> = cands.iter().map(|s| grid.flat(&s.worst)).collect();
            for b in 0..states {
                let point = grid.unflat(b);
                let mut best = f64::NEG_INFINITY;
                let mut best_s = 0;
                for (si, s) in cands.iter().enumerate() {
                    if s.worst.iter().zip(&point).all(|(w, p)| w <= p) {
                        let v = e.weight * s.value + f[i + 1][b - offsets[si]];
                        if v > best {
                            best = v;
                            best_s = si;
                        }
                    }
                }
                f[i][b] = best;
                arg[i][b] = best_s;
            }
        }
        let mut b = grid.flat(&grid.point(&mission.initial()));
        let planned_value = f[0][b];
        let mut chosen = Vec::with_capacity(n);
        let mut tables = Vec::with_capacity(n);
        for i in 0..n {
            let e = &mission.plan[i];
            let s = seqs[e.activity][arg[i][b]].clone();
            b -= grid.flat(&s.worst);
            tables.push(fixed_table(&prus[e.activity], grid, &s.modules));
            chosen.push(s);
        }
        OpenLoop {
            tables,
            chosen,
            planned_value,
            seconds: start.elapsed().as_secs_f64(),
        }
    }
}

/// Every module sequence of `pru` (lexicographic, skip first), with worst case and value.
pub fn sequences(pru: &Pru) -> Vec<Sequence> {
    let counts: Vec<usize> = pru.levels.iter().map(|l| l.modules.len()).collect();
    let total = counts
        .iter()
        .try_fold(1usize, |acc, &c| acc.checked_mul(c))
        .unwrap_or(usize::MAX);
    if total > MAX_SEQUENCES {
        tracing::warn!(
            activity = pru.activity,
            total,
            "open-loop: too many module sequences; only the first {MAX_SEQUENCES} are considered"
        );
    }
    let nres = pru
        .levels
        .first()
        .map(|l| l.modules[0].branches[0].worst.len())
        .unwrap_or(0);
    let mut out = Vec::new();
    let mut idx = vec![0usize; counts.len()];
    loop {
        out.push(describe(pru, &idx, nres));
        if out.len() >= MAX_SEQUENCES {
            break;
        }
        // odometer, last level fastest
        let mut d = counts.len();
        loop {
            if d == 0 {
                return out;
            }
            d -= 1;
            idx[d] += 1;
            if idx[d] < counts[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    out
}

fn describe(pru: &Pru, idx: &[usize], nres: usize) -> Sequence {
    let nq = pru.qualities;
    let mut dist = vec![0.0; nq];
    dist[0] = 1.0;
    let mut worst = vec![0usize; nres];
    for (l, &j) in idx.iter().enumerate() {
        let module = &pru.levels[l].modules[j];
        let mut next = vec![0.0; nq];
        let mut level_worst = vec![0usize; nres];
        for q in (0..nq).filter(|&q| dist[q] > 0.0) {
            let br = &module.branches[q];
            for (w, c) in level_worst.iter_mut().zip(&br.worst) {
                *w = (*w).max(*c);
            }
            for o in &br.outcomes {
                next[o.q_out] += dist[q] * o.p;
            }
        }
        for (w, c) in worst.iter_mut().zip(&level_worst) {
            *w += c;
        }
        dist = next;
    }
    let value = dist.iter().zip(&pru.reward).map(|(d, u)| d * u).sum();
    Sequence {
        modules: idx.iter().map(|&j| j as u8).collect(),
        worst,
        value,
    }
}

/// Drop sequences that another one dominates (cheaper or equal in every resource and
/// at least as valuable, strictly better somewhere or earlier in order).
fn prune(all: Vec<Sequence>) -> Vec<Sequence> {
    if all.len() > 5000 {
        return all;
    }
    let keep: Vec<bool> = all
        .iter()
        .enumerate()
        .map(|(i, s)| {
            !all.iter().enumerate().any(|(k, t)| {
                k != i
                    && t.worst.iter().zip(&s.worst).all(|(a, b)| a <= b)
                    && t.value >= s.value
                    && (t.worst != s.worst || t.value > s.value || k < i)
            })
        })
        .collect();
    all.into_iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(s, _)| s)
        .collect()
}

/// The table that runs `modules[l]` at level `l` wherever it is admissible, skip elsewhere.
fn fixed_table(pru: &Pru, grid: &Grid, modules: &[u8]) -> PolicyTable {
    let states = grid.len();
    let mut t = PolicyTable::new(pru.level_count(), pru.qualities, states);
    for (l, &j) in modules.iter().enumerate() {
        for q in 0..pru.qualities {
            let br = &pru.levels[l].modules[j as usize].branches[q];
            let row = t.row_mut(l, q);
            for (r, d) in row.iter_mut().enumerate() {
                if br.admits(&grid.unflat(r)) {
                    *d = j;
                }
            }
        }
    }
    t
}

impl Controller for OpenLoop {
    fn policy_key(&self, _i: usize, _r_start: usize) -> usize {
        0
    }
    fn policy(&self, i: usize, _key: usize) -> &PolicyTable {
        &self.tables[i]
    }
    fn library_bytes(&self) -> Option<usize> {
        Some(table_bytes(&self.tables))
    }
    fn compile_seconds(&self) -> Option<f64> {
        Some(self.seconds)
    }
}
