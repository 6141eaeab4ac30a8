//! The baseline (no SIMD, no FMA) kernels: `ROVER_NO_SIMD` makes the solver skip the
//! AVX-512/AVX2 versions; it must agree with the brute force all the same. One test
//! per binary so the variable is set before the kernels pick their instruction set.

mod solver_common;

use rover_model::Grid;
use rover_solver::solve::{isa_name, solve_plan};
use solver_common::{close, random_mission_shaped, Brute};

#[test]
fn baseline_kernels_match_brute_force() {
    std::env::set_var("ROVER_NO_SIMD", "1");
    for seed in 0..80 {
        let m = random_mission_shaped(seed, seed % 2 == 0);
        let grid = Grid::new(&m);
        let sol = solve_plan(&m, &grid);
        let mut bf = Brute::new(&m);
        for r in bf.g.all_points() {
            let want = bf.plan_value(0, &r);
            let got = sol.v_star[0][bf.g.flat(&r)];
            assert!(close(got, want, 1e-9), "seed {seed}: {got} vs {want}");
        }
    }
    assert_eq!(isa_name(), "baseline");
}
