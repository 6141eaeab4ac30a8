//! Levels held as runs of equal values along r (`solve::steps`, one resource) must
//! give the dense kernel's values and decisions bit for bit: random one-resource
//! plans, each position solved twice from the same `V*(i + 1, ·)`, once as `rover
//! solve` does and once with every level through the dense kernel
//! (`Workspace::dense_only`). The brute-force suites (`solver_bruteforce.rs`,
//! `solver_factored.rs`) already run through the runs path wherever it applies.

mod solver_common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_model::{
    ActivityType, Grid, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource, Use,
};
use rover_solver::pru::discretise;
use rover_solver::solve::{solve_plan, solve_position_in, Workspace};
use solver_common::{assert_v0_is_brute_force, random_mission_shaped};

/// One resource of 60-1500 grid points (runs are tried from `steps::MIN_STATES`, 512,
/// on); modules either independent in quality and
/// cost (factored sums) or with rows drawn freely, some with zero-probability rows.
fn one_resource_mission(seed: u64) -> Mission {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let step = rng.gen_range(1..=2);
    let resources = vec![Resource {
        name: "time".into(),
        unit: "s".into(),
        initial: step * rng.gen_range(60..=1500),
        step,
    }];
    let nq = rng.gen_range(3..=7);
    let scale = rng.gen_range(5..=60);
    let distribution = |rng: &mut ChaCha8Rng, n: usize| -> Vec<f64> {
        let w: Vec<f64> = (0..n).map(|_| rng.gen_range(0.1..1.0)).collect();
        let t: f64 = w.iter().sum();
        w.iter().map(|x| x / t).collect()
    };
    let module = |rng: &mut ChaCha8Rng, name: String| -> Module {
        let independent = rng.gen_bool(0.6);
        let mut outcomes = Vec::new();
        for q in 0..nq {
            let from = QualityRange { lo: q, hi: q };
            if independent {
                let nqo = rng.gen_range(1..=3.min(nq));
                let nd = rng.gen_range(1..=4);
                let qs: Vec<usize> = (0..nqo).map(|_| rng.gen_range(0..nq)).collect();
                let uses: Vec<u64> = (0..nd)
                    .map(|d| (d as u64 + 1) * scale + rng.gen_range(0..scale))
                    .collect();
                let (a, b) = (distribution(rng, nqo), distribution(rng, nd));
                for (qo, pa) in qs.iter().zip(&a) {
                    for (u, pb) in uses.iter().zip(&b) {
                        outcomes.push(Outcome {
                            from,
                            q: *qo,
                            p: pa * pb,
                            use_: Use::new(&[*u]).expect("one resource"),
                        });
                    }
                }
            } else {
                let rows = rng.gen_range(1..=4);
                for p in distribution(rng, rows) {
                    outcomes.push(Outcome {
                        from,
                        q: rng.gen_range(0..nq),
                        p,
                        use_: Use::new(&[rng.gen_range(0..=5) * scale]).expect("one resource"),
                    });
                }
                if rng.gen_bool(0.15) {
                    outcomes.push(Outcome {
                        from,
                        q: rng.gen_range(0..nq),
                        p: 0.0,
                        use_: Use::new(&[rng.gen_range(0..=7) * scale]).expect("one resource"),
                    });
                }
            }
        }
        Module { name, outcomes }
    };
    let ntypes = rng.gen_range(1..=2);
    let activities = (0..ntypes)
        .map(|a| ActivityType {
            name: format!("act{a}"),
            reward: (0..nq)
                .map(|q| q as f64 * rng.gen_range(0.5..2.0))
                .collect(),
            levels: (0..rng.gen_range(1..=3))
                .map(|l| Level {
                    name: format!("level{l}"),
                    modules: (0..rng.gen_range(0..=4))
                        .map(|j| module(&mut rng, format!("m{a}-{l}-{j}")))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    Mission {
        name: format!("one-resource-{seed}"),
        quality_levels: nq,
        resources,
        activities,
        plan: (0..rng.gen_range(1..=4))
            .map(|_| PlanEntry {
                activity: rng.gen_range(0..ntypes),
                weight: [1.0, 0.5, 2.0][rng.gen_range(0..3)],
            })
            .collect(),
    }
}

/// Solve every position of `m` both ways from the same `V*(i + 1, ·)` and require
/// equal bits; returns (levels held as runs, levels solved).
fn compare_both_ways(seed: u64, m: &Mission) -> (usize, usize) {
    let grid = Grid::new(m);
    let prus = discretise(m, &grid);
    let mut next = vec![0.0; grid.len()];
    let (mut runs, mut levels) = (0, 0);
    for (i, entry) in m.plan.iter().enumerate().rev() {
        let pru = &prus[entry.activity];
        let mut ws = Workspace::default();
        let fast = solve_position_in(pru, &grid, entry.weight, &next, &mut ws);
        let dense = solve_position_in(
            pru,
            &grid,
            entry.weight,
            &next,
            &mut Workspace::dense_only(),
        );
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&fast.value0),
            bits(&dense.value0),
            "seed {seed}, position {i}: values"
        );
        assert!(
            fast.policy == dense.policy,
            "seed {seed}, position {i}: decisions"
        );
        runs += ws.run_levels();
        levels += pru.level_count();
        next = dense.value0;
    }
    (runs, levels)
}

#[test]
fn runs_give_the_dense_kernels_bits() {
    let (mut runs, mut levels) = (0, 0);
    for seed in 0..120 {
        let (r, l) = compare_both_ways(seed, &one_resource_mission(seed));
        runs += r;
        levels += l;
    }
    println!("{runs} of {levels} levels held as runs");
    // Both paths are taken: most levels as runs, some abandoned for the dense kernel.
    assert!(
        runs * 2 > levels,
        "only {runs} of {levels} levels held as runs"
    );
    assert!(
        runs < levels,
        "every level was held as runs: the fallback went untested"
    );
}

#[test]
fn runs_give_the_dense_kernels_bits_on_the_shared_generator() {
    let mut runs = 0;
    for seed in 0..80 {
        let m = random_mission_shaped(9000 + seed, seed % 2 == 0);
        if m.resources.len() == 1 {
            runs += compare_both_ways(seed, &m).0;
        }
    }
    println!("{runs} levels held as runs");
    assert!(runs > 10, "only {runs} levels held as runs");
}

#[test]
fn runs_match_brute_force() {
    for seed in 0..30 {
        let m = one_resource_mission(700 + seed);
        let grid = Grid::new(&m);
        let v0 = solve_plan(&m, &grid).v_star.swap_remove(0);
        let r0 = grid.point(&m.initial());
        assert_v0_is_brute_force(seed, &m, &v0, |r| r[0] % 5 == 0 || *r == r0);
    }
}
