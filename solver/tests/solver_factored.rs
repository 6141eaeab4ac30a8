//! Modules whose output quality and resource use are independent (the paper's model:
//! a quality distribution and a duration distribution): the solver sums them as a
//! mixed row shifted over the costs (`solve::factor`). Random missions of that shape,
//! on short grids of several resources and on long lines, must give the brute-force
//! recursion's values and the plain (unfactored) explicit-MDP solve's policy values.

mod solver_common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_model::{
    ActivityType, Grid, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource, Use,
};
use rover_solver::pru::discretise;
use rover_solver::solve::solve_plan;
use solver_common::assert_v0_is_brute_force;

/// A random mission whose modules draw, for each input quality, 2-4 output qualities
/// and 2-4 costs independently: `p = a(q') b(d)` for every pair.
fn independent_mission(seed: u64, long: bool) -> Mission {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nres = rng.gen_range(1..=2);
    let mut resources: Vec<Resource> = (0..nres)
        .map(|k| Resource {
            name: format!("res{k}"),
            unit: "u".into(),
            initial: rng.gen_range(3..=9),
            step: 1,
        })
        .collect();
    let scale = if long {
        resources[nres - 1].initial = rng.gen_range(200..=900);
        40
    } else {
        1
    };
    let nq = rng.gen_range(3..=6);
    let distribution = |rng: &mut ChaCha8Rng, n: usize| -> Vec<f64> {
        let w: Vec<f64> = (0..n).map(|_| rng.gen_range(0.1..1.0)).collect();
        let t: f64 = w.iter().sum();
        w.iter().map(|x| x / t).collect()
    };
    let levels = (0..rng.gen_range(2..=3))
        .map(|l| Level {
            name: format!("level{l}"),
            modules: (0..rng.gen_range(1..=3))
                .map(|j| {
                    let mut outcomes = Vec::new();
                    for q in 0..nq {
                        let from = QualityRange { lo: q, hi: q };
                        let mut qs: Vec<usize> = (0..nq).collect();
                        let nqo = rng.gen_range(2..=4.min(nq));
                        for i in 0..nqo {
                            let k = rng.gen_range(i..nq);
                            qs.swap(i, k);
                        }
                        let nd = rng.gen_range(2..=4);
                        // Distinct costs: the innermost resource's use grows by row.
                        let uses: Vec<Use> = (0..nd)
                            .map(|d| {
                                (0..nres)
                                    .map(|k| {
                                        if k == nres - 1 {
                                            (d as u64 + 1) * scale
                                                + rng.gen_range(0..scale.max(2) / 2)
                                        } else {
                                            rng.gen_range(0..=2)
                                        }
                                    })
                                    .collect()
                            })
                            .collect();
                        let (a, b) = (distribution(&mut rng, nqo), distribution(&mut rng, nd));
                        for (qo, pa) in qs[..nqo].iter().zip(&a) {
                            for (u, pb) in uses.iter().zip(&b) {
                                outcomes.push(Outcome {
                                    from,
                                    q: *qo,
                                    p: pa * pb,
                                    use_: *u,
                                });
                            }
                        }
                    }
                    Module {
                        name: format!("m{l}-{j}"),
                        outcomes,
                    }
                })
                .collect(),
        })
        .collect();
    Mission {
        name: format!("independent-{seed}"),
        quality_levels: nq,
        resources,
        activities: vec![ActivityType {
            name: "act".into(),
            reward: (0..nq).map(|_| rng.gen_range(0.0..10.0)).collect(),
            levels,
        }],
        plan: (0..rng.gen_range(1..=3))
            .map(|_| PlanEntry {
                activity: 0,
                weight: [1.0, 0.5, 2.0][rng.gen_range(0..3)],
            })
            .collect(),
    }
}

/// Branches of the non-last levels that the solver sums factored, over all reachable
/// rows (the last level sums over distinct costs instead).
fn factored_branches(m: &Mission, grid: &Grid) -> usize {
    let prus = discretise(m, grid);
    let pru = &prus[0];
    let last = pru.levels.len() - 1;
    pru.levels[..last]
        .iter()
        .enumerate()
        .flat_map(|(l, level)| {
            level.modules.iter().skip(1).flat_map(move |md| {
                (0..pru.qualities)
                    .filter(move |&q| pru.reachable[l][q])
                    .map(move |q| &md.branches[q])
            })
        })
        .filter(|b| b.factors.is_some())
        .count()
}

#[test]
fn factored_sums_match_brute_force() {
    let mut factored = 0;
    for seed in 0..40 {
        let m = independent_mission(seed, false);
        let grid = Grid::new(&m);
        factored += factored_branches(&m, &grid);
        assert_v0_is_brute_force(seed, &m, &solve_plan(&m, &grid).v_star[0], |_| true);
    }
    assert!(factored > 20, "only {factored} branches factored");
}

#[test]
fn factored_sums_match_brute_force_on_long_lines() {
    let mut with_factors = 0;
    for seed in 0..12 {
        let m = independent_mission(500 + seed, true);
        let grid = Grid::new(&m);
        if factored_branches(&m, &grid) > 0 {
            with_factors += 1;
        }
        let v0 = solve_plan(&m, &grid).v_star.swap_remove(0);
        let r0 = grid.point(&m.initial());
        // Every seventh point along the long line, and the initial one.
        assert_v0_is_brute_force(seed, &m, &v0, |r| r[r.len() - 1] % 7 == 0 || *r == r0);
    }
    assert!(
        with_factors >= 6,
        "only {with_factors} of 12 missions had a factored sum"
    );
}
