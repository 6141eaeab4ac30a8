//! Building a [`RegionStore`] from the mission's activity types: training samples,
//! candidate prototypes, the value matrix and the choice of N prototypes, plus the
//! estimator. The expensive part (samples + value matrix) does not depend on N or on
//! the estimator, so [`Training`] is built once and reused for every `regions:N:E`.

use std::sync::OnceLock;
use std::time::Instant;

use rayon::prelude::*;

use rover_model::{Grid, Mission, PlanEntry};

use super::{ChoiceRule, RegionStore};
use crate::estimator::{
    CurvesOc, Estimator, EstimatorKind, LagrangeOc, LearnedOc, PlanSummary, TypeModel, MAX_ENSEMBLE,
};
use crate::region::cluster::{
    curve_of, prototype_policies, situations, value_matrix, Situation, ValueMatrix,
};
use crate::region::samples::{sample_plans, SampleConfig, SamplePlan};

/// Size of the training problem.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct TrainingConfig {
    pub samples: SampleConfig,
    pub max_situations: usize,
    pub max_candidates: usize,
    /// Which training suffixes the `curves` estimator keeps under its per-length cap.
    #[serde(default)]
    pub curve_order: CurveOrder,
    /// Independent training draws (K): `samples` is solved K times with derived seeds,
    /// the prototypes are chosen on the situations of all of them (K times
    /// `max_situations`), and with K > 1 the `curves` estimator is the mean of K
    /// members, one per draw ([`Estimator::CurvesEnsemble`]). 0 and 1 = one draw.
    #[serde(default)]
    pub ensemble: usize,
    /// With K > 1: whether the K members share one draw's curve budget (each keeps
    /// 1/K of the curves per remaining length, so the store stays the size of a
    /// one-draw store) instead of each keeping a full budget (K times the store).
    #[serde(default)]
    pub shared_budget: bool,
}

impl TrainingConfig {
    /// Draws actually made (at least 1, at most [`MAX_ENSEMBLE`]).
    pub fn draws(&self) -> usize {
        self.ensemble.clamp(1, MAX_ENSEMBLE)
    }

    /// Seed of draw `m`: the configured seed for the first, then seeds derived by a
    /// multiplicative hash, so the draws of seed s never coincide with those of s + 1
    /// (a seed-spread measurement must compare independent ensembles).
    pub fn draw_seed(&self, m: usize) -> u64 {
        if m == 0 {
            self.samples.seed
        } else {
            self.samples.seed ^ (m as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        }
    }
}

/// The `curves` estimator keeps at most a fixed number of suffix curves per remaining
/// length (its store-size budget) and takes them in the order it is given. On a long
/// mission the cap binds hard (tight-long: 36 kept of ~180 suffixes of each short
/// length), so the order decides which training plans the estimator learns from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum CurveOrder {
    /// Training plan order: the kept curves are those of the first plans drawn, a
    /// random subset whose coverage of plan compositions varies with the seed.
    #[default]
    First,
    /// Per length, farthest-point order in the estimator's own composition distance
    /// (value shares per activity type, L1): every prefix of the order covers the
    /// compositions of all solved suffixes of that length as evenly as it can, so the
    /// curves kept under the cap use every training plan, at the same store size.
    Spread,
}

impl TrainingConfig {
    pub fn for_mission(mission: &Mission) -> TrainingConfig {
        // About 3e8 state evaluations for the value matrix (a few seconds per 10^4
        // grid points), whatever the grid size.
        let states = Grid::new(mission).len().max(1);
        let max_candidates = 48;
        TrainingConfig {
            samples: SampleConfig::for_mission(mission),
            max_situations: (300_000_000 / (max_candidates * states)).clamp(48, 160),
            max_candidates,
            curve_order: CurveOrder::default(),
            ensemble: 1,
            shared_budget: false,
        }
    }
}

/// Curves per remaining length one `curves` estimator keeps: the rule of
/// `CurvesOc::build` (a budget of 12e6 curve points, 2..=1024 per length), repeated here
/// so an ensemble can split that budget between its members.
fn one_draw_cap(grid_len: usize, lengths: usize) -> usize {
    (12_000_000 / (grid_len.max(1) * lengths.max(1))).clamp(2, 1024)
}

/// A training suffix: (index of its sample plan, remaining plan, exact V* over the grid).
type Suffix<'a> = (usize, &'a PlanSummary, &'a [f64]);

