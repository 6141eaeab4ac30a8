//! How the region of an activity is picked from the candidate policies' values.
//!
//! Each candidate region's policy for the activity about to run is valued exactly over
//! that activity, with what follows valued by the OC estimator. The `curves` estimator
//! is the weighted mean of a few neighbour curves, each an estimate of its own; a rule
//! can use the mean alone ([`ChoiceRule::Mean`]) or each neighbour's value separately
//! ([`ChoiceRule::Robust`]), which guards the choice against the neighbours disagreeing
//! (an estimate that is uncertain where it matters).
//!
//! The rule is shared, value for value, by the run-time choice
//! ([`RegionStore::region_for`](super::RegionStore::region_for)) and by the evaluation
//! controller that computes it for every start state at once, so the values of exact
//! evaluation are those of the run-time choice.

use std::cell::RefCell;

use serde::{Deserialize, Serialize};

use crate::estimator::Prepared;

/// Most value terms a rule scores (the neighbours of the `curves` estimator).
pub const MAX_TERMS: usize = crate::estimator::MAX_NEIGHBOURS;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ChoiceRule {
    /// The region with the highest value against the (weighted mean) estimate.
    Mean,
    /// The region with the highest `mean_j v_kj - beta * max_j (best_j - v_kj)` over the
    /// estimator's terms `j` (neighbour curves, weighted as in the mean): the mean value
    /// minus `beta` times the worst regret against any one neighbour. `beta = 0` is the
    /// mean rule; larger `beta` prefers regions that are good whichever neighbour is right.
    Robust { beta: f64 },
}

/// The rule new stores use: the mean rule. Compared on validation sets of generated
/// tight missions only (`regions_choice_sweep`; never the shipped missions), regions:16
/// `curves`, mean / worst fraction of the optimum:
/// - 14 missions with uniform type mixes (`random_fine_tight_mission` before its mixes
///   were made lopsided, seeds 9001-9022, 30-40 activities, 2 resources on about 70 x 70,
///   myopic keeping 20-75 %): mean rule 0.99712 / 0.98775; robust beta 0.1: 0.99736 /
///   0.98775, 0.25: 0.99748 / 0.98914, 0.5: 0.99748 / 0.98914, 1: 0.99706 / 0.98807;
/// - 10 missions with lopsided mixes (the same generator now), training with random
///   mixes: mean 0.99832 / 0.99517, robust 0.25: 0.99837 / 0.99537.
///
/// The robust rule's gain (0.005 to 0.04 %) is inside the noise of a set this size, and
/// it costs one exact evaluation per neighbour (8x) to build the evaluation controller,
/// so it is available but not the default.
pub const DEFAULT_CHOICE: ChoiceRule = ChoiceRule::Mean;

impl Default for ChoiceRule {
    fn default() -> Self {
        DEFAULT_CHOICE
    }
}

impl ChoiceRule {
    /// Value terms scored for an estimate bound to a plan.
    pub fn terms(&self, vhat: &Prepared<'_>) -> usize {
        match self {
            ChoiceRule::Mean => 1,
            ChoiceRule::Robust { .. } => vhat.term_count().clamp(1, MAX_TERMS),
        }
    }

    pub fn term_weight(&self, vhat: &Prepared<'_>, j: usize) -> f64 {
        match self {
            ChoiceRule::Mean => 1.0,
            ChoiceRule::Robust { .. } => vhat.term_weight(j),
        }
    }

    /// Term `j` of the value-to-go at grid point `r`.
    pub fn term_value(&self, vhat: &Prepared<'_>, j: usize, r: &[usize]) -> f64 {
        match self {
            ChoiceRule::Mean => vhat.value(r),
            ChoiceRule::Robust { .. } => vhat.term_value(j, r),
        }
    }

    /// The chosen region: `vals` holds one row of `weights.len()` term values per
    /// candidate (in `candidates` order, lowest region first); ties go to the first.
    pub fn pick(&self, weights: &[f64], vals: &[f64], candidates: &[u32]) -> u32 {
        let terms = weights.len().max(1);
        let mut best_j = [f64::NEG_INFINITY; MAX_TERMS];
        if let ChoiceRule::Robust { .. } = self {
            for row in vals.chunks_exact(terms) {
                for (b, v) in best_j.iter_mut().zip(row) {
                    *b = b.max(*v);
                }
            }
        }
        let mut best = (f64::NEG_INFINITY, candidates.first().copied().unwrap_or(0));
        for (row, &k) in vals.chunks_exact(terms).zip(candidates) {
            let score = self.score(weights, row, &best_j);
            if score > best.0 {
                best = (score, k);
            }
        }
        best.1
    }

