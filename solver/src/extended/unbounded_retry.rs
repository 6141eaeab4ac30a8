//! One level with `retries = "unbounded"`: the infinite-horizon problem
//! `V(q, r) = max_j Σ p · (V(q, r') if j fails (quality 0) else V_{l+1}(q', r'))`,
//! solved as a fixed point, for the optimum (`choose = None`) or for a given
//! controller (policy evaluation, same equations without the max).
//!
//! Method. A failure keeps the input quality `q`, so each `q` is its own problem over
//! the grid. Grid points are swept in increasing flat index (Gauss-Seidel), starting
//! from the value without any retry (a lower bound, the `retries = 0` solution). A
//! failure that costs nothing on the grid comes back to the same point: that self-loop
//! is solved in closed form (`V = A / (1 - s)` for a module that returns with
//! probability `s`, which for a max over modules is `max_j A_j / (1 - s_j)`). When no
//! failure row renews anything, every other failure leads to a point with a smaller
//! flat index (resources only go down, lexicographically), so one sweep is exact and a
//! second sweep checks it (change exactly 0). A failure row that renews can lead back
//! up the grid (a cycle); then sweeps repeat until the largest change is at most
//! [`FIXED_POINT_TOLERANCE`] times `max(1, max |V|)` (at most [`MAX_SWEEPS`]). The
//! iterates increase monotonically to the fixed point; the stopping rule bounds the
//! last increment, not the distance to the limit, which for a cycle of return
//! probability `ρ` is at most `increment · ρ / (1 - ρ)`.
//!
//! A module that would return to the very same state with probability above
//! `1 - SELF_LOOP_LIMIT` (all of its applicable rows fail at no grid cost, e.g. an
//! abort with nothing left) can never make progress: it is not admissible there (for
//! a controller that names it, skip runs, as for any inadmissible decision).

use rover_model::Grid;

use super::model::{step, ExtLevel};
use super::ExtError;

/// Relative stopping tolerance of the sweeps (see the module doc).
pub const FIXED_POINT_TOLERANCE: f64 = 1e-12;
/// Most sweeps before [`ExtError::NoConvergence`].
pub const MAX_SWEEPS: usize = 100_000;
/// A self-loop of probability above `1 - SELF_LOOP_LIMIT` makes no progress.
pub const SELF_LOOP_LIMIT: f64 = 1e-9;

/// Values `[q * states + r]` and decisions (same layout) of an unbounded level, and
/// the sweeps used. `next` is `V_{l+1}(0, q, r)`; `choose(q, r)` is the controller's
/// module, or `None` to maximise.
pub(crate) fn solve_level(
    level: &ExtLevel,
    grid: &Grid,
    points: &[Vec<usize>],
    next: &[f64],
    choose: Option<&dyn Fn(usize, usize) -> u8>,
) -> Result<(Vec<f64>, Vec<u8>, usize), ExtError> {
    let states = grid.len();
    let nq = next.len() / states.max(1);
    let mut values = vec![0.0; nq * states];
    let mut decisions = vec![0u8; nq * states];
    let mut sweeps_max = 0;
    for q in 0..nq {
        // Lower bound: no retry at all (a failure goes on to the next level).
        for (r, point) in points.iter().enumerate() {
            let (v, j) = backup(level, grid, point, r, q, next, None, choose);
            values[q * states + r] = v;
            decisions[q * states + r] = j;
        }
        let mut sweeps = 0;
        loop {
            if sweeps >= MAX_SWEEPS {
                return Err(ExtError::NoConvergence(MAX_SWEEPS));
            }
            sweeps += 1;
            let mut change = 0.0f64;
            let mut scale = 1.0f64;
            for (r, point) in points.iter().enumerate() {
                let (v, j) = backup(level, grid, point, r, q, next, Some(&values), choose);
                let old = values[q * states + r];
                change = change.max((v - old).abs());
                scale = scale.max(v.abs());
                values[q * states + r] = v;
                decisions[q * states + r] = j;
            }
            if change <= FIXED_POINT_TOLERANCE * scale {
                break;
            }
        }
        sweeps_max = sweeps_max.max(sweeps);
    }
    Ok((values, decisions, sweeps_max))
}

/// The best (or the chosen) module's value at `(q, point)`; `retry` is the current
/// estimate of this level's values, `None` for the no-retry lower bound.
#[allow(clippy::too_many_arguments)]
fn backup(
    level: &ExtLevel,
    grid: &Grid,
    point: &[usize],
    r: usize,
    q: usize,
    next: &[f64],
    retry: Option<&[f64]>,
    choose: Option<&dyn Fn(usize, usize) -> u8>,
) -> (f64, u8) {
    let value_of = |j: usize| -> Option<f64> {
        if !level.admits(j, q, point) {
            return None;
        }
        let (a, s) = parts(level, grid, point, r, q, j, next, retry);
        (s <= 1.0 - SELF_LOOP_LIMIT).then(|| a / (1.0 - s))
    };
    if let Some(c) = choose {
        let j = c(q, r);
        return match value_of(usize::from(j)) {
            Some(v) => (v, j),
            None => (value_of(0).unwrap_or(0.0), 0),
        };
    }
    let mut best = f64::NEG_INFINITY;
    let mut arg = 0u8;
    for j in 0..level.modules.len() {
        if let Some(v) = value_of(j) {
            if v > best {
                best = v;
                arg = u8::try_from(j).unwrap_or(0);
            }
        }
    }
    (best, arg)
}

/// `(A, s)`: the expected value of module `j` over the outcomes that do not come back
/// to `(q, r)`, and the probability of those that do (a failure at no grid cost).
#[allow(clippy::too_many_arguments)]
fn parts(
    level: &ExtLevel,
    grid: &Grid,
    point: &[usize],
    r: usize,
    q: usize,
    j: usize,
    next: &[f64],
    retry: Option<&[f64]>,
) -> (f64, f64) {
    let states = grid.len();
    let mut a = 0.0;
    let mut s = 0.0;
    for o in &level.modules[j][q].outcomes {
        let st = step(grid, point, o);
        let fails = j != 0 && st.q == 0;
        match retry {
            Some(v) if fails => {
                if st.dest == r {
                    s += o.p;
                } else {
                    a += o.p * v[q * states + st.dest];
                }
            }
            _ => a += o.p * next[st.q * states + st.dest],
        }
    }
    (a, s)
}
