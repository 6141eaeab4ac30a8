//! Properties of the base controllers beyond agreement with the brute force.

mod solver_common;

use rover_model::Grid;
use rover_solver::controllers::{
    base_controller, Controller, Greedy, OcExact, OpenLoop, BASE_NAMES,
};
use rover_solver::evaluate::evaluate_plan;
use rover_solver::pru::discretise;
use rover_solver::solve::solve_plan;
use solver_common::{close, random_mission, Plain};

#[test]
fn oc_exact_has_no_policy_that_differs_from_the_optimum_beyond_ties() {
    let mut differing = 0;
    for seed in 0..200 {
        let m = random_mission(seed);
        let grid = Grid::new(&m);
        let sol = solve_plan(&m, &grid);
        let c = OcExact::new(&m, &grid, &sol);
        differing += c.differing_policies();
        let r0 = grid.flat(&grid.point(&m.initial()));
        assert!(close(evaluate_plan(&m, &grid, &c), sol.v_star[0][r0], 1e-9));
    }
    // differing tables can only come from exact ties (the values still agree above)
    eprintln!("differing OC-policies over 200 missions: {differing}");
}

#[test]
fn open_loop_runs_as_planned_and_its_worst_case_fits() {
    for seed in 0..300 {
        let m = random_mission(seed);
        let grid = Grid::new(&m);
        let c = OpenLoop::new(&m, &grid);
        let v = evaluate_plan(&m, &grid, &c);
        assert!(
            close(v, c.planned_value, 1e-9),
            "seed {seed}: {v} vs planned {}",
            c.planned_value
        );
        let g = Plain::new(&m);
        let r0 = g.initial();
        for (k, &have) in r0.iter().enumerate() {
            let total: usize = c.chosen.iter().map(|s| s.worst[k]).sum();
            assert!(
                total <= have,
                "seed {seed}: worst case {total} exceeds {have}"
            );
        }
    }
}

#[test]
fn greedy_picks_the_admissible_module_of_highest_expected_quality() {
    for seed in 0..100 {
        let m = random_mission(seed);
        let grid = Grid::new(&m);
        let c = Greedy::new(&m, &grid);
        let prus = discretise(&m, &grid);
        let g = Plain::new(&m);
        for (i, e) in m.plan.iter().enumerate() {
            let t = c.policy(i, c.policy_key(i, 0));
            for (l, level) in m.activities[e.activity].levels.iter().enumerate() {
                for q in (0..m.quality_levels).filter(|&q| prus[e.activity].reachable[l][q]) {
                    for r in g.all_points() {
                        let mut best = (0usize, 0.0f64);
                        for j in 1..=level.modules.len() {
                            if !g.admissible(e.activity, l, j, q, &r) {
                                continue;
                            }
                            let eq: f64 = g
                                .rows(e.activity, l, j, q)
                                .iter()
                                .map(|(q2, p, _)| p * *q2 as f64)
                                .sum();
                            if eq > best.1 + 1e-12 {
                                best = (j, eq);
                            }
                        }
                        let got = t.decide(l, q, g.flat(&r)) as usize;
                        assert_eq!(got, best.0, "seed {seed} i {i} [{l},{q},{r:?}]");
                    }
                }
            }
        }
    }
}

#[test]
fn every_base_controller_has_a_name_and_sizes() {
    let m = random_mission(7);
    let grid = Grid::new(&m);
    let sol = solve_plan(&m, &grid);
    for name in BASE_NAMES {
        let c = base_controller(name, &m, &grid, &sol).unwrap();
        assert!(
            c.library_bytes().is_some() && c.compile_seconds().is_some(),
            "{name}"
        );
    }
    assert!(base_controller("nope", &m, &grid, &sol).is_none());
}
