//! The frontier states of a task-graph activity ([`TaskGraph`]), shared by the solver
//! (`rover_solver::extended::task_graph`), the wire mission (`crate::wire`: one wire row per
//! state) and the executive (which steps through them), so all three number the states
//! the same way.
//!
//! A state is the set of finished levels (bitmask) and the output qualities still
//! needed, i.e. of the finished levels that some unfinished level names (and of the
//! last level, which gives the activity's quality); the qualities of the other finished
//! levels can no longer matter, so they are set to 0, and several finished levels that
//! feed only one unfinished level keep only their min / max (canonical form, see
//! `GraphStates::canon`); equal states are merged. The states reachable from "nothing
//! finished" are enumerated once per activity type, breadth first from state 0 (a pure
//! function of the graph and the quality count); every transition finishes one more
//! level.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

/// Levels of one task-graph activity (the state holds a bitmask of finished levels).
pub const MAX_GRAPH_LEVELS: usize = 16;

/// How a task-graph level combines the output qualities of the levels it names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Join {
    /// `after`: every named level is needed; input quality = the minimum.
    #[default]
    All,
    /// `after_any`: alternatives; input quality = the maximum.
    Any,
}

/// The DAG of one activity type (levels indexed as in [`super::Mission`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskGraph {
    /// Per level, the earlier levels it names (sorted, no duplicates; empty = root).
    pub preds: Vec<Vec<usize>>,
    /// Per level, how the named levels' qualities combine.
    pub join: Vec<Join>,
}

impl TaskGraph {
    /// Bitmask of the predecessors of level `l`.
    pub fn pred_mask(&self, l: usize) -> u32 {
        self.preds
            .get(l)
            .map_or(0, |p| p.iter().fold(0, |m, &k| m | (1u32 << k)))
    }

    /// Is the graph well formed for `levels` levels (earlier predecessors, last level
    /// the only sink, at most [`MAX_GRAPH_LEVELS`])?
    pub fn is_valid(&self, levels: usize) -> bool {
        let n = self.preds.len();
        let mut used = vec![false; n];
        for (l, p) in self.preds.iter().enumerate() {
            for &k in p {
                if k >= l {
                    return false;
                }
                used[k] = true;
            }
        }
        n == levels
            && self.join.len() == n
            && (1..=MAX_GRAPH_LEVELS).contains(&n)
            && used.iter().take(n - 1).all(|&u| u)
    }
}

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

    /// Quality levels.
    pub fn nq(&self) -> usize {
        self.nq
    }

    /// Levels of the activity.
    pub fn levels(&self) -> usize {
        self.levels
    }
}

/// How one decision of a graph activity, (ready level `l`, module `j` of it; `j = 0`
/// skips `l`), travels as the one module byte of the wire protocol: **choice**
/// `c = 1 + offset[l] + j`, where `offset[l]` counts the modules (skip included) of
/// the levels before `l`. Choice 0 means "no decision" (a finished state). The wire
/// row of a frontier state lists the choices as modules (see `crate::wire`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Choices {
    /// Per level, the choices of the levels before it.
    pub offsets: Vec<usize>,
    /// Per level, its module count including skip.
    pub counts: Vec<usize>,
}

impl Choices {
    /// The choices of an activity whose levels have `counts` modules (skip included).
    pub fn new(counts: Vec<usize>) -> Choices {
        let offsets = counts
            .iter()
            .scan(0, |acc, &n| {
                let o = *acc;
                *acc += n;
                Some(o)
            })
            .collect();
        Choices { offsets, counts }
    }

    /// Number of choices, "no decision" (0) included.
    pub fn len(&self) -> usize {
        1 + self.counts.iter().sum::<usize>()
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    /// The choice of (level `l`, module `j`); `None` out of range.
    pub fn encode(&self, l: usize, j: usize) -> Option<usize> {
        (j < *self.counts.get(l)?).then(|| 1 + self.offsets[l] + j)
    }

    /// (level, module) of choice `c`; `None` for 0 or out of range.
    pub fn decode(&self, c: usize) -> Option<(usize, usize)> {
        let k = c.checked_sub(1)?;
        self.offsets
            .iter()
            .zip(&self.counts)
            .enumerate()
            .find(|(_, (&o, &n))| k >= o && k < o + n)
            .map(|(l, (&o, _))| (l, k - o))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ext-graph "sample" shape: scoop, drill, analyse after_any both.
    fn sample() -> TaskGraph {
        TaskGraph {
            preds: vec![vec![], vec![], vec![0, 1]],
            join: vec![Join::All, Join::All, Join::Any],
        }
    }

    #[test]
    fn states_are_numbered_from_the_start() {
        let gs = GraphStates::new(&sample(), 3);
        assert_eq!(gs.done[0], 0);
        assert!(gs.ready(0, 0) && gs.ready(0, 1) && !gs.ready(0, 2));
        // Scoop then drill finished with qualities 2 and 0: analyse sees max = 2.
        let s1 = gs.succ[0][2];
        let s2 = gs.succ[s1][3];
        assert_eq!(gs.input(s2, 2), 2);
        assert!(gs.ready(s2, 2));
        let end = gs.succ[s2][2 * 3 + 1];
        assert!(gs.finished(end));
        assert_eq!(gs.final_quality(end), 1);
        // Deterministic: the same graph numbers its states the same way.
        assert_eq!(GraphStates::new(&sample(), 3), gs);
    }

    #[test]
    fn choices_round_trip() {
        let c = Choices::new(vec![2, 3, 1]);
        assert_eq!(c.len(), 7);
        let mut seen = vec![false; c.len()];
        for (l, &n) in c.counts.iter().enumerate() {
            for j in 0..n {
                let k = c.encode(l, j).unwrap();
                assert!(!seen[k]);
                seen[k] = true;
                assert_eq!(c.decode(k), Some((l, j)));
            }
        }
        assert_eq!(c.decode(0), None);
        assert_eq!(c.decode(7), None);
        assert_eq!(c.encode(1, 3), None);
        assert_eq!(c.encode(3, 0), None);
    }
}