/// The suffixes re-ordered for [`CurveOrder::Spread`]: grouped by length (the
/// estimator's cap is per length), each group in farthest-point order of value shares
/// `top_a * wsum_a / z` under L1 (what the estimator's neighbour distance compares),
/// starting from the group's first suffix in training order; ties go to the earlier
/// suffix, so the order is deterministic.
fn spread_order<'a>(model: &TypeModel, all: Vec<Suffix<'a>>) -> Vec<Suffix<'a>> {
    let top: Vec<f64> = model
        .alone
        .iter()
        .map(|v| v.iter().copied().fold(0.0, f64::max))
        .collect();
    let shares = |s: &PlanSummary| -> Vec<f64> {
        let mut x = vec![0.0; top.len()];
        for &(a, w, c) in &s.groups {
            if let Some(t) = top.get(a) {
                x[a] += t * w * c as f64;
            }
        }
        let z: f64 = x.iter().sum();
        x.iter().map(|v| v / z.max(1e-12)).collect()
    };
    let mut by_len: std::collections::BTreeMap<usize, Vec<Suffix<'a>>> = Default::default();
    for item in all {
        by_len.entry(item.1.len).or_default().push(item);
    }
    let mut out = Vec::new();
    for (_, group) in by_len {
        let x: Vec<Vec<f64>> = group.iter().map(|g| shares(g.1)).collect();
        let dist = |i: usize, j: usize| -> f64 {
            x[i].iter().zip(&x[j]).map(|(a, b)| (a - b).abs()).sum()
        };
        let n = group.len();
        let mut taken = vec![false; n];
        let mut nearest = vec![f64::INFINITY; n];
        let mut order = Vec::with_capacity(n);
        let mut pick = 0usize;
        while order.len() < n {
            taken[pick] = true;
            order.push(pick);
            let mut best = (f64::NEG_INFINITY, usize::MAX);
            for i in 0..n {
                if taken[i] {
                    continue;
                }
                nearest[i] = nearest[i].min(dist(i, pick));
                if nearest[i] > best.0 {
                    best = (nearest[i], i);
                }
            }
            if best.1 == usize::MAX {
                break;
            }
            pick = best.1;
        }
        out.extend(order.into_iter().map(|i| group[i]));
    }
    out
}

/// Everything the prototypes and the learned estimator are fitted on.
pub struct Training {
    pub model: TypeModel,
    pub samples: Vec<SamplePlan>,
    pub situations: Vec<Situation>,
    pub candidates: Vec<Vec<f64>>,
    pub matrix: ValueMatrix,
    /// The sample plans of each training draw (`samples[draws[m]]`).
    pub draws: Vec<std::ops::Range<usize>>,
    pub config: TrainingConfig,
    pub seconds: f64,
    /// Built estimators (lagrange, learned, curves), on first use.
    estimators: [OnceLock<Estimator>; 3],
}

impl Training {
    pub fn build(
        mission: &Mission,
        grid: &Grid,
        config: TrainingConfig,
        progress: &mut dyn FnMut(&str),
    ) -> Training {
        let start = Instant::now();
        let model = TypeModel::new(mission, grid);
        progress(&format!(
            "solving {} random plans of {}..{} activities drawn from {} activity types",
            config.samples.plans,
            config.samples.min_len,
            config.samples.max_len,
            model.types()
        ));
        let mut samples = Vec::new();
        let mut draws = Vec::new();
        for m in 0..config.draws() {
            let cfg = SampleConfig {
                seed: config.draw_seed(m),
                ..config.samples
            };
            let start = samples.len();
            samples.extend(sample_plans(mission, &model, &cfg));
            draws.push(start..samples.len());
        }
        let sits = situations(
            &samples,
            config.max_situations * config.draws(),
            config.samples.seed ^ 1,
        );
        // Candidates: a spread of situations' curves, plus the zero curve (myopic).
        let step = (sits.len() / config.max_candidates.max(1)).max(1);
        let mut candidates: Vec<Vec<f64>> = sits
            .iter()
            .step_by(step)
            .take(config.max_candidates.saturating_sub(1))
            .map(|t| curve_of(&samples, t))
            .collect();
        candidates.push(vec![0.0; grid.len()]);
        progress(&format!(
            "evaluating {} candidate prototypes on {} training situations ({} exact evaluations)",
            candidates.len(),
            sits.len(),
            candidates.len() * sits.len()
        ));
        let matrix = value_matrix(&model, &samples, &sits, &candidates);
        Training {
            model,
            samples,
            situations: sits,
            candidates,
            matrix,
            draws,
            config,
            seconds: start.elapsed().as_secs_f64(),
            estimators: Default::default(),
        }
    }

