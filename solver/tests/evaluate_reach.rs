//! `evaluate_plan` evaluates only the start states a controller can meet from the
//! initial resources; the value must be bit-identical to the full backward pass over
//! every start state (`evaluate_plan_values`), for every base controller on random
//! missions and for region controllers on random tight missions.

mod solver_common;

use rover_model::{Grid, Mission};
use rover_solver::controllers::{base_controller, Controller, BASE_NAMES};
use rover_solver::evaluate::{evaluate_plan, evaluate_plan_values, reachable_starts};
use rover_solver::pru::discretise;
use rover_solver::region::heldout::random_tight_mission;
use rover_solver::region::{training_for, RegionController, DEFAULT_ESTIMATOR};
use rover_solver::solve::solve_plan;
use solver_common::random_mission_shaped;

/// Compares both evaluations; returns (reachable, all) start states over the plan.
fn check(m: &Mission, grid: &Grid, c: &dyn Controller, what: &str) -> (usize, usize) {
    let r0 = grid.flat(&grid.point(&m.initial()));
    let full = evaluate_plan_values(m, grid, c)[0][r0];
    let restricted = evaluate_plan(m, grid, c);
    assert_eq!(
        restricted.to_bits(),
        full.to_bits(),
        "{what}: restricted {restricted} vs full {full}"
    );
    let reach = reachable_starts(m, grid, &discretise(m, grid), c);
    assert!(reach[0][r0], "{what}: the initial state is a start");
    let n = m.plan.len();
    let count = reach[..n].iter().flatten().filter(|&&x| x).count();
    (count, n * grid.len())
}

#[test]
fn restricted_evaluation_equals_the_full_one_for_base_controllers() {
    let (mut reached, mut all) = (0, 0);
    for seed in 0..160u64 {
        let m = random_mission_shaped(9000 + seed, seed % 3 == 0);
        let grid = Grid::new(&m);
        let plan = solve_plan(&m, &grid);
        for name in BASE_NAMES {
            let c = base_controller(name, &m, &grid, &plan).expect("base controller");
            let (a, b) = check(&m, &grid, c.as_ref(), &format!("seed {seed} {name}"));
            reached += a;
            all += b;
        }
    }
    // The restriction must actually leave states out, or the test shows nothing.
    assert!(
        reached < all / 2,
        "{reached} of {all} start states reachable"
    );
}

#[test]
fn restricted_evaluation_equals_the_full_one_for_region_controllers() {
    for (seed, len) in [(5003u64, 9usize), (5011, 12)] {
        let m = random_tight_mission(seed, len);
        let grid = Grid::new(&m);
        let training = training_for(&m, &grid);
        for n in [4usize, 16] {
            let c = RegionController::new(training.store(&m, n, DEFAULT_ESTIMATOR), &m);
            let (reached, all) = check(&m, &grid, &c, &format!("seed {seed} regions:{n}"));
            assert!(
                reached < all,
                "seed {seed} regions:{n}: every state reachable"
            );
        }
    }
}
