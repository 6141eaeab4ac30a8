//! The look-ahead region choice ([`RegionStore::region_for`] near the end of a plan),
//! walked once for all candidate regions at a time, level by level.
//!
//! The plain form ([`RegionStore::region_for_plain`]) walks the outcome tree
//! of every candidate region's policy on its own: from one state, 16 regions' trees
//! of a 3-level activity are some 100 nodes, and the states two activities ahead are
//! a few dozen, so one choice visits thousands of tree nodes, most of them the same
//! `(level, quality, resources)` reached under regions that decide alike. Here the
//! candidates of one activity walk its tree together: at each node the group still
//! together reads its decisions (one byte per region) and splits by module, so a node
//! is visited once per distinct decision, not once per region, and an end state's
//! value is read once for the whole group.
//!
//! The walk is laid out breadth first, then summed back. Each stage (the activity
//! about to run, then each activity ahead) is expanded one tree level at a time from
//! all of its start states at once, so the decision bytes of a level, which sit in
//! tables far larger than the caches, are independent loads the processor overlaps; a
//! depth-first walk waited for each node's bytes before it knew where to go next.
//! The distinct end states of one stage are the start states of the next, and those
//! of the last are where the estimate is read, all together
//! ([`Prepared::values_into`]). The values are then summed from the last stage back
//! to the first.
//!
//! Each region's value is still `sum_o p_o * child_o` over the outcomes in their
//! order from +0, from the same end-state values, so every value (and hence every
//! choice) is the plain walk's bit for bit (test
//! `grouped_lookahead_choice_is_the_plain_walk` in `tests/regions_store.rs`).

use rover_model::PlanEntry;

use super::choice::Memo;
use super::{unflat_small, RegionStore};
use crate::estimator::Prepared;
use crate::pru::{Branch, Pru};

/// One activity of the look-ahead: its type, weight and candidate regions' tables.
pub(crate) struct Stage<'s> {
    pru: &'s Pru,
    weight: f64,
    /// Plain decision bytes of each candidate region (candidate order).
    tables: Vec<&'s [u8]>,
    /// Regions of the candidates (candidate order, lowest first).
    regions: &'s [u32],
    qualities: usize,
    states: usize,
}

/// One node of a stage's walk: `(level, quality, resources)` and the candidates that
/// decided alike on every step to it.
#[derive(Clone, Copy, Default)]
struct Node {
    q: usize,
    r: usize,
    pt: [usize; 4],
    /// Its members are `members[mem..mem + len]` (shared by the outcomes of one
    /// group); their decisions, grouping and values are at `at..at + len` of
    /// `decisions`, `perm` and `values`.
    mem: u32,
    at: u32,
    len: u32,
    /// Its groups, `groups[first..first + count]` of its level (the root of an
    /// activity without levels: the index of its end state in the next stage).
    first: u32,
    count: u32,
}

/// Members of a node that decide alike, and where their values come from.
#[derive(Clone, Copy)]
struct Group {
    /// Their positions in the node, `perm[at..at + len]` (a part of the node's range).
    at: u32,
    len: u32,
    /// The module they run.
    module: u32,
    /// Their children, `child..child + outcomes` in outcome order: nodes of the next
    /// level, or at the last level entries of the stage's `leaves`. `outcomes == 0`:
    /// skip (or a module that does not fit), one child at quality 0 on the same
    /// resources whose values pass through unchanged.
    child: u32,
    outcomes: u32,
}

/// The distinct states of one stage in the order first met (a stage's roots, or the
/// states the estimate is read at), each flat `r` keyed to its index.
#[derive(Default)]
struct States {
    index: Memo<u32>,
    /// Flat index and grid coordinates of each state, in the order first met.
    flat: Vec<usize>,
    points: Vec<[usize; 4]>,
}

impl States {
    fn begin(&mut self) {
        self.index.begin();
        self.flat.clear();
        self.points.clear();
    }

    /// The index of state `r`, added at the end if new.
    fn insert(&mut self, r: usize, pt: [usize; 4]) -> u32 {
        let next = self.flat.len() as u32;
        let ix = self.index.get_or_insert_with(r, || next);
        if ix == next {
            self.flat.push(r);
            self.points.push(pt);
        }
        ix
    }
}

/// The nodes and groups of one stage's walk, level by level.
#[derive(Default)]
struct StageWalk {
    /// `levels[l]`: the nodes at level `l` (0: one root per state of the stage).
    levels: Vec<Vec<Node>>,
    /// `groups[l]`: the groups of the nodes at level `l`.
    groups: Vec<Vec<Group>>,
    /// The last level's outcomes: (quality, index of the end state in the next stage).
    leaves: Vec<(usize, u32)>,
}