    /// `(remaining plan, r, exact V*)` samples for fitting estimators: every suffix of
    /// every sample plan at its likely and at random resource levels.
    pub fn value_samples(&self) -> Vec<(PlanSummary, Vec<Vec<usize>>, Vec<f64>)> {
        let grid = &self.model.grid;
        let mut out = Vec::new();
        for (si, s) in self.samples.iter().enumerate() {
            for j in 0..s.plan.len() {
                let summary = PlanSummary::new(&s.plan[j..]);
                let occ = &s.occupancy[j];
                let mut idx: Vec<usize> = (0..occ.len()).filter(|&r| occ[r] > 0.0).collect();
                idx.sort_by(|&a, &b| occ[b].total_cmp(&occ[a]));
                idx.truncate(32);
                // Deterministic spread of extra points over the whole grid.
                let n = grid.len();
                for t in 0..32usize {
                    idx.push((t * 7919 + si * 104_729 + j * 31) % n);
                }
                let pts = idx.iter().map(|&r| grid.unflat(r)).collect();
                let vals = idx.iter().map(|&r| s.v_star[j][r]).collect();
                out.push((summary, pts, vals));
            }
        }
        out
    }

    /// The estimator of `kind` (built once per training, then shared by every store).
    /// `Auto` is not an estimator; it gets the default one.
    pub fn estimator(&self, kind: EstimatorKind) -> Estimator {
        let slot = match kind {
            EstimatorKind::Lagrange | EstimatorKind::Auto => 0,
            EstimatorKind::Learned => 1,
            EstimatorKind::Curves => 2,
        };
        self.estimators[slot]
            .get_or_init(|| self.build_estimator(kind))
            .clone()
    }

    fn build_estimator(&self, kind: EstimatorKind) -> Estimator {
        match kind {
            EstimatorKind::Lagrange | EstimatorKind::Auto => {
                Estimator::Lagrange(LagrangeOc::build(&self.model))
            }
            EstimatorKind::Learned => {
                let data = self.value_samples();
                let it = data.iter().flat_map(|(s, pts, vals)| {
                    pts.iter()
                        .zip(vals)
                        .map(move |(p, &v)| (s, p.as_slice(), v))
                });
                Estimator::Learned(LearnedOc::fit(&self.model, it))
            }
            EstimatorKind::Curves => self.curves_with(self.config.curve_order),
        }
    }

    /// The `curves` estimator of this training with suffix order `order` (not cached:
    /// the validation sweep compares orders on one training).
    pub fn curves_with(&self, order: CurveOrder) -> Estimator {
        let cap = (self.draws.len() > 1 && self.config.shared_budget).then(|| {
            let lengths = self
                .samples
                .iter()
                .flat_map(|s| 1..=s.plan.len())
                .collect::<std::collections::BTreeSet<_>>()
                .len();
            one_draw_cap(self.model.grid.len(), lengths).div_ceil(self.draws.len())
        });
        let mut members: Vec<CurvesOc> = self
            .draws
            .iter()
            .map(|d| self.curves_of(d.clone(), order, cap))
            .collect();
        if members.len() == 1 {
            Estimator::Curves(members.remove(0))
        } else {
            Estimator::CurvesEnsemble(members)
        }
    }

    /// One `curves` estimator from the sample plans `plans` (plan indices stay global,
    /// so leave-one-plan-out scoring excludes the right curves in every member).
    fn curves_of(
        &self,
        plans: std::ops::Range<usize>,
        order: CurveOrder,
        cap: Option<usize>,
    ) -> CurvesOc {
        let summaries: Vec<Vec<PlanSummary>> = self.samples[plans.clone()]
            .iter()
            .map(|s| {
                (0..s.plan.len())
                    .map(|j| PlanSummary::new(&s.plan[j..]))
                    .collect()
            })
            .collect();
        let mut all: Vec<(usize, &PlanSummary, &[f64])> = self.samples[plans.clone()]
            .iter()
            .zip(&summaries)
            .enumerate()
            .flat_map(|(i, (s, sums))| {
                let i = plans.start + i;
                sums.iter()
                    .zip(&s.v_star)
                    .map(move |(p, v)| (i, p, v.as_slice()))
            })
            .collect();
        if order == CurveOrder::Spread {
            all = spread_order(&self.model, all);
        }
        if let Some(cap) = cap {
            let mut taken = std::collections::HashMap::<usize, usize>::new();
            all.retain(|(_, s, _)| {
                let t = taken.entry(s.len).or_default();
                *t += 1;
                *t <= cap
            });
        }
        CurvesOc::build(&self.model, all)
    }

