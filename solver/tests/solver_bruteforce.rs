//! `solve_plan` and `evaluate_plan` against an independent brute-force recursion on
//! hundreds of random small missions (1-3 resources, steps above 1, quality-dependent
//! rows), at every start vector.

mod solver_common;

use rover_model::Grid;
use rover_solver::controllers::{base_controller, Controller, BASE_NAMES};
use rover_solver::evaluate::{evaluate_plan, evaluate_plan_values};
use rover_solver::solve::solve_plan;
use solver_common::{assert_v0_is_brute_force, close, random_mission, Brute, BruteEval};

const MISSIONS: u64 = 300;

#[test]
fn solve_matches_brute_force_at_every_start_vector() {
    let mut checked = 0;
    for seed in 0..MISSIONS {
        let m = random_mission(seed);
        let grid = Grid::new(&m);
        let sol = solve_plan(&m, &grid);
        let mut bf = Brute::new(&m);
        let points = bf.g.all_points();
        for i in 0..=m.plan.len() {
            for r in &points {
                let want = bf.plan_value(i, r);
                let got = sol.v_star[i][bf.g.flat(r)];
                assert!(
                    close(got, want, 1e-9),
                    "seed {seed}: V*({i}, {r:?}) = {got}, brute force {want}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 1000);
}

fn check_controller(
    seed: u64,
    name: &str,
    c: &dyn Controller,
    m: &rover_model::Mission,
    grid: &Grid,
) -> f64 {
    let mut bf = BruteEval::new(
        m,
        |i, k, l, q, r| c.policy(i, k).decide(l, q, r),
        |i, r| c.policy_key(i, r),
    );
    let values = evaluate_plan_values(m, grid, c);
    for r in bf.g.all_points() {
        let want = bf.plan_value(0, &r);
        let got = values[0][bf.g.flat(&r)];
        assert!(
            close(got, want, 1e-9),
            "seed {seed}: {name} from {r:?} = {got}, brute force {want}"
        );
    }
    let v = evaluate_plan(m, grid, c);
    let r0 = bf.g.initial();
    assert!(close(v, bf.plan_value(0, &r0), 1e-9));
    v
}

#[test]
fn evaluate_matches_brute_force_for_every_controller() {
    for seed in 0..MISSIONS {
        let m = random_mission(seed);
        let grid = Grid::new(&m);
        let sol = solve_plan(&m, &grid);
        let r0 = grid.flat(&grid.point(&m.initial()));
        let optimum = sol.v_star[0][r0];
        for name in BASE_NAMES {
            let c = base_controller(name, &m, &grid, &sol).expect("base controller");
            let v = check_controller(seed, name, c.as_ref(), &m, &grid);
            assert!(
                v <= optimum + 1e-9 * optimum.abs().max(1.0),
                "seed {seed}: {name} = {v} above the optimum {optimum}"
            );
            if name == "optimal" || name == "oc-exact" {
                assert!(
                    close(v, optimum, 1e-9),
                    "seed {seed}: {name} = {v} != optimum {optimum}"
                );
            }
        }
    }
}

#[test]
fn evaluating_the_optimal_policy_reproduces_v_star_everywhere() {
    for seed in 0..MISSIONS {
        let m = random_mission(seed);
        let grid = Grid::new(&m);
        let sol = solve_plan(&m, &grid);
        let c = base_controller("optimal", &m, &grid, &sol).unwrap();
        let values = evaluate_plan_values(&m, &grid, c.as_ref());
        for (i, (a, b)) in values.iter().zip(&sol.v_star).enumerate() {
            for (r, (x, y)) in a.iter().zip(b).enumerate() {
                assert!(
                    close(*x, *y, 1e-9),
                    "seed {seed}: position {i} r {r}: {x} vs {y}"
                );
            }
        }
    }
}

/// Long innermost lines: the 64-state vector blocks and partial blocks of the kernel.
#[test]
fn solve_and_evaluate_match_brute_force_on_long_lines() {
    for seed in 0..60 {
        let m = solver_common::random_mission_shaped(1000 + seed, true);
        let grid = Grid::new(&m);
        assert!(*grid.dims.last().unwrap() >= 100);
        let sol = solve_plan(&m, &grid);
        assert_v0_is_brute_force(seed, &m, &sol.v_star[0], |_| true);
        let optimum = sol.v_star[0][grid.flat(&grid.point(&m.initial()))];
        for name in ["optimal", "myopic", "greedy", "open-loop"] {
            let c = base_controller(name, &m, &grid, &sol).unwrap();
            let v = check_controller(seed, name, c.as_ref(), &m, &grid);
            assert!(v <= optimum + 1e-9 * optimum.abs().max(1.0));
        }
    }
}
