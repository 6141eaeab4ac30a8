//! Sharing the estimators' grids between the `regions:N:E` controllers of one
//! comparison table (`rover_solver::evaluate::share_estimates`) must not change a
//! single bit: the same keys at every position and start state, the same exact values.

use rover_model::Grid;
use rover_solver::estimator::EstimatorKind;
use rover_solver::evaluate::{evaluate_plan, share_estimates};
use rover_solver::region::heldout::random_tight_mission;
use rover_solver::region::{training_for, RegionController};

#[test]
fn shared_grids_give_the_same_keys_and_bit_identical_values() {
    for (seed, len) in [(7001u64, 8usize), (7013, 11)] {
        let m = random_tight_mission(seed, len);
        let grid = Grid::new(&m);
        let training = training_for(&m, &grid);
        for kind in EstimatorKind::ALL {
            // Reference: every controller computes its own grids.
            let alone: Vec<(Vec<Vec<u32>>, f64)> = [2usize, 4, 8]
                .iter()
                .map(|&n| {
                    let c = RegionController::new(training.store(&m, n, kind), &m);
                    let v = evaluate_plan(&m, &grid, &c);
                    (c.keys().to_vec(), v)
                })
                .collect();
            let scope = share_estimates();
            for (&n, (keys, v)) in [2usize, 4, 8].iter().zip(&alone) {
                let c = RegionController::new(training.store(&m, n, kind), &m);
                assert_eq!(
                    c.keys(),
                    &keys[..],
                    "seed {seed} regions:{n}:{}",
                    kind.name()
                );
                let shared = evaluate_plan(&m, &grid, &c);
                assert_eq!(
                    shared.to_bits(),
                    v.to_bits(),
                    "seed {seed} regions:{n}:{}: {shared} vs {v}",
                    kind.name()
                );
            }
            // The second and third controllers took every position's grid from the
            // first: sharing really happened (the test would pass vacuously otherwise).
            assert!(
                scope.hits() >= 2 * (len - 1),
                "seed {seed} {}: only {} grids shared",
                kind.name(),
                scope.hits()
            );
        }
    }
}