/// Per-thread working memory of the look-ahead choice, reused from choice to choice.
#[derive(Default)]
struct LookaheadBuffers {
    stages: Vec<StageWalk>,
    /// `states[s]`: the distinct start states of stage `s`; the last: where the
    /// estimate is read.
    states: Vec<States>,
    /// Every node's members (candidate indices; the outcomes of one group share one
    /// list), and each node's values at its own slots.
    members: Vec<u8>,
    values: Vec<f64>,
    /// Beside each node's members: their positions grouped by decision.
    perm: Vec<u8>,
    /// Value of each start state of the stage after the one being summed (its best
    /// candidate's, or the estimate after the last stage), by state index.
    after: Vec<f64>,
    /// Beside each node's members: their decisions at the node.
    decisions: Vec<u8>,
    /// One value per candidate (a root's values by candidate, to fold in their order).
    by_candidate: Vec<f64>,
}

thread_local! {
    static GROUP_BUFFERS: std::cell::RefCell<LookaheadBuffers> =
        std::cell::RefCell::new(LookaheadBuffers::default());
}

/// Most candidates of one activity the group walk takes (region indices fit a byte;
/// `rover` caps N at 256).
const MAX_CANDIDATES: usize = 256;

impl<'s> Stage<'s> {
    pub(crate) fn new(store: &'s RegionStore, e: &PlanEntry) -> Option<Stage<'s>> {
        let regions = store.distinct_regions(e.activity);
        if regions.is_empty() || regions.len() > MAX_CANDIDATES {
            return None;
        }
        let first = store.tables.first()?.get(e.activity)?;
        let (qualities, states) = (first.qualities, first.states);
        let mut tables = Vec::with_capacity(regions.len());
        for &k in regions {
            let t = store.tables.get(k as usize)?.get(e.activity)?;
            if t.qualities != qualities || t.states != states {
                return None;
            }
            tables.push(t.table.as_slice());
        }
        Some(Stage {
            pru: store.prus.get(e.activity)?,
            weight: e.weight,
            tables,
            regions,
            qualities,
            states,
        })
    }

    fn candidates(&self) -> usize {
        self.tables.len()
    }

    /// Lay out the walk of every candidate from every state of `from`, one level at a
    /// time: all of a level's decision bytes are read in one pass, independent loads
    /// the processor overlaps, where a depth-first walk waited for each in turn. The
    /// last level's outcomes are not nodes: their value, `w U(q) + after(r)`, is the
    /// same for every member, so they are kept as (quality, end state) pairs, the end
    /// states going into `to`.
    #[allow(clippy::too_many_arguments)]
    fn expand(
        &self,
        k: usize,
        from: &States,
        to: &mut States,
        w: &mut StageWalk,
        members: &mut Vec<u8>,
        slots: &mut usize,
        perm: &mut Vec<u8>,
        decisions: &mut Vec<u8>,
    ) {
        let pru = self.pru;
        let levels = pru.level_count();
        let c = self.candidates();
        if w.levels.len() < levels.max(1) {
            w.levels.resize_with(levels.max(1), Vec::new);
        }
        if w.groups.len() < levels {
            w.groups.resize_with(levels, Vec::new);
        }
        w.levels.iter_mut().for_each(Vec::clear);
        w.groups.iter_mut().for_each(Vec::clear);
        w.leaves.clear();
        for (&r, &pt) in from.flat.iter().zip(&from.points) {
            let mem = members.len() as u32;
            members.extend((0..c).map(|i| i as u8));
            w.levels[0].push(Node {
                q: 0,
                r,
                pt,
                mem,
                at: *slots as u32,
                len: c as u32,
                ..Node::default()
            });
            *slots += c;
        }
        if levels == 0 {
            // An activity without levels ends where it starts.
            for root in w.levels[0].iter_mut() {
                root.first = to.insert(root.r, root.pt);
            }
            return;
        }
        for l in 0..levels {
            let last = l + 1 == levels;
            let (done, below) = w.levels.split_at_mut(l + 1);
            let nodes = &mut done[l];
            let mut next = below.first_mut();
            let groups = &mut w.groups[l];
            let level = &pru.levels[l];
            // Every decision byte of the level first: the loads are independent, and
            // nothing waits for one before the grouping below.
            // (Every slot is written before it is read: no clearing.)
            if decisions.len() < *slots {
                decisions.resize(*slots, 0);
                perm.resize(*slots, 0);
            }
            for node in nodes.iter() {
                let (at, n) = (node.at as usize, node.len as usize);
                let mem = node.mem as usize;
                let cell = (l * self.qualities + node.q) * self.states + node.r;
                for (d, &m) in decisions[at..at + n].iter_mut().zip(&members[mem..mem + n]) {
                    *d = self.tables[m as usize][cell];
                }
            }
            for node in nodes.iter_mut() {
                let at = node.at as usize;
                let mem = node.mem as usize;
                let n = node.len as usize;
                let decisions = &mut decisions[at..at + n];
                node.first = groups.len() as u32;
                // The node's members keep the order they came in (the order of the
                // parent's group, which its values are read back in); the grouping is
                // a permutation of their positions beside them.
                for (t, p) in perm[at..at + n].iter_mut().enumerate() {
                    *p = t as u8;
                }
                let mut start = 0;
                while start < n {
                    // The positions deciding as the first one left, moved next to it.
                    let j = decisions[start];
                    let mut end = start + 1;
                    for i in start + 1..n {
                        if decisions[i] == j {
                            decisions.swap(i, end);
                            perm.swap(at + i, at + end);
                            end += 1;
                        }
                    }
                    let (g_at, g_len) = (at + start, end - start);
                    let branch = match level.modules.get(j as usize).map(|m| &m.branches[node.q]) {
                        Some(b) if j != 0 && b.admits(&node.pt[..k]) => Some(b),
                        _ => None,
                    };
                    let child;
                    if last {
                        child = w.leaves.len() as u32;
                        children(node, branch, k, |q, r, pt| {
                            w.leaves.push((q, to.insert(r, pt)))
                        });
                    } else {
                        let next = next.as_mut().expect("a level below");
                        child = next.len() as u32;
                        // One copy of the group's members for all of its children.
                        let c_mem = members.len();
                        members.resize(c_mem + g_len, 0);
                        let (head, copy) = members.split_at_mut(c_mem);
                        for (x, &t) in copy.iter_mut().zip(&perm[g_at..g_at + g_len]) {
                            *x = head[mem + t as usize];
                        }
                        children(node, branch, k, |q, r, pt| {
                            next.push(Node {
                                q,
                                r,
                                pt,
                                mem: c_mem as u32,
                                at: *slots as u32,
                                len: g_len as u32,
                                ..Node::default()
                            });
                            *slots += g_len;
                        });
                    }
                    groups.push(Group {
                        at: g_at as u32,
                        len: g_len as u32,
                        module: j as u32,
                        child,
                        outcomes: branch.map_or(0, |b| b.outcomes.len() as u32),
                    });
                    start = end;
                }
                node.count = groups.len() as u32 - node.first;
            }
        }
    }

    /// Every member's expected `w U(q) + after[end state]` at every node, from the
    /// last level up: each is `sum_o p_o * child_o` over the outcomes in their order
    /// from +0, as the depth-first walk summed it, so the values are its values bit
    /// for bit.
    fn evaluate(&self, w: &StageWalk, perm: &[u8], after: &[f64], values: &mut [f64]) {
        let pru = self.pru;
        let mut acc = [0.0f64; MAX_CANDIDATES];
        let levels = pru.level_count();
        let leaf = |(q, state): (usize, u32)| self.weight * pru.reward[q] + after[state as usize];
        if levels == 0 {
            for root in &w.levels[0] {
                let at = root.at as usize;
                values[at..at + root.len as usize].fill(leaf((0, root.first)));
            }
            return;
        }
        for l in (0..levels).rev() {
            let last = l + 1 == levels;
            let level = &pru.levels[l];
            let below: &[Node] = if last { &[] } else { &w.levels[l + 1] };
            for node in &w.levels[l] {
                let first = node.first as usize;
                let base = node.at as usize;
                for g in &w.groups[l][first..first + node.count as usize] {
                    let (at, len) = (g.at as usize, g.len as usize);
                    let child = g.child as usize;
                    let positions = &perm[at..at + len];
                    if last {
                        // Every member's value is the same sum.
                        let v = if g.outcomes == 0 {
                            leaf(w.leaves[child])
                        } else {
                            let outcomes =
                                &level.modules[g.module as usize].branches[node.q].outcomes;
                            let mut acc = 0.0;
                            for (o, &lf) in outcomes.iter().zip(&w.leaves[child..]) {
                                acc += o.p * leaf(lf);
                            }
                            acc
                        };
                        for &p in positions {
                            values[base + p as usize] = v;
                        }
                        continue;
                    }
                    if g.outcomes == 0 {
                        let from = below[child].at as usize;
                        for (i, &p) in positions.iter().enumerate() {
                            values[base + p as usize] = values[from + i];
                        }
                        continue;
                    }
                    // Outcome by outcome over the whole group (each member's sum still
                    // runs over the outcomes in their order from +0).
                    let outcomes = &level.modules[g.module as usize].branches[node.q].outcomes;
                    let acc = &mut acc[..len];
                    acc.fill(0.0);
                    for (o, ch) in outcomes.iter().zip(&below[child..]) {
                        let from = ch.at as usize;
                        for (a, &v) in acc.iter_mut().zip(&values[from..from + len]) {
                            *a += o.p * v;
                        }
                    }
                    for (&a, &p) in acc.iter().zip(positions) {
                        values[base + p as usize] = a;
                    }
                }
            }
        }
    }

    /// Root `i`'s values by candidate (candidate order) into `out`.
    fn root_values(
        &self,
        w: &StageWalk,
        i: usize,
        members: &[u8],
        values: &[f64],
        out: &mut Vec<f64>,
    ) {
        let root = &w.levels[0][i];
        let (mem, at) = (root.mem as usize, root.at as usize);
        out.clear();
        out.resize(self.candidates(), f64::NEG_INFINITY);
        for (&m, &v) in members[mem..mem + root.len as usize]
            .iter()
            .zip(&values[at..at + root.len as usize])
        {
            out[m as usize] = v;
        }
    }
}

impl RegionStore {
    /// The region choice by group walks, `depth` activities ahead (0: none): the same
    /// region as [`region_for_plain`](Self::region_for_plain), value for value. The
    /// stages are laid out first (the activity about to run from `start`, then each
    /// activity ahead from the distinct end states of the one before), the estimate is
    /// read at the last stage's end states, and the values are then summed from the
    /// last stage back to the first. `None` if a stage cannot be walked this way (then
    /// the plain walk runs).
    pub(crate) fn region_for_grouped(
        &self,
        remaining_plan: &[PlanEntry],
        depth: usize,
        start: usize,
        vhat: &Prepared<'_>,
    ) -> Option<u32> {
        GROUP_BUFFERS
            .with(|b| self.grouped_in(remaining_plan, depth, start, vhat, &mut b.borrow_mut()))
    }

