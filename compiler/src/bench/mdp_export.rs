//! A mission flattened to an explicit finite-horizon MDP, for third-party solvers
//! (bench/mdptoolbox_compare.py feeds it to `mdptoolbox-hiive`'s FiniteHorizon).
//!
//! States: every reachable `[i, l, q, r]` (levels `0..=L_i`, grid vectors `r`), then an
//! absorbing end state and an absorbing dead state. Actions: `0..A` with `A` the
//! largest module count of any level (skip = 0).
//! - `[i, l < L, q, r]`, action `j`: admissible module -> its outcomes to
//!   `[i, l+1, q', r - cost]`, reward 0; inadmissible or missing module -> dead state
//!   with reward [`FORBIDDEN`] (never optimal: skip is always admissible).
//! - `[i, L, q, r]`, any action: to `[i+1, 0, 0, r]` (the end state after the last
//!   activity) with reward `weight_i * U_i(q)`.
//! - end and dead: self loop, reward 0.
//!
//! Every path reaches the end state after exactly `N = sum_i (L_i + 1)` steps, so the
//! horizon-`N` value of the initial state is `V*(0, r0)`.
//!
//! File format (little endian): magic `b"RVRMDP1\0"`, then u64 `states`, `actions`,
//! `horizon`, `initial_state`, `nnz`; then `nnz` records `{u32 action, u32 from,
//! u32 to, f64 p}`; then `states * actions` f64 rewards `R[s * actions + a]`.

use std::collections::HashMap;
use std::io::Write;

use rover_model::{Grid, Mission};

use crate::pru::discretise;

/// Reward of a forbidden action (inadmissible module).
pub const FORBIDDEN: f64 = -1e9;

pub struct FlatMdp {
    pub states: usize,
    pub actions: usize,
    pub horizon: usize,
    pub initial: usize,
    pub transitions: Vec<(u32, u32, u32, f64)>,
    pub rewards: Vec<f64>,
}

pub fn flatten(m: &Mission, grid: &Grid) -> FlatMdp {
    let prus = discretise(m, grid);
    let s = grid.len();
    let n = m.plan.len();
    let actions = prus
        .iter()
        .flat_map(|p| p.levels.iter().map(|l| l.modules.len()))
        .max()
        .unwrap_or(1);
    // ids of reachable [i, l, q] rows; r appended as id * s + r
    let mut row_id: HashMap<(usize, usize, usize), usize> = HashMap::new();
    for (i, e) in m.plan.iter().enumerate() {
        let pru = &prus[e.activity];
        for l in 0..=pru.level_count() {
            for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
                let id = row_id.len();
                row_id.insert((i, l, q), id);
            }
        }
    }
    let end = row_id.len() * s;
    let dead = end + 1;
    let states = end + 2;
    let mut transitions = Vec::new();
    let mut rewards = vec![0.0; states * actions];
    for (i, e) in m.plan.iter().enumerate() {
        let pru = &prus[e.activity];
        let levels = pru.level_count();
        for l in 0..=levels {
            for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
                let base = row_id[&(i, l, q)] * s;
                for r in 0..s {
                    let from = base + r;
                    if l == levels {
                        let to = if i + 1 == n {
                            end
                        } else {
                            row_id[&(i + 1, 0, 0)] * s + r
                        };
                        for a in 0..actions {
                            transitions.push((a as u32, from as u32, to as u32, 1.0));
                            rewards[from * actions + a] = e.weight * pru.reward[q];
                        }
                        continue;
                    }
                    let point = grid.unflat(r);
                    for a in 0..actions {
                        let module = pru.levels[l].modules.get(a).map(|m| &m.branches[q]);
                        match module {
                            Some(b) if b.admits(&point) => {
                                for o in &b.outcomes {
                                    let to =
                                        row_id[&(i, l + 1, o.q_out)] * s + r - grid.flat(&o.cost);
                                    transitions.push((a as u32, from as u32, to as u32, o.p));
                                }
                            }
                            _ => {
                                transitions.push((a as u32, from as u32, dead as u32, 1.0));
                                rewards[from * actions + a] = FORBIDDEN;
                            }
                        }
                    }
                }
            }
        }
    }
    for a in 0..actions {
        transitions.push((a as u32, end as u32, end as u32, 1.0));
        transitions.push((a as u32, dead as u32, dead as u32, 1.0));
    }
    let r0 = grid.flat(&grid.point(&m.initial()));
    FlatMdp {
        states,
        actions,
        horizon: m
            .plan
            .iter()
            .map(|e| prus[e.activity].level_count() + 1)
            .sum::<usize>(),
        initial: row_id.get(&(0, 0, 0)).map(|id| id * s + r0).unwrap_or(end),
        transitions,
        rewards,
    }
}

pub fn write(mdp: &FlatMdp, out: &mut impl Write) -> std::io::Result<()> {
    out.write_all(b"RVRMDP1\0")?;
    for v in [
        mdp.states,
        mdp.actions,
        mdp.horizon,
        mdp.initial,
        mdp.transitions.len(),
    ] {
        out.write_all(&(v as u64).to_le_bytes())?;
    }
    for &(a, f, t, p) in &mdp.transitions {
        out.write_all(&a.to_le_bytes())?;
        out.write_all(&f.to_le_bytes())?;
        out.write_all(&t.to_le_bytes())?;
        out.write_all(&p.to_le_bytes())?;
    }
    for r in &mdp.rewards {
        out.write_all(&r.to_le_bytes())?;
    }
    Ok(())
}
