//! Held-out missions: random resource-tight missions of 8-20 activities on
//! which myopic control loses 3-40 %. regions:16 (default estimator), built only from
//! the activity types and random plans, must keep at least 97 % of the optimum, as
//! measured by exact evaluation. The exact solution is used only to measure.

use rover_model::Grid;
use rover_solver::controllers::Myopic;
use rover_solver::evaluate::evaluate_plan;
use rover_solver::region::controller_by_name;
use rover_solver::region::heldout::random_tight_mission;
use rover_solver::solve::solve_plan;

#[test]
fn regions_16_keeps_97_percent_on_tight_held_out_missions() {
    let mut checked = 0;
    let mut seed = 5000u64;
    let mut fractions = Vec::new();
    while checked < 8 {
        seed += 1;
        assert!(seed < 5400, "generator rarely makes missions in the band");
        let len = 8 + (seed as usize * 5) % 13;
        let m = random_tight_mission(seed, len);
        let grid = Grid::new(&m);
        let plan = solve_plan(&m, &grid);
        let opt = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
        let myopic = evaluate_plan(&m, &grid, &Myopic::new(&m, &grid)) / opt;
        if !(0.60..=0.97).contains(&myopic) {
            continue;
        }
        checked += 1;
        let c = controller_by_name("regions:16", &m, &grid, &plan)
            .unwrap()
            .unwrap();
        let f = evaluate_plan(&m, &grid, c.as_ref()) / opt;
        eprintln!("seed {seed} len {len}: myopic {myopic:.4} regions:16 {f:.4}");
        fractions.push(f);
        assert!(f <= 1.0 + 1e-9, "a controller cannot beat the optimum");
        assert!(
            f >= 0.97,
            "seed {seed}: regions:16 kept only {f:.4} (myopic {myopic:.4})"
        );
    }
    eprintln!(
        "mean {:.4}",
        fractions.iter().sum::<f64>() / fractions.len() as f64
    );
}
