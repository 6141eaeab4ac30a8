//! Task-graph activities (`rover_model::ext::TaskGraph`): the levels form a DAG and
//! the controller picks, in each state, a ready level and its module.
//!
//! State of a graph activity: the set of finished levels (bitmask) and the output
//! qualities still needed, i.e. of the finished levels that some unfinished level names
//! (and of the last level, which gives the activity's quality); the qualities of the
//! other finished levels can no longer matter, so they are set to 0, and several
//! finished levels that feed only one unfinished level keep only their min / max
//! (canonical form, see `GraphStates::canon`); equal states are merged. The states reachable from "nothing finished" are
//! enumerated once per activity type ([`GraphStates`]); every transition finishes one
//! more level, so they are solved backward by decreasing number of finished levels.

use std::collections::HashMap;

use rover_model::ext::{Join, TaskGraph};
use rover_model::Grid;

use super::model::{step, ExtPru};

/// The reachable frontier states of one graph activity type.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphStates {
    pub graph: TaskGraph,
    /// Per state: the finished levels.
    pub done: Vec<u32>,
    /// Per state: the needed output qualities (0 for the others), per level.
    pub quals: Vec<Vec<u8>>,
    /// `succ[s][l * nq + q]`: the state after ready level `l` of state `s` finishes with
    /// output quality `q` (`usize::MAX` when `l` is not ready in `s`).
    pub succ: Vec<Vec<usize>>,
    /// States in solving order (most finished levels first).
    pub order: Vec<usize>,
    index: HashMap<(u32, Vec<u8>), usize>,
    levels: usize,
    nq: usize,
}

impl GraphStates {
    /// Enumerate the states of `graph` with `nq` quality levels.
    pub fn new(graph: &TaskGraph, nq: usize) -> GraphStates {
        let levels = graph.preds.len();
        let mut gs = GraphStates {
            graph: graph.clone(),
            done: Vec::new(),
            quals: Vec::new(),
            succ: Vec::new(),
            order: Vec::new(),
            index: HashMap::new(),
            levels,
            nq,
        };
        gs.intern(0, vec![0; levels]);
        let mut s = 0;
        while s < gs.done.len() {
            let mut row = vec![usize::MAX; levels * nq];
            for l in 0..levels {
                if !gs.ready(s, l) {
                    continue;
                }
                for q in 0..nq {
                    let mut quals = gs.quals[s].clone();
                    quals[l] = u8::try_from(q).unwrap_or(u8::MAX);
                    let done = gs.done[s] | (1 << l);
                    row[l * nq + q] = gs.intern(done, quals);
                }
            }
            gs.succ.push(row);
            s += 1;
        }
        let mut order: Vec<usize> = (0..gs.done.len()).collect();
        order.sort_by_key(|&s| std::cmp::Reverse(gs.done[s].count_ones()));
        gs.order = order;
        gs
    }

    fn intern(&mut self, done: u32, quals: Vec<u8>) -> usize {
        let quals = self.canon(done, &quals);
        if let Some(&s) = self.index.get(&(done, quals.clone())) {
            return s;
        }
        let s = self.done.len();
        self.done.push(done);
        self.quals.push(quals.clone());
        self.index.insert((done, quals), s);
        s
    }

    /// The canonical form of the outputs `quals` when `done` are finished: 0 for the
    /// levels whose quality can no longer matter; and where several finished levels
    /// feed only one unfinished level `l` (and not the activity's quality), only their
    /// minimum (`after`) or maximum (`after_any`) can matter to `l`'s input, so it is
    /// kept on the first of them and the others are set to the neutral value (`Q-1`
    /// for a minimum, 0 for a maximum). This merges states that differ only in which
    /// alternative succeeded (without it `k` alternatives give about `4^k` states).
    fn canon(&self, done: u32, quals: &[u8]) -> Vec<u8> {
        let mut q: Vec<u8> = quals.to_vec();
        for (k, x) in q.iter_mut().enumerate() {
            if done & (1 << k) == 0 || !self.needed(done, k) {
                *x = 0;
            }
        }
        let top = u8::try_from(self.nq.saturating_sub(1)).unwrap_or(u8::MAX);
        for l in 0..self.levels {
            if done & (1 << l) != 0 {
                continue;
            }
            let exclusive: Vec<usize> = self.graph.preds[l]
                .iter()
                .copied()
                .filter(|&k| {
                    done & (1 << k) != 0
                        && k + 1 != self.levels
                        && self
                            .graph
                            .preds
                            .iter()
                            .enumerate()
                            .all(|(m, p)| m == l || done & (1 << m) != 0 || !p.contains(&k))
                })
                .collect();
            if exclusive.len() < 2 {
                continue;
            }
            let vals = exclusive.iter().map(|&k| q[k]);
            let (keep, neutral) = match self.graph.join[l] {
                Join::All => (vals.min().unwrap_or(0), top),
                Join::Any => (vals.max().unwrap_or(0), 0),
            };
            for (n, &k) in exclusive.iter().enumerate() {
                q[k] = if n == 0 { keep } else { neutral };
            }
        }
        q
    }

    /// Is finished level `k`'s quality still needed when `done` are finished?
    fn needed(&self, done: u32, k: usize) -> bool {
        k + 1 == self.levels
            || self
                .graph
                .preds
                .iter()
                .enumerate()
                .any(|(l, p)| done & (1 << l) == 0 && p.contains(&k))
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.done.len()
    }

    pub fn is_empty(&self) -> bool {
        self.done.is_empty()
    }

    /// Is every level finished in state `s`?
    pub fn finished(&self, s: usize) -> bool {
        self.done[s].count_ones() as usize == self.levels
    }

    /// Is level `l` ready (unfinished, every named level finished) in state `s`?
    pub fn ready(&self, s: usize, l: usize) -> bool {
        let done = self.done[s];
        let pred = self.graph.pred_mask(l);
        done & (1 << l) == 0 && done & pred == pred
    }

    /// Input quality of ready level `l` in state `s`: min (`after`) or max
    /// (`after_any`) of the named levels' outputs; 0 for a root.
    pub fn input(&self, s: usize, l: usize) -> usize {
        let preds = &self.graph.preds[l];
        let qs = preds.iter().map(|&k| usize::from(self.quals[s][k]));
        let q = match self.graph.join[l] {
            Join::All => qs.min(),
            Join::Any => qs.max(),
        };
        q.unwrap_or(0)
    }

    /// The state of finished levels `done` with outputs `quals` (per level, any value
    /// for the unfinished ones), if reachable.
    pub fn find(&self, done: u32, quals: &[u8]) -> Option<usize> {
        let mut key: Vec<u8> = quals.to_vec();
        key.resize(self.levels, 0);
        let key = self.canon(done, &key);
        self.index.get(&(done, key)).copied()
    }

    /// The final quality of a finished state.
    pub fn final_quality(&self, s: usize) -> usize {
        usize::from(self.quals[s][self.levels - 1])
    }

    fn nq(&self) -> usize {
        self.nq
    }
}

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
        let ready: Vec<usize> = (0..gs.levels).filter(|&l| gs.ready(s, l)).collect();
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
