//! The settings sweep behind the region choice (not part of the suite: `--ignored`).
//!
//! Validation protocol: the settings of the `curves` estimator and of the choice rule
//! are compared on generated tight missions (the held-out generator with seeds the
//! held-out test does not use, longer plans), never on the shipped benchmark missions.
//!
//! ```sh
//! cargo test --release -p rover-compiler --test regions_choice_sweep -- --ignored --nocapture
//! SWEEP="8:0.25:mean 8:0.25:robust0.5" SWEEP_MISSIONS=missions/tight-long.toml ...
//! ```

use rover_compiler::controllers::Myopic;
use rover_compiler::estimator::{CurvesSettings, Estimator, EstimatorKind};
use rover_compiler::evaluate::evaluate_plan;
use rover_compiler::library::{ChoiceRule, Training, TrainingConfig};
use rover_compiler::region::heldout::{random_fine_tight_mission, random_tight_mission};
use rover_compiler::region::report::estimator_report;
use rover_compiler::region::{training_for, RegionController};
use rover_compiler::solve::solve_plan;
use rover_model::{Grid, Mission};

fn parse_setting(s: &str) -> (CurvesSettings, ChoiceRule) {
    let mut p = s.split(':');
    let neighbours = p.next().unwrap().parse().unwrap();
    let length_weight = p.next().unwrap().parse().unwrap();
    let rule = match p.next().unwrap_or("mean") {
        "mean" => ChoiceRule::Mean,
        r => ChoiceRule::Robust {
            beta: r.strip_prefix("robust").unwrap().parse().unwrap(),
        },
    };
    let ridge = p.next().map_or(0.0, |x| x.parse().unwrap());
    (
        CurvesSettings {
            neighbours,
            length_weight,
            ridge,
        },
        rule,
    )
}

fn validation_missions(count: usize, fine: Option<u64>) -> Vec<Mission> {
    let mut out = Vec::new();
    let mut seed = 9000u64;
    while out.len() < count && seed < 9600 {
        seed += 1;
        let len = 30 + (seed as usize * 7) % 11;
        let m = match fine {
            Some(c) => random_fine_tight_mission(seed, len, c),
            None => random_tight_mission(seed, len),
        };
        let grid = Grid::new(&m);
        let plan = solve_plan(&m, &grid);
        let opt = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
        let myopic = evaluate_plan(&m, &grid, &Myopic::new(&m, &grid)) / opt;
        let band: Vec<f64> = std::env::var("SWEEP_BAND")
            .unwrap_or_else(|_| "0.60 0.97".into())
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        if (band[0]..=band[1]).contains(&myopic) {
            out.push(m);
        }
    }
    out
}

#[test]
#[ignore]
fn sweep_region_choice_settings() {
    let settings: Vec<String> = std::env::var("SWEEP")
        .unwrap_or_else(|_| {
            "8:0.25:mean 8:0.25:robust0.25 8:0.25:robust1 4:0.25:mean 16:0.25:mean 8:1:mean".into()
        })
        .split_whitespace()
        .map(String::from)
        .collect();
    let n: usize = std::env::var("SWEEP_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(16);
    let missions: Vec<Mission> = match std::env::var("SWEEP_MISSIONS") {
        Ok(list) => list
            .split_whitespace()
            .map(|p| rover_model::mission::load(std::path::Path::new(p)).unwrap())
            .collect(),
        Err(_) => validation_missions(
            std::env::var("SWEEP_COUNT")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(12),
            std::env::var("SWEEP_FINE")
                .ok()
                .and_then(|s| s.parse().ok()),
        ),
    };
    let mut sums = vec![(0.0f64, 1.0f64, 0.0f64); settings.len()];
    for m in &missions {
        let grid = Grid::new(m);
        let plan = solve_plan(m, &grid);
        let opt = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
        // SWEEP_MIXED overrides how many training plans draw a random type mix.
        let training = match std::env::var("SWEEP_MIXED")
            .ok()
            .and_then(|s| s.parse().ok())
        {
            Some(mixed) => {
                let mut cfg = TrainingConfig::for_mission(m);
                cfg.samples.mixed = mixed;
                std::sync::Arc::new(Training::build(m, &grid, cfg, &mut |_| {}))
            }
            None => training_for(m, &grid),
        };
        let base = training.store(m, n, EstimatorKind::Curves);
        let chosen = training.matrix.choose(n);
        let mut line = format!("{} len {}:", m.name, m.plan.len());
        for (si, s) in settings.iter().enumerate() {
            let (cs, rule) = parse_setting(s);
            let mut store = base.clone();
            if let Estimator::Curves(c) = &store.estimator {
                store.estimator = Estimator::Curves(c.clone().with_settings(cs));
            }
            store.choice = rule;
            let train = training.choice_kept(&store, &chosen);
            if std::env::var("SWEEP_TIMING").is_ok() {
                let rep = estimator_report(m, &training, &store, &plan);
                line += &format!(
                    " [{s} timing: oc {:.2} us, choice {:.2} us, oc err {:.4}]",
                    rep.oc_estimate_us, rep.region_choice_us, rep.oc_relative_error
                );
            }
            let c = RegionController::new(store, m);
            let f = evaluate_plan(m, &grid, &c) / opt;
            sums[si].0 += f;
            sums[si].1 = sums[si].1.min(f);
            sums[si].2 += train;
            line += &format!(" [{s}] {:.4} (train {:.5})", f, train);
        }
        eprintln!("{line}");
    }
    let k = missions.len().max(1) as f64;
    for (s, (sum, worst, train)) in settings.iter().zip(&sums) {
        eprintln!(
            "{s}: mean {:.5} worst {:.5} train-choice {:.5}",
            sum / k,
            worst,
            train / k
        );
    }
}
