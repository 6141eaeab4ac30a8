//! Training data, offline: random plans drawn from the mission's activity types (never
//! the mission's own plan), each solved exactly. One solve of a plan of length L gives
//! the exact value-to-go of all its L suffixes, so the samples are cheap.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use rover_model::{Mission, PlanEntry};

use super::occupancy::forward;
use crate::estimator::TypeModel;
use crate::solve::solve_plan_with;

/// Most training plans of one draw (the budget binds first on grids above ~4,000 points).
pub const MAX_PLANS: usize = 1024;

/// How much training data to make.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct SampleConfig {
    /// Random plans to solve.
    pub plans: usize,
    pub min_len: usize,
    pub max_len: usize,
    pub seed: u64,
    /// Every `mixed`-th plan draws its activity types from a random mix (type shares
    /// from a flat Dirichlet) instead of uniformly; 0 = all uniform. See [`random_plan`].
    #[serde(default)]
    pub mixed: usize,
}

impl SampleConfig {
    /// A budget of about 4e7 state backups (400 activity solves on a 10^5-point grid,
    /// more on small grids: the estimators that learn from samples need many suffixes
    /// of every length), at least 6 plans, with plan lengths around the mission's so the
    /// suffixes cover every remaining length it can have.
    ///
    /// At most [`MAX_PLANS`]: on the validation family (`region::family`) the `curves`
    /// estimator's misses on small grids are sparse neighbours (a remaining plan of 5
    /// entries of 6 types has few training suffixes near it), and the budget allows far
    /// more than the former cap of 192 there.
    pub fn for_mission(mission: &Mission) -> SampleConfig {
        let n = mission.plan.len().max(1);
        let max_len = (n + n / 2).max(8);
        let min_len = (n / 2).max(1);
        let mean = (min_len + max_len) / 2;
        let states = rover_model::Grid::new(mission).len().max(1);
        SampleConfig {
            plans: (40_000_000 / (mean.max(1) * states)).clamp(6, MAX_PLANS),
            min_len,
            max_len,
            seed: 0x5eed_0f0c,
            mixed: 2,
        }
    }
}

/// A solved random plan.
#[derive(Debug, Clone)]
pub struct SamplePlan {
    pub plan: Vec<PlanEntry>,
    /// `v_star[j][r]`, `j in 0..=len`.
    pub v_star: Vec<Vec<f64>>,
    /// `occupancy[j][r]`: distribution of the resources at the start of position `j`
    /// under the optimal policy from the mission's `r0`.
    pub occupancy: Vec<Vec<f64>>,
}

/// The weights the random plans use: the mission's plan weights (the scale the
/// operators work at) jittered by up to 25 % either way, so the library does not
/// depend on the exact weights of today's plan.
fn draw_weight(rng: &mut ChaCha8Rng, base: &[f64]) -> f64 {
    let b = if base.is_empty() {
        1.0
    } else {
        base[rng.gen_range(0..base.len())]
    };
    b * (rng.gen_range(-0.223f64..0.223)).exp()
}

/// A random plan of `len` entries. Uniform types give compositions that concentrate
/// around equal shares as plans grow, so a real plan with a lopsided mix (half of it one
/// type, say) would have no training suffix near it and the `curves` estimator would
/// average curves that all differ from it the same way. With `mixed`, the type shares
/// are first drawn from a flat Dirichlet (normalised Exp(1) draws), so the training
/// suffixes cover the whole simplex of mixes.
pub fn random_plan(
    rng: &mut ChaCha8Rng,
    types: usize,
    len: usize,
    weights: &[f64],
    mixed: bool,
) -> Vec<PlanEntry> {
    let shares: Option<Vec<f64>> = (mixed && types > 1).then(|| {
        let g: Vec<f64> = (0..types).map(|_| -(1.0 - rng.gen::<f64>()).ln()).collect();
        let total: f64 = g.iter().sum();
        g.iter().map(|x| x / total).collect()
    });
    (0..len)
        .map(|_| {
            let activity = match &shares {
                Some(p) => {
                    let mut u = rng.gen::<f64>();
                    let mut a = types - 1;
                    for (i, &x) in p.iter().enumerate() {
                        if u < x {
                            a = i;
                            break;
                        }
                        u -= x;
                    }
                    a
                }
                None => rng.gen_range(0..types),
            };
            PlanEntry {
                activity,
                weight: draw_weight(rng, weights),
            }
        })
        .collect()
}

pub fn sample_plans(mission: &Mission, model: &TypeModel, cfg: &SampleConfig) -> Vec<SamplePlan> {
    let mut weights: Vec<f64> = mission.plan.iter().map(|e| e.weight).collect();
    weights.sort_by(f64::total_cmp);
    weights.dedup();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let plans: Vec<Vec<PlanEntry>> = (0..cfg.plans)
        .map(|i| {
            let len = rng.gen_range(cfg.min_len..=cfg.max_len.max(cfg.min_len));
            let mixed = cfg.mixed > 0 && i % cfg.mixed == cfg.mixed - 1;
            random_plan(&mut rng, model.types(), len, &weights, mixed)
        })
        .collect();
    plans
        .into_par_iter()
        .map(|plan| solve_sample(mission, model, plan))
        .collect()
}

pub fn solve_sample(mission: &Mission, model: &TypeModel, plan: Vec<PlanEntry>) -> SamplePlan {
    let grid = &model.grid;
    let mut m = mission.clone();
    m.plan = plan;
    let sol = solve_plan_with(&m, &model.prus, grid);
    let mut occ = vec![0.0; grid.len()];
    occ[grid.flat(&grid.point(&mission.initial()))] = 1.0;
    let mut occupancy = vec![occ];
    for (j, e) in m.plan.iter().enumerate() {
        let next = forward(
            &model.prus[e.activity],
            grid,
            &sol.policies[j],
            &occupancy[j],
        );
        occupancy.push(next);
    }
    SamplePlan {
        plan: m.plan,
        v_star: sol.v_star,
        occupancy,
    }
}
