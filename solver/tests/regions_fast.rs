//! The fast region controller (regions whose policy for an activity type is the same
//! table are evaluated once) picks exactly the regions of the reference construction
//! that evaluates every region at every plan position, so exact values do not change.

use rover_model::Grid;
use rover_solver::evaluate::evaluate_plan;
use rover_solver::region::heldout::random_tight_mission;
use rover_solver::region::{training_for, RegionController, DEFAULT_ESTIMATOR};

#[test]
fn folded_region_controller_matches_the_reference_keys_and_values() {
    for (seed, len) in [(5003u64, 9usize), (5011, 12)] {
        let m = random_tight_mission(seed, len);
        let grid = Grid::new(&m);
        let training = training_for(&m, &grid);
        for n in [4usize, 16] {
            let fast = RegionController::new(training.store(&m, n, DEFAULT_ESTIMATOR), &m);
            let reference =
                RegionController::new_reference(training.store(&m, n, DEFAULT_ESTIMATOR), &m);
            assert_eq!(fast.keys(), reference.keys(), "seed {seed} regions:{n}");
            let (a, b) = (
                evaluate_plan(&m, &grid, &fast),
                evaluate_plan(&m, &grid, &reference),
            );
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "seed {seed} regions:{n}: {a} vs {b}"
            );
        }
    }
}
