//! The value of one PRU under a fixed policy table.

use std::cell::Cell;

use rayon::prelude::*;
use rover_model::Grid;

use crate::pru::Pru;
use crate::solve::{accumulate_outcomes, for_each_line, taps, PolicyTable};

thread_local! {
    /// Two `Q x states` buffers kept between calls: building the comparison table
    /// evaluates thousands of policies of the same shape, and fresh buffers of that
    /// size cost more in page faults than the evaluation itself.
    static SCRATCH: Cell<(Vec<f64>, Vec<f64>)> = const { Cell::new((Vec::new(), Vec::new())) };
}

/// `V_0(0, r)` for every flat `r` under `policy`, with terminal `W[q * states + r]`.
/// Decisions that are inadmissible or out of range run skip (see the module docs).
pub fn evaluate_pru(pru: &Pru, grid: &Grid, policy: &PolicyTable, terminal: &[f64]) -> Vec<f64> {
    let states = grid.len();
    let nq = pru.qualities;
    assert_eq!(terminal.len(), nq * states, "terminal must be Q x states");
    let levels = pru.level_count();
    assert!(
        policy.levels >= levels && policy.qualities == nq && policy.states == states,
        "policy shape does not match the PRU"
    );
    if levels == 0 {
        return terminal[..states].to_vec();
    }
    // Taken out of the thread-local (not borrowed): a rayon worker waiting inside
    // `par_chunks_mut` below may run another evaluation on this thread, which then
    // simply finds no buffers and allocates its own.
    let (mut cur, mut next) = SCRATCH.with(|s| s.take());
    cur.resize(nq * states, 0.0);
    next.resize(nq * states, 0.0);
    for l in (0..levels).rev() {
        let reach = &pru.reachable[l];
        // The last level reads the terminal in place rather than a copy of it.
        let next_ref: &[f64] = if l + 1 == levels { terminal } else { &next };
        cur.par_chunks_mut(states).enumerate().for_each(|(q, row)| {
            if !reach[q] {
                row.fill(0.0);
                return;
            }
            policy_row(pru, grid, l, q, policy.row(l, q), next_ref, row);
        });
        std::mem::swap(&mut next, &mut cur);
    }
    let out = next[..states].to_vec();
    SCRATCH.with(|s| s.set((cur, next)));
    out
}

/// One row `(l, q)`: along each innermost line, runs of equal decisions are evaluated
/// with the same slice kernel as the solver.
fn policy_row(
    pru: &Pru,
    grid: &Grid,
    l: usize,
    q: usize,
    pol: &[u8],
    next: &[f64],
    row: &mut [f64],
) {
    let modules = &pru.levels[l].modules;
    let all_taps: Vec<_> = modules.iter().map(|m| taps(&m.branches[q], grid)).collect();
    let line = grid.dims.last().copied().unwrap_or(1);
    let inner = grid.dims.len() - 1;
    for_each_line(grid, |point, start| {
        let mut a = 0;
        while a < line {
            let j = pol[start + a];
            let mut b = a + 1;
            while b < line && pol[start + b] == j {
                b += 1;
            }
            // The admissible part of the run [a, b) for module j (skip if none).
            let (lo, taps) = match modules.get(j as usize) {
                Some(m) if j != 0 => {
                    let w = &m.branches[q].worst;
                    let outer_ok = (0..inner).all(|k| w[k] <= point[k]);
                    if outer_ok {
                        (w[inner].clamp(a, b), Some(&all_taps[j as usize]))
                    } else {
                        (b, None)
                    }
                }
                _ => (b, None),
            };
            // skip part: V_{l+1}(0, r)
            row[start + a..start + lo].copy_from_slice(&next[start + a..start + lo]);
            if let Some(taps) = taps {
                if lo < b {
                    accumulate_outcomes(next, taps, start + lo, &mut row[start + lo..start + b]);
                }
            }
            a = b;
        }
    });
}
