//! Random resource-tight missions for held-out checks of the region controllers
//! ("held-out resource-tight missions of 8 to 20 activities where myopic
//! control loses 3 to 40 %"). The generator knows nothing about the region compiler;
//! callers measure the myopic loss themselves and keep the missions in the band.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_model::{
    ActivityType, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource, Use,
};

const Q: usize = 4;

fn module(rng: &mut ChaCha8Rng, k: usize, tier: usize, first_level: bool) -> Module {
    let mut outcomes = Vec::new();
    let ranges: &[(usize, usize)] = if first_level {
        &[(0, 3)]
    } else {
        &[(0, 1), (2, 3)]
    };
    for &(lo, hi) in ranges {
        let bonus = usize::from(lo >= 2);
        let good = (tier + bonus).min(Q - 1);
        let bad = tier.saturating_sub(1) + bonus.min(1) * usize::from(tier > 1);
        let p = rng.gen_range(0.5..0.9);
        // The good outcome is the cheaper one half of the time: uncertainty in both
        // quality and consumption, as in the paper's module descriptors.
        let base: Use = (0..k)
            .map(|_| rng.gen_range(tier as u64..=2 * tier as u64 + 1))
            .collect();
        let extra: Use = base
            .iter()
            .map(|&b| b + rng.gen_range(1..=tier as u64 + 2))
            .collect();
        let (ug, ub) = if rng.gen_bool(0.5) {
            (base, extra)
        } else {
            (extra, base)
        };
        outcomes.push(Outcome {
            from: QualityRange { lo, hi },
            q: good,
            p,
            use_: ug,
        });
        outcomes.push(Outcome {
            from: QualityRange { lo, hi },
            q: bad.min(Q - 1),
            p: 1.0 - p,
            use_: ub,
        });
    }
    Module {
        name: format!("tier{tier}"),
        outcomes,
    }
}

fn activity(rng: &mut ChaCha8Rng, k: usize, idx: usize) -> ActivityType {
    let levels = rng.gen_range(2..=3);
    let scale = rng.gen_range(1.0..6.0);
    let reward = vec![
        0.0,
        scale,
        scale * rng.gen_range(2.0..3.0),
        scale * rng.gen_range(3.5..6.0),
    ];
    ActivityType {
        name: format!("act{idx}"),
        reward,
        levels: (0..levels)
            .map(|l| {
                let n = rng.gen_range(1..=3);
                let mut tiers: Vec<usize> = (1..=3).collect();
                while tiers.len() > n {
                    let i = rng.gen_range(0..tiers.len());
                    tiers.remove(i);
                }
                Level {
                    name: format!("level{l}"),
                    modules: tiers.iter().map(|&t| module(rng, k, t, l == 0)).collect(),
                }
            })
            .collect(),
    }
}

/// Worst-case use of resource `r` by the most expensive module path of `a`.
fn heavy_use(a: &ActivityType, r: usize) -> u64 {
    a.levels
        .iter()
        .map(|l| {
            l.modules
                .iter()
                .flat_map(|m| m.outcomes.iter().map(|o| o.use_[r]))
                .max()
                .unwrap_or(0)
        })
        .sum()
}

/// A random tight mission with `n` plan entries (seeded, deterministic).
pub fn random_tight_mission(seed: u64, n: usize) -> Mission {
    random_tight_mission_on(seed, n, None)
}

/// [`random_tight_mission`] with two resources on a grid of about `cells` points per
/// resource (the held-out missions use at most 36) and a lopsided plan (one type drawn
/// for about half of the entries): grids and plans of the size of the long benchmark
/// mission (tight-long, 101 x 61), for validation sets that the shipped missions are
/// not part of (`regions_choice_sweep`).
pub fn random_fine_tight_mission(seed: u64, n: usize, cells: u64) -> Mission {
    random_tight_mission_on(seed, n, Some(cells.max(2)))
}

fn random_tight_mission_on(seed: u64, n: usize, fine: Option<u64>) -> Mission {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let k = rng.gen_range(1..=2);
    let k = if fine.is_some() { 2 } else { k };
    let types = rng.gen_range(2..=3);
    let activities: Vec<ActivityType> = (0..types).map(|i| activity(&mut rng, k, i)).collect();
    // The fine (validation) missions draw a lopsided type mix: one type takes half
    // the plan, as real plans often do; the held-out ones stay uniform.
    let major = if fine.is_some() {
        rng.gen_range(0..types)
    } else {
        0
    };
    let plan: Vec<PlanEntry> = (0..n)
        .map(|_| PlanEntry {
            activity: if fine.is_some() && rng.gen_bool(0.5) {
                major
            } else {
                rng.gen_range(0..types)
            },
            weight: [1.0, 1.0, 1.5, 2.0][rng.gen_range(0..4)],
        })
        .collect();
    let tight = rng.gen_range(0.3..0.6);
    let resources = (0..k)
        .map(|r| {
            let demand: u64 = plan
                .iter()
                .map(|e| heavy_use(&activities[e.activity], r))
                .sum();
            let initial = ((demand as f64 * tight) as u64).max(4);
            // Keep the grid small enough for tests: at most ~120 points (1 resource)
            // or ~36 per resource (2 resources).
            let cap = fine.unwrap_or(if k == 1 { 120 } else { 36 });
            let step = initial.div_ceil(cap).max(1);
            Resource {
                name: format!("res{r}"),
                unit: "u".into(),
                initial,
                step,
            }
        })
        .collect();
    Mission {
        name: format!("heldout-{seed}"),
        quality_levels: Q,
        resources,
        activities,
        plan,
    }
}