    fn score(&self, weights: &[f64], row: &[f64], best_j: &[f64]) -> f64 {
        match *self {
            ChoiceRule::Mean => row[0],
            ChoiceRule::Robust { beta } => {
                let mut mean = 0.0;
                let mut worst = 0.0f64;
                for ((w, v), b) in weights.iter().zip(row).zip(best_j) {
                    mean += w * v;
                    worst = worst.max(b - v);
                }
                mean - beta * worst
            }
        }
    }

    pub fn name(&self) -> String {
        match self {
            ChoiceRule::Mean => "mean".into(),
            ChoiceRule::Robust { beta } => format!("robust{beta}"),
        }
    }
}

/// How far the region choice looks past the activity about to run: within the last
/// `within` entries of the plan (counting those after the current one), it backs up
/// the next `depth` activities exactly under the library's own policies before reading
/// the estimate (see `RegionStore::region_for`). `depth` 0 = never.
///
/// Chosen on the validation family (`region::family`, regions:16 `curves`, never the
/// shipped missions), worst / mean fraction of the optimum. Seeds 0..2 per cell (54
/// missions): no look-ahead 89.85 / 99.59 %; depth 1 everywhere 97.50 / 99.80 %;
/// depth 1 within 8: 97.66 / 99.83 %; depth 2 everywhere 98.19 / 99.90 %; depth 2
/// within 8: 98.19 / 99.91 %; depth 2 within 12: 98.19 / 99.90 %. Seeds 2..4 (54
/// others): none 96.56 / 99.81 %, depth 2 within 8 97.72 / 99.89 % (a 57-entry plan
/// losing 10 entries before its end), depth 2 within 12 98.43 / 99.92 %. Depth 1 alone
/// still misses plans whose heavy entry is two activities ahead; the look-ahead is
/// kept to the end of the plan, where the estimate of a short rest is weakest, so the
/// choice stays in microseconds on the long plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Lookahead {
    pub depth: usize,
    pub within: usize,
}

/// Most activities a look-ahead backs up.
pub const MAX_LOOKAHEAD: usize = 3;

impl Default for Lookahead {
    fn default() -> Self {
        Lookahead {
            depth: 2,
            within: 12,
        }
    }
}

impl Lookahead {
    /// No look-ahead (the estimate right after the current activity).
    pub const NONE: Lookahead = Lookahead {
        depth: 0,
        within: 0,
    };

    /// Activities backed up when `rest` entries follow the current one.
    pub fn depth_for(&self, rest: usize) -> usize {
        if rest == 0 || rest > self.within {
            0
        } else {
            self.depth.min(rest).min(MAX_LOOKAHEAD)
        }
    }
}

/// Values of flat states memoised for one look-ahead choice (one table per level; the
/// grouped walk keys its stages' states to their indices the same way): an
/// open-addressing table keyed by flat `r` (a choice meets tens to hundreds of states
/// per level, so the table stays in the first-level cache whatever the grid), cleared
/// by bumping a generation (O(1) per choice).
#[derive(Default)]
pub(crate) struct Memo<V = f64> {
    keys: Vec<u32>,
    stamp: Vec<u32>,
    values: Vec<V>,
    generation: u32,
    len: usize,
}

/// Initial slots of a [`Memo`] (doubled whenever it is half full).
const MEMO_SLOTS: usize = 256;

