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
}
