//! Choosing the region prototypes: k-medoids on value, not on curve distance.
//!
//! A *situation* is one position of a solved random plan: the activity type about to
//! run, its weight `w`, the exact value-to-go of what follows, and the distribution of
//! start resources there. A *candidate prototype* is such a value-to-go divided by its
//! weight, `g(r) = V*(next, r) / w`, as a function of absolute resources; its policy for
//! type `a` is solved against the terminal `U_a(q) + g(r)` (the same argmax as
//! `w U_a(q) + w g(r)`, so one prototype serves every weight).
//!
//! For every (candidate, situation) the candidate's policy is evaluated exactly against
//! the situation's true terminal; the prototypes are the N candidates that maximise the
//! expected value over all situations when each start state uses its best prototype
//! (facility location: greedy, then one pass of swaps). So the region boundaries sit
//! where switching costs the least value, and the prototypes keep the curves' shapes.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::samples::SamplePlan;
use crate::estimator::TypeModel;
use crate::evaluate::evaluate_pru;
use crate::solve::{solve_plan_terminal, solve_position, PolicyTable};

#[derive(Debug, Clone)]
pub struct Situation {
    pub activity: usize,
    pub weight: f64,
    pub sample: usize,
    /// Plan position in the sample; the value-to-go after it is `v_star[pos + 1]`.
    pub pos: usize,
    /// `(start r, probability mass)`; masses sum to 1 per situation.
    pub customers: Vec<(usize, f64)>,
}

/// Customers kept per situation: the most likely start states plus a few uniform ones,
/// so states the training plans rarely visit still get a prototype that works there.
const LIKELY: usize = 96;
const UNIFORM: usize = 24;
const UNIFORM_MASS: f64 = 0.1;

pub fn situations(samples: &[SamplePlan], max: usize, seed: u64) -> Vec<Situation> {
    let mut all: Vec<(usize, usize)> = samples
        .iter()
        .enumerate()
        .flat_map(|(s, p)| (0..p.plan.len()).map(move |j| (s, j)))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    all.shuffle(&mut rng);
    all.truncate(max);
    all.into_iter()
        .map(|(s, j)| {
            let occ = &samples[s].occupancy[j];
            let states = occ.len();
            let mut idx: Vec<usize> = (0..states).filter(|&r| occ[r] > 0.0).collect();
            idx.sort_by(|&a, &b| occ[b].total_cmp(&occ[a]));
            idx.truncate(LIKELY);
            let total: f64 = idx.iter().map(|&r| occ[r]).sum();
            let mut customers: Vec<(usize, f64)> = idx
                .iter()
                .map(|&r| (r, (1.0 - UNIFORM_MASS) * occ[r] / total.max(1e-300)))
                .collect();
            let mut uni: Vec<usize> = (0..states).collect();
            uni.shuffle(&mut rng);
            for &r in uni.iter().take(UNIFORM) {
                customers.push((r, UNIFORM_MASS / UNIFORM.min(states) as f64));
            }
            Situation {
                activity: samples[s].plan[j].activity,
                weight: samples[s].plan[j].weight,
                sample: s,
                pos: j,
                customers,
            }
        })
        .collect()
}

/// The per-weight value-to-go of situation `t` (a candidate prototype).
pub fn curve_of(samples: &[SamplePlan], t: &Situation) -> Vec<f64> {
    samples[t.sample].v_star[t.pos + 1]
        .iter()
        .map(|v| v / t.weight)
        .collect()
}

/// Policies of one prototype curve, one per activity type.
pub fn prototype_policies(model: &TypeModel, curve: &[f64]) -> Vec<PolicyTable> {
    model
        .prus
        .iter()
        .map(|p| solve_position(p, &model.grid, 1.0, curve).policy)
        .collect()
}

/// Exact values of every candidate at every situation's customers, flattened over
/// customers (situation-major).
pub struct ValueMatrix {
    pub candidates: usize,
    /// `value[c][customer]`.
    pub value: Vec<Vec<f64>>,
    /// `exact[customer]`: the optimal value there (what oc-exact would get).
    pub exact: Vec<f64>,
    pub mass: Vec<f64>,
}

