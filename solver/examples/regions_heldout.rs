//! Held-out check of the region controllers on random resource-tight missions
//!: keep the missions where myopic control loses 3-40 %, then print the
//! fraction of the optimum `regions:N:E` keeps on each.
//!
//! `cargo run --release -p rover-solver --example regions_heldout -- [COUNT] [N]`

use rover_model::Grid;
use rover_solver::controllers::Myopic;
use rover_solver::estimator::EstimatorKind;
use rover_solver::evaluate::evaluate_plan;
use rover_solver::region::heldout::random_tight_mission;
use rover_solver::region::store::{Training, TrainingConfig};
use rover_solver::region::RegionController;
use rover_solver::solve::solve_plan;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let count: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10);
    let n_regions: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(16);
    let mut kept = 0;
    let mut seed = 1000u64;
    let mut worst = [1.0f64; EstimatorKind::ALL.len() + 1];
    let mut sum = [0.0f64; EstimatorKind::ALL.len() + 1];
    while kept < count && seed < 1000 + 50 * count as u64 {
        seed += 1;
        let len = 8 + (seed as usize * 7) % 13;
        let m = random_tight_mission(seed, len);
        let grid = Grid::new(&m);
        let plan = solve_plan(&m, &grid);
        let opt = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
        let myo = evaluate_plan(&m, &grid, &Myopic::new(&m, &grid)) / opt;
        if !(0.60..=0.97).contains(&myo) {
            continue;
        }
        kept += 1;
        let t = std::time::Instant::now();
        let training = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
        let mut line = format!(
            "seed {seed:5} len {len:2} res {} states {:5} myopic {:.4}",
            m.resources.len(),
            grid.len(),
            myo
        );
        for (i, kind) in EstimatorKind::ALL
            .into_iter()
            .chain([EstimatorKind::Auto])
            .enumerate()
        {
            let store = training.store(&m, n_regions, kind);
            let oracle = store.training_value_kept;
            let choice = store.training_choice_kept;
            let c = RegionController::new(store, &m);
            let f = evaluate_plan(&m, &grid, &c) / opt;
            worst[i] = worst[i].min(f);
            sum[i] += f;
            line += &format!(
                "  {}:{:.4} (oracle {:.4} train {:.4})",
                kind.name(),
                f,
                oracle,
                choice
            );
        }
        println!("{line}  [{:.1} s]", t.elapsed().as_secs_f64());
    }
    for (i, kind) in EstimatorKind::ALL
        .into_iter()
        .chain([EstimatorKind::Auto])
        .enumerate()
    {
        println!(
            "regions:{n_regions}:{} over {kept} held-out missions: mean {:.4}, worst {:.4}",
            kind.name(),
            sum[i] / kept.max(1) as f64,
            worst[i]
        );
    }
}