impl<V: Copy + Default> Memo<V> {
    pub(crate) fn begin(&mut self) {
        if self.keys.is_empty() {
            self.keys = vec![0; MEMO_SLOTS];
            self.stamp = vec![0; MEMO_SLOTS];
            self.values = vec![V::default(); MEMO_SLOTS];
        }
        self.len = 0;
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.generation = 1;
        }
    }

    /// The slot of `r`: where it is, or the empty slot it would go to.
    fn find(&self, r: u32) -> usize {
        let mask = self.keys.len() - 1;
        let mut i = (r.wrapping_mul(0x9E37_79B9) >> 8) as usize & mask;
        while self.stamp[i] == self.generation && self.keys[i] != r {
            i = (i + 1) & mask;
        }
        i
    }

    pub(crate) fn get(&self, r: usize) -> Option<V> {
        if self.keys.is_empty() {
            return None;
        }
        let i = self.find(r as u32);
        (self.stamp[i] == self.generation).then(|| self.values[i])
    }

    pub(crate) fn set(&mut self, r: usize, v: V) {
        self.put(r, |_| v);
    }

    /// The value of `r`, or `new()` stored as it if `r` has none yet (one probe).
    pub(crate) fn get_or_insert_with(&mut self, r: usize, new: impl FnOnce() -> V) -> V {
        self.put(r, |old| old.unwrap_or_else(new))
    }

    /// Store `value(old)` as `r`'s value and return it.
    fn put(&mut self, r: usize, value: impl FnOnce(Option<V>) -> V) -> V {
        if self.keys.is_empty() {
            self.begin();
        }
        let i = self.find(r as u32);
        let old = (self.stamp[i] == self.generation).then(|| self.values[i]);
        let v = value(old);
        if old.is_none() {
            self.len += 1;
        }
        self.stamp[i] = self.generation;
        self.keys[i] = r as u32;
        self.values[i] = v;
        if self.len * 2 > self.keys.len() {
            self.grow();
        }
        v
    }

    fn grow(&mut self) {
        let live: Vec<(u32, V)> = (0..self.keys.len())
            .filter(|&i| self.stamp[i] == self.generation)
            .map(|i| (self.keys[i], self.values[i]))
            .collect();
        let slots = self.keys.len() * 2;
        self.keys = vec![0; slots];
        self.stamp = vec![0; slots];
        self.values = vec![V::default(); slots];
        self.generation = 1;
        for (r, v) in live {
            let i = self.find(r);
            self.stamp[i] = 1;
            self.keys[i] = r;
            self.values[i] = v;
        }
    }
}

/// One [`Memo`] per look-ahead level.
#[derive(Default)]
pub(crate) struct LookaheadMemo {
    pub(crate) levels: Vec<Memo>,
}

impl LookaheadMemo {
    pub(crate) fn begin(&mut self, levels: usize) {
        if self.levels.len() < levels {
            self.levels.resize_with(levels, Memo::default);
        }
        for m in &mut self.levels[..levels] {
            m.begin();
        }
    }
}

/// Per-thread working memory of one region choice: the estimator's terms at every end
/// state the candidate policies reach, read once per choice and shared by all regions
/// (an open-addressing table keyed by flat `r`, cleared by bumping a generation).
pub(crate) struct Scratch {
    keys: Vec<u32>,
    stamp: Vec<u32>,
    generation: u32,
    terms: usize,
    pub(crate) values: Vec<f64>,
    pub(crate) vals: Vec<f64>,
}

const SLOTS: usize = 1024;

impl Scratch {
    fn new() -> Scratch {
        Scratch {
            keys: vec![0; SLOTS],
            stamp: vec![0; SLOTS],
            generation: 0,
            terms: 1,
            values: vec![0.0; SLOTS * MAX_TERMS],
            vals: Vec::new(),
        }
    }

    /// Start a choice with `terms` terms per end state.
    pub(crate) fn begin(&mut self, terms: usize) {
        self.terms = terms.clamp(1, MAX_TERMS);
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.generation = 1;
        }
    }

    /// Offset in `values` of end state `r`'s terms, computing them with `term` on first
    /// use. A full table (more than `SLOTS` distinct end states, which one activity
    /// cannot reach on any shipped model) starts over: correct, only slower.
    pub(crate) fn slot(&mut self, r: usize, term: impl Fn(usize) -> f64) -> usize {
        let key = r as u32;
        let mut i = (r.wrapping_mul(0x9E37_79B9) >> 7) % SLOTS;
        for _ in 0..SLOTS {
            if self.stamp[i] != self.generation {
                self.stamp[i] = self.generation;
                self.keys[i] = key;
                let base = i * MAX_TERMS;
                for j in 0..self.terms {
                    self.values[base + j] = term(j);
                }
                return base;
            }
            if self.keys[i] == key {
                return i * MAX_TERMS;
            }
            i = (i + 1) % SLOTS;
        }
        let terms = self.terms;
        self.begin(terms);
        self.slot(r, term)
    }
}

thread_local! {
    pub(crate) static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::new());
    pub(crate) static LOOKAHEAD_MEMO: RefCell<LookaheadMemo> = RefCell::new(LookaheadMemo::default());
}
