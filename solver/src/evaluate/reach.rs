//! The start states a controller can actually meet: from the initial resources,
//! forward through each activity under the policy the controller picks at each start.
//! `V(1, r0)` depends only on the values at these states, so the exact evaluation of
//! the plan's value ([`super::evaluate_plan`]) evaluates only the policies picked at
//! them — a region controller picks many regions over the whole grid but few where the
//! rover can be.
//!
//! The walk follows exactly what evaluation reads: every outcome row of an admitted
//! module (including `p == 0` rows, whose states evaluation multiplies by zero), and
//! skip (to quality 0) wherever the decision is skip, unknown or inadmissible.

use rover_model::{Grid, Mission};

use super::Controller;
use crate::pru::Pru;
use crate::solve::PolicyTable;

/// `reach[i][r]`: can plan position `i` start with flat resources `r`?
/// `reach.len() == plan.len() + 1` (the last entry: where the plan can end).
pub fn reachable_starts(
    mission: &Mission,
    grid: &Grid,
    prus: &[Pru],
    c: &dyn Controller,
) -> Vec<Vec<bool>> {
    let states = grid.len();
    let mut starts = vec![false; states];
    starts[grid.flat(&grid.point(&mission.initial()))] = true;
    let mut reach = Vec::with_capacity(mission.plan.len() + 1);
    for (i, e) in mission.plan.iter().enumerate() {
        let mut ends = vec![false; states];
        let mut by_key: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
        for (r, _) in starts.iter().enumerate().filter(|(_, &s)| s) {
            by_key.entry(c.policy_key(i, r)).or_default().push(r);
        }
        for (key, from) in by_key {
            walk(&prus[e.activity], grid, c.policy(i, key), &from, &mut ends);
        }
        reach.push(std::mem::replace(&mut starts, ends));
    }
    reach.push(starts);
    reach
}

/// Mark in `ends` every flat resource vector one run of `pru` under `policy` can end
/// in from the start states `from` (level 0, quality 0).
fn walk(pru: &Pru, grid: &Grid, policy: &PolicyTable, from: &[usize], ends: &mut [bool]) {
    let states = grid.len();
    let nq = pru.qualities;
    // Sparse frontier of `q * states + r` with a membership map, level by level.
    let mut seen = vec![false; nq * states];
    let mut frontier: Vec<usize> = from.to_vec();
    let mut next: Vec<usize> = Vec::new();
    for l in 0..pru.level_count() {
        for &s in &frontier {
            let (q, r) = (s / states, s % states);
            let j = policy.decide(l, q, r) as usize;
            let mut mark = |t: usize| {
                if !seen[t] {
                    seen[t] = true;
                    next.push(t);
                }
            };
            match pru.levels[l].modules.get(j).map(|m| &m.branches[q]) {
                Some(b) if j != 0 && b.admits(&grid.unflat(r)) => {
                    for o in &b.outcomes {
                        mark(o.q_out * states + r - o.offset);
                    }
                }
                _ => mark(r),
            }
        }
        for &t in &next {
            seen[t] = false;
        }
        std::mem::swap(&mut frontier, &mut next);
        next.clear();
    }
    for s in frontier {
        ends[s % states] = true;
    }
}
