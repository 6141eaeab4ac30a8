//! A mission flattened to an explicit finite-horizon MDP, for third-party solvers
//! (bench/mdptoolbox_compare.py feeds it to `mdptoolbox-hiive`'s FiniteHorizon).
//!
//! States: every reachable decision state `[i, l < L_i, q, r]` (grid vectors `r`), then
//! an absorbing end state and an absorbing dead state. Actions: `0..A` with `A` the
//! largest module count of any level (skip = 0).
//! - `[i, l, q, r]`, action `j` admissible: its outcomes go to `[i, l+1, q', r - cost]`
//!   with reward 0; at the last level `l = L_i - 1` they go straight to
//!   `[i+1, 0, 0, r - cost]` (or the end state) and the action's reward is the expected
//!   completion reward `weight_i * sum_o p_o U_i(q_o)`. Folding the completion into the
//!   last decision keeps the MDP exact (rewards enter the Bellman sum linearly) and
//!   gives the third-party solver fewer states and a shorter horizon than a layer of
//!   explicit "activity done" states would.
//! - inadmissible or missing module: to the dead state with reward [`FORBIDDEN`]
//!   (never optimal: skip is always admissible).
//! - an activity type without levels is one pass-through row `[i, 0, 0, r]`: every
//!   action goes to `[i+1, 0, 0, r]` with reward `weight_i * U_i(0)`.
//! - end and dead: self loop, reward 0.
//!
//! Every path reaches the end (or dead) state after exactly
//! `N = sum_i max(L_i, 1)` steps, so the horizon-`N` value of the initial state is
//! `V*(0, r0)`.
//!
//! File format (little endian): magic `b"RVRMDP2\0"`, then u64 `states`, `actions`,
//! `horizon`, `initial_state`; then for each action `a` its transition matrix in CSR
//! form: u64 `nnz_a`, `states + 1` i64 row pointers, `nnz_a` i32 column indices
//! (sorted within each row, no duplicates), `nnz_a` f64 probabilities; then
//! `states * actions` f64 rewards `R[s * actions + a]`. CSR is what scipy's sparse
//! matrices (the toolbox's fast path) hold, so the reader builds them without copies.

use std::collections::HashMap;
use std::io::{self, Write};

use rover_model::{Grid, Mission};

use crate::pru::{discretise, Pru};

/// Reward of a forbidden action (inadmissible module).
pub const FORBIDDEN: f64 = -1e9;

/// The shape of a flattened mission: everything but the transitions, which
/// [`write`] streams one action at a time.
pub struct FlatMdp<'a> {
    mission: &'a Mission,
    grid: &'a Grid,
    prus: Vec<Pru>,
    /// Row id of each `(i, l, q)` kept; state = id * grid states + r.
    row_id: HashMap<(usize, usize, usize), usize>,
    pub states: usize,
    pub actions: usize,
    pub horizon: usize,
    pub initial: usize,
}

/// Why a mission cannot be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(
        "the flattened MDP has {0} states; the format's i32 column indices hold at most 2^31 - 1"
    )]
    TooManyStates(usize),
    #[error("writing the MDP: {0}")]
    Io(#[from] io::Error),
}

fn rows(pru: &Pru) -> usize {
    pru.level_count().max(1)
}

pub fn flatten<'a>(m: &'a Mission, grid: &'a Grid) -> Result<FlatMdp<'a>, ExportError> {
    let prus = discretise(m, grid);
    let s = grid.len();
    let actions = prus
        .iter()
        .flat_map(|p| p.levels.iter().map(|l| l.modules.len()))
        .max()
        .unwrap_or(1);
    let mut row_id: HashMap<(usize, usize, usize), usize> = HashMap::new();
    for (i, e) in m.plan.iter().enumerate() {
        let pru = &prus[e.activity];
        for l in 0..rows(pru) {
            for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
                let id = row_id.len();
                row_id.insert((i, l, q), id);
            }
        }
    }
    let states = row_id.len() * s + 2;
    if states > i32::MAX as usize {
        return Err(ExportError::TooManyStates(states));
    }
    let r0 = grid.flat(&grid.point(&m.initial()));
    let initial = row_id
        .get(&(0, 0, 0))
        .map(|id| id * s + r0)
        .unwrap_or(states - 2);
    let horizon = m.plan.iter().map(|e| rows(&prus[e.activity])).sum();
    Ok(FlatMdp {
        mission: m,
        grid,
        prus,
        row_id,
        states,
        actions,
        horizon,
        initial,
    })
}

