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
        // SWEEP_MIXED overrides how many training plans draw a random type mix,
        // SWEEP_SEED the training seed (a fragility check).
        let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<u64>().ok());
        let (mixed, seed) = (env("SWEEP_MIXED"), env("SWEEP_SEED"));
        let training = if mixed.is_some() || seed.is_some() {
            let mut cfg = TrainingConfig::for_mission(m);
            cfg.samples.mixed = mixed.map_or(cfg.samples.mixed, |x| x as usize);
            cfg.samples.seed = seed.unwrap_or(cfg.samples.seed);
            std::sync::Arc::new(Training::build(m, &grid, cfg, &mut |_| {}))
        } else {
            training_for(m, &grid)
        };
        let mut base = training.store(m, n, EstimatorKind::Curves);
        // SWEEP_EST_SEED: the estimator from a training with another seed, the prototypes
        // from this one (which of the two the seed spread comes from).
        if let Some(es) = env("SWEEP_EST_SEED") {
            let mut cfg = TrainingConfig::for_mission(m);
            cfg.samples.mixed = mixed.map_or(cfg.samples.mixed, |x| x as usize);
            cfg.samples.seed = es;
            let other = Training::build(m, &grid, cfg, &mut |_| {});
            base.estimator = other.estimator(EstimatorKind::Curves);
        }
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
                line += &timing(m, &grid, &store);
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

/// Microseconds per call, best of 7 batches (the machine is shared: the best batch is
/// the one least disturbed), of: the neighbour search, the OC estimate (search + every
/// probe), the region choice with the search done, and the whole run-time choice.
fn timing(m: &Mission, grid: &Grid, store: &rover_compiler::library::RegionStore) -> String {
    use rover_compiler::estimator::PlanSummary;
    use std::hint::black_box;
    use std::time::Instant;
    let rests: Vec<PlanSummary> = (0..m.plan.len())
        .map(|i| PlanSummary::new(&m.plan[i + 1..]))
        .collect();
    let r0 = grid.point(&m.initial());
    // Start states: from full resources down to a quarter, so the choice walks real trees.
    let starts: Vec<Vec<usize>> = (0..m.plan.len())
        .map(|i| {
            let f = 1.0 - 0.75 * i as f64 / m.plan.len() as f64;
            r0.iter().map(|&x| (x as f64 * f) as usize).collect()
        })
        .collect();
    let best = |f: &mut dyn FnMut()| {
        let mut t = f64::INFINITY;
        for _ in 0..7 {
            let s = Instant::now();
            for _ in 0..20 {
                f();
            }
            t = t.min(s.elapsed().as_secs_f64() / (20 * m.plan.len()) as f64);
        }
        t * 1e6
    };
    let mut out = vec![0.0; 64];
    let search = best(&mut || {
        for rest in &rests {
            black_box(store.estimator.prepare(rest).term_count());
        }
    });
    let oc = best(&mut || {
        for (i, (e, rest)) in m.plan.iter().zip(&rests).enumerate() {
            let probes = &store.probes[e.activity];
            store
                .estimator
                .oc(rest, &starts[i], probes, &mut out[..probes.len()]);
            black_box(&out);
        }
    });
    let prepared: Vec<_> = rests.iter().map(|r| store.estimator.prepare(r)).collect();
    let choice = best(&mut || {
        for (i, (e, p)) in m.plan.iter().zip(&prepared).enumerate() {
            black_box(store.region_for_prepared(e.activity, e.weight, p, &starts[i]));
        }
    });
    let whole = best(&mut || {
        for (i, e) in m.plan.iter().enumerate() {
            black_box(store.region_for_summary(e.activity, e.weight, &rests[i], &starts[i]));
        }
    });
    format!(
        " [best-of-7 us: search {search:.2}, oc {oc:.2}, choice {choice:.2}, search+choice {whole:.2}]"
    )
}
