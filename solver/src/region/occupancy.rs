//! Forward pass: where a policy takes a distribution of start resources. The region
//! compiler weighs each training situation's losses by how likely each start state
//! is, so region boundaries are placed where they cost the least expected value.

use rover_model::Grid;

use crate::pru::Pru;
use crate::solve::PolicyTable;

/// Distribution of the resources left after one run of `pru` under `policy`, from the
/// start distribution `start[r]` (mass at level 0, quality 0). Inadmissible or unknown
/// decisions run skip, as in exact evaluation.
pub fn forward(pru: &Pru, grid: &Grid, policy: &PolicyTable, start: &[f64]) -> Vec<f64> {
    let states = grid.len();
    let nq = pru.qualities;
    let mut cur = vec![0.0; nq * states];
    cur[..states].copy_from_slice(start);
    let mut next = vec![0.0; nq * states];
    for l in 0..pru.level_count() {
        next.fill(0.0);
        for q in 0..nq {
            let row = &cur[q * states..(q + 1) * states];
            if !row.iter().any(|&m| m > 0.0) {
                continue;
            }
            for (r, &mass) in row.iter().enumerate() {
                if mass <= 0.0 {
                    continue;
                }
                let j = policy.decide(l, q, r) as usize;
                let branch = pru.levels[l].modules.get(j).map(|m| &m.branches[q]);
                let point = grid.unflat(r);
                match branch {
                    Some(b) if j != 0 && b.admits(&point) => {
                        for o in &b.outcomes {
                            next[o.q_out * states + r - o.offset] += mass * o.p;
                        }
                    }
                    _ => next[r] += mass,
                }
            }
        }
        std::mem::swap(&mut cur, &mut next);
    }
    let mut end = vec![0.0; states];
    for q in 0..nq {
        for (e, m) in end.iter_mut().zip(&cur[q * states..(q + 1) * states]) {
            *e += m;
        }
    }
    end
}