pub fn value_matrix(
    model: &TypeModel,
    samples: &[SamplePlan],
    sits: &[Situation],
    candidates: &[Vec<f64>],
) -> ValueMatrix {
    let grid = &model.grid;
    let value = candidates
        .par_iter()
        .map(|curve| {
            let policies = prototype_policies(model, curve);
            let mut out = Vec::new();
            for t in sits {
                let pru = &model.prus[t.activity];
                let next = &samples[t.sample].v_star[t.pos + 1];
                let w = solve_plan_terminal(pru, t.weight, next);
                let v = evaluate_pru(pru, grid, &policies[t.activity], &w);
                out.extend(t.customers.iter().map(|&(r, _)| v[r]));
            }
            out
        })
        .collect();
    let exact = sits
        .iter()
        .flat_map(|t| {
            let v = &samples[t.sample].v_star[t.pos];
            t.customers.iter().map(move |&(r, _)| v[r])
        })
        .collect();
    let mass = sits
        .iter()
        .flat_map(|t| t.customers.iter().map(|&(_, m)| m))
        .collect();
    ValueMatrix {
        candidates: candidates.len(),
        value,
        exact,
        mass,
    }
}

fn argmax(items: impl ParallelIterator<Item = (f64, usize)>) -> (f64, usize) {
    items.reduce(
        || (f64::NEG_INFINITY, usize::MAX),
        |a, b| {
            if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                b
            } else {
                a
            }
        },
    )
}

impl ValueMatrix {
    /// Expected value over all customers when each uses its best prototype of `set`.
    pub fn objective(&self, set: &[usize]) -> f64 {
        (0..self.mass.len())
            .map(|i| {
                let best = set
                    .iter()
                    .map(|&c| self.value[c][i])
                    .fold(f64::NEG_INFINITY, f64::max);
                self.mass[i] * best
            })
            .sum()
    }

    pub fn exact_objective(&self) -> f64 {
        self.exact.iter().zip(&self.mass).map(|(a, b)| a * b).sum()
    }

    /// Greedy facility location for `n` prototypes, then one pass of swaps.
    pub fn choose(&self, n: usize) -> Vec<usize> {
        let n = n.min(self.candidates).max(1);
        let customers = self.mass.len();
        let mut best = vec![f64::NEG_INFINITY; customers];
        let mut set: Vec<usize> = Vec::with_capacity(n);
        while set.len() < n {
            let pick = argmax(
                (0..self.candidates)
                    .into_par_iter()
                    .filter(|c| !set.contains(c))
                    .map(|c| {
                        let v = &self.value[c];
                        let gain: f64 = (0..customers)
                            .map(|i| {
                                self.mass[i]
                                    * (v[i].max(best[i])
                                        - if best[i].is_finite() { best[i] } else { 0.0 })
                            })
                            .sum();
                        (gain, c)
                    }),
            );
            if pick.1 == usize::MAX {
                break;
            }
            set.push(pick.1);
            for (b, v) in best.iter_mut().zip(&self.value[pick.1]) {
                *b = b.max(*v);
            }
        }
        let mut current = self.objective(&set);
        for p in 0..set.len() {
            // Best over the set without position p.
            let others: Vec<usize> = set
                .iter()
                .enumerate()
                .filter(|&(q, _)| q != p)
                .map(|(_, &c)| c)
                .collect();
            let rest: Vec<f64> = (0..customers)
                .map(|i| {
                    others
                        .iter()
                        .map(|&c| self.value[c][i])
                        .fold(f64::NEG_INFINITY, f64::max)
                })
                .collect();
            let trial = argmax(
                (0..self.candidates)
                    .into_par_iter()
                    .filter(|c| !set.contains(c))
                    .map(|c| {
                        let v = &self.value[c];
                        let obj: f64 = (0..customers)
                            .map(|i| self.mass[i] * v[i].max(rest[i]))
                            .sum();
                        (obj, c)
                    }),
            );
            if trial.1 != usize::MAX && trial.0 > current + 1e-12 * current.abs() {
                set[p] = trial.1;
                current = trial.0;
            }
        }
        set
    }
}
