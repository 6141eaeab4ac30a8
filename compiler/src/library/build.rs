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
    CurvesOc, Estimator, EstimatorKind, LagrangeOc, LearnedOc, PlanSummary, TypeModel,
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
        }
    }
}

/// Everything the prototypes and the learned estimator are fitted on.
pub struct Training {
    pub model: TypeModel,
    pub samples: Vec<SamplePlan>,
    pub situations: Vec<Situation>,
    pub candidates: Vec<Vec<f64>>,
    pub matrix: ValueMatrix,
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
        let samples = sample_plans(mission, &model, &config.samples);
        let sits = situations(&samples, config.max_situations, config.samples.seed ^ 1);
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
            EstimatorKind::Curves => {
                let summaries: Vec<Vec<PlanSummary>> = self
                    .samples
                    .iter()
                    .map(|s| {
                        (0..s.plan.len())
                            .map(|j| PlanSummary::new(&s.plan[j..]))
                            .collect()
                    })
                    .collect();
                let it =
                    self.samples
                        .iter()
                        .zip(&summaries)
                        .enumerate()
                        .flat_map(|(i, (s, sums))| {
                            sums.iter()
                                .zip(&s.v_star)
                                .map(move |(p, v)| (i, p, v.as_slice()))
                        });
                Estimator::Curves(CurvesOc::build(&self.model, it))
            }
        }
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
            if best.as_ref().map_or(true, |b| v > b.0) {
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