impl FlatMdp<'_> {
    fn end(&self) -> usize {
        self.states - 2
    }

    fn dead(&self) -> usize {
        self.states - 1
    }

    /// First state of activity `i + 1` at resource vector `r` (the end state after
    /// the last activity).
    fn next_activity(&self, i: usize, r: usize) -> usize {
        if i + 1 == self.mission.plan.len() {
            self.end()
        } else {
            self.row_id[&(i + 1, 0, 0)] * self.grid.len() + r
        }
    }

    /// Call `f(from, targets, reward)` for every state in increasing order with the
    /// transitions of action `a` (targets sorted, duplicates merged).
    fn for_each_row(&self, a: usize, mut f: impl FnMut(usize, &[(u32, f64)], f64)) {
        let s = self.grid.len();
        let mut out: Vec<(u32, f64)> = Vec::new();
        let mut id = 0usize;
        for (i, e) in self.mission.plan.iter().enumerate() {
            let pru = &self.prus[e.activity];
            let levels = pru.level_count();
            for l in 0..rows(pru) {
                for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
                    debug_assert_eq!(self.row_id[&(i, l, q)], id);
                    let base = id * s;
                    id += 1;
                    let module = pru.levels.get(l).and_then(|lv| lv.modules.get(a));
                    for r in 0..s {
                        out.clear();
                        let mut reward = 0.0;
                        if levels == 0 {
                            out.push((self.next_activity(i, r) as u32, 1.0));
                            reward = e.weight * pru.reward[0];
                        } else {
                            match module.map(|m| &m.branches[q]) {
                                Some(b) if b.admits(&self.grid.unflat(r)) => {
                                    let last = l + 1 == levels;
                                    for o in &b.outcomes {
                                        let r2 = r - self.grid.flat(&o.cost);
                                        let to = if last {
                                            reward += o.p * e.weight * pru.reward[o.q_out];
                                            self.next_activity(i, r2)
                                        } else {
                                            self.row_id[&(i, l + 1, o.q_out)] * s + r2
                                        };
                                        out.push((to as u32, o.p));
                                    }
                                }
                                _ => {
                                    out.push((self.dead() as u32, 1.0));
                                    reward = FORBIDDEN;
                                }
                            }
                        }
                        out.sort_by_key(|t| t.0);
                        out.dedup_by(|b, a| {
                            let same = a.0 == b.0;
                            if same {
                                a.1 += b.1;
                            }
                            same
                        });
                        f(base + r, &out, reward);
                    }
                }
            }
        }
        f(self.end(), &[(self.end() as u32, 1.0)], 0.0);
        f(self.dead(), &[(self.dead() as u32, 1.0)], 0.0);
    }
}

/// Write the MDP (format in the module doc); returns the total number of transitions.
/// One action's CSR arrays are in memory at a time.
pub fn write(mdp: &FlatMdp<'_>, out: &mut impl Write) -> Result<u64, ExportError> {
    out.write_all(b"RVRMDP2\0")?;
    for v in [mdp.states, mdp.actions, mdp.horizon, mdp.initial] {
        out.write_all(&(v as u64).to_le_bytes())?;
    }
    let mut rewards = vec![0.0f64; mdp.states * mdp.actions];
    let mut total = 0u64;
    for a in 0..mdp.actions {
        let mut indptr: Vec<i64> = Vec::with_capacity(mdp.states + 1);
        let mut indices: Vec<i32> = Vec::new();
        let mut data: Vec<f64> = Vec::new();
        indptr.push(0);
        mdp.for_each_row(a, |from, targets, reward| {
            debug_assert_eq!(from + 1, indptr.len());
            for &(t, p) in targets {
                indices.push(t as i32);
                data.push(p);
            }
            indptr.push(indices.len() as i64);
            rewards[from * mdp.actions + a] = reward;
        });
        out.write_all(&(indices.len() as u64).to_le_bytes())?;
        write_slice(out, &indptr, |v| v.to_le_bytes())?;
        write_slice(out, &indices, |v| v.to_le_bytes())?;
        write_slice(out, &data, |v| v.to_le_bytes())?;
        total += indices.len() as u64;
    }
    write_slice(out, &rewards, |v| v.to_le_bytes())?;
    out.flush()?;
    Ok(total)
}

fn write_slice<T: Copy, const N: usize>(
    out: &mut impl Write,
    v: &[T],
    bytes: impl Fn(T) -> [u8; N],
) -> io::Result<()> {
    let mut buf = Vec::with_capacity(N * 8192);
    for chunk in v.chunks(8192) {
        buf.clear();
        for &x in chunk {
            buf.extend_from_slice(&bytes(x));
        }
        out.write_all(&buf)?;
    }
    Ok(())
}
