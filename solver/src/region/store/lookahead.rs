//! The look-ahead region choice ([`RegionStore::region_for`] near the end of a plan),
//! walked once for all candidate regions at a time.
//!
//! The plain form ([`RegionStore::region_for_plain`]) walks the outcome tree
//! of every candidate region's policy on its own: from one state, 16 regions' trees
//! of a 3-level activity are some 100 nodes, and the states two activities ahead are
//! a few dozen, so one choice visits thousands of tree nodes, most of them the same
//! `(level, quality, resources)` reached under regions that decide alike. Here the
//! candidates of one activity walk its tree together: at each node the group still
//! together reads its decisions (one byte per region, independent loads the processor
//! overlaps) and splits by module, so a node is visited once per distinct decision,
//! not once per region, and an end state's value is read once for the whole group.
//!
//! Each region's value is still `sum_o p_o * child_o` over the outcomes in their
//! order, from the same end-state values, so every value (and hence every choice) is
//! the plain walk's bit for bit (test `grouped_lookahead_choice_is_the_plain_walk` in
//! `tests/regions_store.rs`).

use rover_model::PlanEntry;

use super::choice::Memo;
use super::{unflat_small, RegionStore};
use crate::estimator::Prepared;
use crate::pru::Pru;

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

/// Working memory of one stage: the candidates' values and the per-level buffers of
/// the group walk.
#[derive(Default)]
pub(crate) struct StageBuffers {
    members: Vec<u8>,
    out: Vec<f64>,
    /// One buffer of a value per candidate for each tree level (the children's values).
    children: Vec<f64>,
    /// One buffer of a decision per member for each tree level.
    decisions: Vec<u8>,
}

/// Per-thread buffers of the fast look-ahead (one entry per stage).
#[derive(Default)]
pub(crate) struct LookaheadBuffers {
    pub(crate) stages: Vec<StageBuffers>,
}

thread_local! {
    pub(crate) static GROUP_BUFFERS: std::cell::RefCell<LookaheadBuffers> =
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

    /// Each member's expected `w U(q) + after(r_end)` from `[l, q, r]` under its own
    /// policy, into `out[member]`. `children` holds one buffer of `candidates()` values
    /// per remaining tree level.
    #[allow(clippy::too_many_arguments)]
    fn walk(
        &self,
        l: usize,
        q: usize,
        r: usize,
        pt: &[usize],
        members: &mut [u8],
        out: &mut [f64],
        children: &mut [f64],
        decisions: &mut [u8],
        after: &mut dyn FnMut(usize, &[usize]) -> f64,
    ) {
        let pru = self.pru;
        if l == pru.level_count() {
            let v = self.weight * pru.reward[q] + after(r, pt);
            for &m in members.iter() {
                out[m as usize] = v;
            }
            return;
        }
        let at = (l * self.qualities + q) * self.states + r;
        let n = members.len();
        let c = self.candidates();
        let (dec, dec_deeper) = decisions.split_at_mut(c);
        for (d, &m) in dec.iter_mut().zip(members.iter()) {
            *d = self.tables[m as usize][at];
        }
        let (child, deeper) = children.split_at_mut(c);
        let level = &pru.levels[l];
        let mut start = 0;
        while start < n {
            // The members deciding as the first one left, moved to the front.
            let j = dec[start];
            let mut end = start + 1;
            for i in start + 1..n {
                if dec[i] == j {
                    dec.swap(i, end);
                    members.swap(i, end);
                    end += 1;
                }
            }
            let group = &mut members[start..end];
            match level.modules.get(j as usize).map(|m| &m.branches[q]) {
                Some(b) if j != 0 && b.admits(pt) => {
                    for &m in group.iter() {
                        out[m as usize] = 0.0;
                    }
                    for o in &b.outcomes {
                        // The resources after the outcome, per resource (admission
                        // keeps them on the grid), so no node divides by the strides.
                        let mut next = [0usize; 4];
                        for ((n, &x), &c) in next.iter_mut().zip(pt).zip(o.cost.iter()) {
                            *n = x - c;
                        }
                        self.walk(
                            l + 1,
                            o.q_out,
                            r - o.offset,
                            &next[..pt.len()],
                            group,
                            child,
                            deeper,
                            dec_deeper,
                            after,
                        );
                        for &m in group.iter() {
                            out[m as usize] += o.p * child[m as usize];
                        }
                    }
                }
                _ => self.walk(l + 1, 0, r, pt, group, out, deeper, dec_deeper, after),
            }
            start = end;
        }
    }

    /// Every candidate's value from flat `r` into `b.out` (candidate order).
    fn values(
        &self,
        r: usize,
        pt: &[usize],
        b: &mut StageBuffers,
        after: &mut dyn FnMut(usize, &[usize]) -> f64,
    ) {
        let c = self.candidates();
        b.members.clear();
        b.members.extend((0..c).map(|i| i as u8));
        b.out.clear();
        b.out.resize(c, 0.0);
        b.children.clear();
        b.children.resize(c * (self.pru.level_count() + 1), 0.0);
        b.decisions.clear();
        b.decisions.resize(c * (self.pru.level_count() + 1), 0);
        self.walk(
            0,
            0,
            r,
            pt,
            &mut b.members,
            &mut b.out,
            &mut b.children,
            &mut b.decisions,
            after,
        );
    }
}