    fn grouped_in(
        &self,
        remaining_plan: &[PlanEntry],
        depth: usize,
        start: usize,
        vhat: &Prepared<'_>,
        b: &mut LookaheadBuffers,
    ) -> Option<u32> {
        let stages: Vec<Stage<'_>> = remaining_plan[..=depth]
            .iter()
            .map(|e| Stage::new(self, e))
            .collect::<Option<_>>()?;
        let k = self.grid.dims.len().min(4);
        if b.stages.len() < stages.len() {
            b.stages.resize_with(stages.len(), StageWalk::default);
        }
        if b.states.len() < stages.len() + 1 {
            b.states.resize_with(stages.len() + 1, States::default);
        }
        b.members.clear();
        let mut slots = 0usize;
        for s in &mut b.states[..=stages.len()] {
            s.begin();
        }
        let (pt, _) = unflat_small(&self.grid, start);
        b.states[0].insert(start, pt);
        for (s, st) in stages.iter().enumerate() {
            let (from, to) = b.states.split_at_mut(s + 1);
            st.expand(
                k,
                &from[s],
                &mut to[0],
                &mut b.stages[s],
                &mut b.members,
                &mut slots,
                &mut b.perm,
                &mut b.decisions,
            );
        }
        // The estimate at the last stage's end states, then each stage's values from the
        // values of the states after it.
        vhat.values_into(&b.states[stages.len()].points, k, &mut b.after);
        // Every slot is written before it is read (each member of a node is in one of
        // its groups), so the buffer only grows.
        if b.values.len() < slots {
            b.values.resize(slots, 0.0);
        }
        for (s, st) in stages.iter().enumerate().rev() {
            let w = &b.stages[s];
            st.evaluate(w, &b.perm, &b.after, &mut b.values);
            if s == 0 {
                break;
            }
            b.after.clear();
            for i in 0..w.levels[0].len() {
                st.root_values(w, i, &b.members, &b.values, &mut b.by_candidate);
                b.after.push(
                    b.by_candidate
                        .iter()
                        .fold(f64::NEG_INFINITY, |a, &x| a.max(x)),
                );
            }
        }
        let first = &stages[0];
        first.root_values(&b.stages[0], 0, &b.members, &b.values, &mut b.by_candidate);
        let mut best = (f64::NEG_INFINITY, first.regions[0]);
        for (&v, &k) in b.by_candidate.iter().zip(first.regions) {
            if v > best.0 {
                best = (v, k);
            }
        }
        Some(best.1)
    }
}

/// Each child of `node` for a group running `branch`, as (quality, flat resources,
/// resources per axis), in outcome order; `None` (skip, or a module that does not fit):
/// one child at quality 0 on the same resources, its values passed through.
#[inline(always)]
fn children(
    node: &Node,
    branch: Option<&Branch>,
    k: usize,
    mut out: impl FnMut(usize, usize, [usize; 4]),
) {
    match branch {
        Some(b) => {
            for o in &b.outcomes {
                // Admission keeps the resources on the grid.
                let mut pt = node.pt;
                for (x, &cost) in pt.iter_mut().zip(o.cost.iter()).take(k) {
                    *x -= cost;
                }
                out(o.q_out, node.r - o.offset, pt);
            }
        }
        None => out(0, node.r, node.pt),
    }
}
