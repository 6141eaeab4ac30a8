//! Task-graph activities (`rover_model::mission::TaskGraph`): the levels form a DAG and
//! the controller picks, in each state, a ready level and its module.
//!
//! State of a graph activity: the frontier state ([`GraphStates`], in
//! `rover_model::mission::task_graph` so the process set numbers the states the same way):
//! the set of finished levels and the output qualities still needed, in canonical
//! form. The states reachable from "nothing finished" are enumerated once per activity
//! type; every transition finishes one more level, so they are solved backward by
//! decreasing number of finished levels.

pub use rover_model::mission::task_graph::GraphStates;
use rover_model::Grid;

use super::model::{step, ExtPru};

/// The policy of one graph activity at one plan position: (level, module) per
/// (state, flat r); a finished state holds (0, 0).
#[derive(Debug, Clone, PartialEq)]
pub struct GraphPolicy {
    pub grid_len: usize,
    pub level: Vec<u8>,
    pub module: Vec<u8>,
}

impl GraphPolicy {
    /// The decision in state `s` at flat `r`: (level to run, module).
    pub fn decide(&self, s: usize, r: usize) -> (u8, u8) {
        let k = s * self.grid_len + r;
        (self.level[k], self.module[k])
    }

    pub fn bytes(&self) -> usize {
        self.level.len() + self.module.len()
    }
}

/// Value of a graph activity from every state; `terminal[q * states + r]` is the value
/// after finishing with quality `q`. With `choose = None` maximise and return the
/// policy; otherwise follow `choose(s, r) = (level, module)` (a decision naming a level
/// that is not ready runs skip on the first ready level; an inadmissible module runs
/// skip). Returns `values[s][r]`.
pub fn solve_graph(
    gs: &GraphStates,
    pru: &ExtPru,
    grid: &Grid,
    points: &[Vec<usize>],
    terminal: &[f64],
    choose: Option<&dyn Fn(usize, usize) -> (u8, u8)>,
) -> (Vec<Vec<f64>>, GraphPolicy) {
    let states = grid.len();
    let nq = gs.nq();
    let levels = gs.levels();
    let mut values = vec![Vec::new(); gs.len()];
    let mut policy = GraphPolicy {
        grid_len: states,
        level: vec![0; gs.len() * states],
        module: vec![0; gs.len() * states],
    };
    for &s in &gs.order {
        if gs.finished(s) {
            let q = gs.final_quality(s);
            values[s] = terminal[q * states..(q + 1) * states].to_vec();
            continue;
        }
        let ready: Vec<usize> = (0..levels).filter(|&l| gs.ready(s, l)).collect();
        let mut v = vec![f64::NEG_INFINITY; states];
        for (r, point) in points.iter().enumerate() {
            let value_of = |l: usize, j: usize| -> Option<f64> {
                let level = &pru.levels[l];
                let q = gs.input(s, l);
                if !level.admits(j, q, point) {
                    return None;
                }
                let succ = &gs.succ[s];
                Some(
                    level.modules[j][q]
                        .outcomes
                        .iter()
                        .map(|o| {
                            let st = step(grid, point, o);
                            o.p * values[succ[l * nq + st.q]][st.dest]
                        })
                        .sum(),
                )
            };
            let (best, bl, bj) = match choose {
                Some(c) => {
                    let (l, j) = c(s, r);
                    let (l, j) = (usize::from(l), usize::from(j));
                    if ready.contains(&l) {
                        match value_of(l, j) {
                            Some(x) => (x, l, j),
                            None => (value_of(l, 0).unwrap_or(0.0), l, 0),
                        }
                    } else {
                        (value_of(ready[0], 0).unwrap_or(0.0), ready[0], 0)
                    }
                }
                None => {
                    let mut best = (f64::NEG_INFINITY, ready[0], 0);
                    for &l in &ready {
                        for j in 0..pru.levels[l].modules.len() {
                            if let Some(x) = value_of(l, j) {
                                if x > best.0 {
                                    best = (x, l, j);
                                }
                            }
                        }
                    }
                    best
                }
            };
            v[r] = best;
            policy.level[s * states + r] = u8::try_from(bl).unwrap_or(0);
            policy.module[s * states + r] = u8::try_from(bj).unwrap_or(0);
        }
        values[s] = v;
    }
    (values, policy)
}