    /// Value kept on the training situations when each start state takes the region
    /// `store.region_for_summary` picks (the estimator-driven choice), as a fraction of
    /// the exact value. Uses only the training plans.
    pub fn choice_kept(&self, store: &RegionStore, chosen: &[usize]) -> f64 {
        let grid = &self.model.grid;
        let mut offsets = Vec::with_capacity(self.situations.len());
        let mut at = 0usize;
        for t in &self.situations {
            offsets.push(at);
            at += t.customers.len();
        }
        let total: f64 = self
            .situations
            .par_iter()
            .zip(&offsets)
            .map(|(t, &off)| {
                let s = &self.samples[t.sample];
                let rest = PlanSummary::new(&s.plan[t.pos + 1..]);
                let vhat = store.estimator.prepare_excluding(&rest, Some(t.sample));
                t.customers
                    .iter()
                    .enumerate()
                    .map(|(ci, &(r, m))| {
                        let k =
                            store.region_for_prepared(t.activity, t.weight, &vhat, &grid.unflat(r))
                                as usize;
                        m * self.matrix.value[chosen[k.min(chosen.len() - 1)]][off + ci]
                    })
                    .sum::<f64>()
            })
            .sum();
        total / self.matrix.exact_objective().max(1e-300)
    }

    /// The store for `n` regions and estimator `kind`; `Auto` tries every estimator and
    /// keeps the one whose region choice keeps the most value on the training plans.
    pub fn store(&self, mission: &Mission, n: usize, kind: EstimatorKind) -> RegionStore {
        let start = Instant::now();
        let chosen = self.matrix.choose(n);
        let kept = self.matrix.objective(&chosen) / self.matrix.exact_objective().max(1e-300);
        let prototypes: Vec<Vec<f64>> =
            chosen.iter().map(|&c| self.candidates[c].clone()).collect();
        let tables = prototypes
            .iter()
            .map(|p| prototype_policies(&self.model, p))
            .collect();
        let mut store = RegionStore {
            format_version: super::STORE_FORMAT_VERSION,
            mission_hash: mission.model_hash(),
            grid: self.model.grid.clone(),
            qualities: mission.quality_levels,
            estimator: self.estimator(kind),
            prototypes,
            tables,
            module_counts: mission
                .activities
                .iter()
                .map(|a| a.levels.iter().map(|l| l.module_count()).collect())
                .collect(),
            probes: self.model.probes.clone(),
            training_value_kept: kept,
            training_choice_kept: 0.0,
            build_seconds: 0.0,
            choice: ChoiceRule::default(),
            prus: self.model.prus.clone(),
            distinct: Default::default(),
        };
        let kinds: Vec<EstimatorKind> = if kind == EstimatorKind::Auto {
            EstimatorKind::ALL.to_vec()
        } else {
            vec![kind]
        };
        let mut best: Option<(f64, Estimator)> = None;
        for k in kinds {
            store.estimator = self.estimator(k);
            let v = if n <= 1 {
                kept
            } else {
                self.choice_kept(&store, &chosen)
            };
            tracing::debug!("regions:{n}:{}: training choice keeps {v:.5}", k.name());
            if best.as_ref().is_none_or(|b| v > b.0) {
                best = Some((v, store.estimator.clone()));
            }
        }
        if let Some((v, e)) = best {
            store.training_choice_kept = v;
            store.estimator = e;
        }
        store.build_seconds = self.seconds + start.elapsed().as_secs_f64();
        store
    }
}

/// The plan entries after the current one, for estimators.
pub fn after(remaining: &[PlanEntry]) -> &[PlanEntry] {
    if remaining.is_empty() {
        remaining
    } else {
        &remaining[1..]
    }
}
