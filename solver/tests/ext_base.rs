//! With no extension the extended solver is the base model: its values equal
//! `solve_plan`'s at every plan position and start vector, and the base optimal
//! policy run through the extended evaluator keeps its value.

mod ext_common;

use ext_common::{close, random_mission, rng};
use rover_model::mission::Extensions;
use rover_model::Grid;
use rover_solver::extended::{evaluate, solve, BaseInExt};
use rover_solver::solve::solve_plan;

#[test]
fn no_extension_gives_the_base_solver_values() {
    let mut checked = 0;
    for seed in 0..300 {
        let mut g = rng(seed);
        let m = random_mission(&mut g, seed % 2 == 0);
        let ext = Extensions::none(&m);
        let grid = Grid::new(&m);
        let base = solve_plan(&m, &grid);
        let sol = solve(&m, &ext).expect("solvable");
        assert_eq!(sol.grid.dims, grid.dims, "seed {seed}");
        for i in 0..=m.plan.len() {
            for r in 0..grid.len() {
                let (got, want) = (sol.v_star[i][r], base.v_star[i][r]);
                assert!(
                    close(got, want, 1e-9),
                    "seed {seed}: V*({i}, {r}) = {got}, base {want}"
                );
                checked += 1;
            }
        }
        let c = BaseInExt {
            base: &base,
            base_grid: &grid,
            ext_grid: &sol.grid,
        };
        let v = evaluate(&m, &ext, &c).expect("evaluable");
        assert!(
            close(v, sol.value, 1e-9),
            "seed {seed}: base policy {v} != optimum {}",
            sol.value
        );
    }
    assert!(checked > 1000);
}

#[test]
fn mismatched_extensions_are_an_error_not_a_panic() {
    let mut g = rng(7);
    let m = random_mission(&mut g, false);
    let mut ext = Extensions::none(&m);
    ext.capacity.push(3);
    assert!(solve(&m, &ext).is_err());
    let mut ext = Extensions::none(&m);
    ext.capacity[0] = m.resources[0].initial.saturating_sub(1);
    if m.resources[0].initial > 0 {
        assert!(solve(&m, &ext).is_err());
    }
}