impl RegionStore {
    /// The look-ahead choice by group walks: the same region as
    /// [`region_for_plain`](Self::region_for_plain), value for
    /// value. `None` if a stage cannot be walked this way (then the plain walk runs).
    pub(crate) fn region_for_lookahead_grouped(
        &self,
        remaining_plan: &[PlanEntry],
        depth: usize,
        start: usize,
        vhat: &Prepared<'_>,
        memo: &mut [Memo],
        buffers: &mut LookaheadBuffers,
    ) -> Option<u32> {
        let stages: Vec<Stage<'_>> = remaining_plan[..=depth]
            .iter()
            .map(|e| Stage::new(self, e))
            .collect::<Option<_>>()?;
        if buffers.stages.len() < stages.len() {
            buffers
                .stages
                .resize_with(stages.len(), StageBuffers::default);
        }
        let (first, ahead) = stages.split_first()?;
        let (b0, deeper) = buffers.stages.split_first_mut()?;
        let (pt, k) = unflat_small(&self.grid, start);
        first.values(start, &pt[..k], b0, &mut |r, pt| {
            self.ahead_grouped(ahead, vhat, memo, deeper, r, pt)
        });
        let mut best = (f64::NEG_INFINITY, first.regions[0]);
        for (&v, &k) in b0.out.iter().zip(first.regions) {
            if v > best.0 {
                best = (v, k);
            }
        }
        Some(best.1)
    }

    /// [`ahead_value`](Self::ahead_value) with each stage's candidates walked together.
    fn ahead_grouped(
        &self,
        stages: &[Stage<'_>],
        vhat: &Prepared<'_>,
        memo: &mut [Memo],
        buffers: &mut [StageBuffers],
        r: usize,
        pt: &[usize],
    ) -> f64 {
        let (this, deeper) = memo.split_first_mut().expect("one memo level per activity");
        if let Some(v) = this.get(r) {
            return v;
        }
        let v = match stages.split_first() {
            None => vhat.value(pt),
            Some((st, rest)) => {
                let (b, bdeeper) = buffers.split_first_mut().expect("one buffer per stage");
                st.values(r, pt, b, &mut |r2, pt2| {
                    self.ahead_grouped(rest, vhat, deeper, bdeeper, r2, pt2)
                });
                b.out.iter().fold(f64::NEG_INFINITY, |a, &x| a.max(x))
            }
        };
        this.set(r, v);
        v
    }
}
