//! The settings sweep behind the region choice (not part of the suite: `--ignored`).
//!
//! Validation protocol: the settings of the `curves` estimator and of the choice rule
//! are compared on generated tight missions (the held-out generator with seeds the
//! held-out test does not use, longer plans), never on the shipped benchmark missions.
//!
//! ```sh
//! cargo test --release -p rover-solver --test regions_choice_sweep -- --ignored --nocapture
//! SWEEP="8:0.25:mean 8:0.25:robust0.5" SWEEP_MISSIONS=missions/tight-long.toml ...
//! ```

use rover_model::{Grid, Mission};
use rover_solver::controllers::Myopic;
use rover_solver::estimator::{CurvesSettings, Estimator, EstimatorKind};
use rover_solver::evaluate::evaluate_plan;
use rover_solver::region::heldout::{random_fine_tight_mission, random_tight_mission};
use rover_solver::region::report::estimator_report;
use rover_solver::region::store::{ChoiceRule, CurveOrder, Training, TrainingConfig};
use rover_solver::region::{training_for, RegionController};
use rover_solver::solve::solve_plan;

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
    // SWEEP_SEEDS: training seeds (a list; "default" = the shipped one), so every
    // setting is scored by its mean AND by its spread over training draws.
    // SWEEP_ORDERS: which suffixes the curves estimator keeps (`first`, `spread`).
    let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<u64>().ok());
    let seeds: Vec<Option<u64>> = match std::env::var("SWEEP_SEEDS") {
        Ok(list) => list
            .split_whitespace()
            .map(|x| (x != "default").then(|| x.parse().unwrap()))
            .collect(),
        Err(_) => vec![env("SWEEP_SEED")],
    };
    let orders: Vec<CurveOrder> = std::env::var("SWEEP_ORDERS")
        .unwrap_or_else(|_| "first".into())
        .split_whitespace()
        .map(|o| match o {
            "first" => CurveOrder::First,
            "spread" => CurveOrder::Spread,
            _ => panic!("SWEEP_ORDERS: first | spread, not {o}"),
        })
        .collect();
    let labels: Vec<String> = orders
        .iter()
        .flat_map(|o| settings.iter().map(move |s| format!("{o:?}/{s}")))
        .collect();
    // Per label: every fraction, grouped by mission (for the per-mission seed spread).
    let mut results: Vec<Vec<Vec<f64>>> = vec![Vec::new(); labels.len()];
    for m in &missions {
        let grid = Grid::new(m);
        let plan = solve_plan(m, &grid);
        let opt = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
        for r in results.iter_mut() {
            r.push(Vec::new());
        }
        for &seed in &seeds {
            // SWEEP_MIXED overrides how many training plans draw a random type mix.
            // SWEEP_ENSEMBLE: independent training draws (TrainingConfig::ensemble).
            let mixed = env("SWEEP_MIXED");
            let ensemble = env("SWEEP_ENSEMBLE");
            let training = if mixed.is_some() || seed.is_some() || ensemble.is_some() {
                let mut cfg = TrainingConfig::for_mission(m);
                cfg.ensemble = ensemble.map_or(cfg.ensemble, |x| x as usize);
                cfg.shared_budget = env("SWEEP_SHARED").map_or(cfg.shared_budget, |x| x > 0);
                cfg.samples.mixed = mixed.map_or(cfg.samples.mixed, |x| x as usize);
                cfg.samples.seed = seed.unwrap_or(cfg.samples.seed);
                std::sync::Arc::new(Training::build(m, &grid, cfg, &mut |_| {}))
            } else {
                training_for(m, &grid)
            };
            let base = training.store(m, n, EstimatorKind::Curves);
            let chosen = training.matrix.choose(n);
            let file = std::env::temp_dir().join(format!("sweep-{}.store", std::process::id()));
            base.save(&file).unwrap();
            let bytes = std::fs::metadata(&file).unwrap().len();
            let _ = std::fs::remove_file(&file);
            let mut line = format!(
                "{} len {} seed {} (training {:.1} s, store {:.1} MB):",
                m.name,
                m.plan.len(),
                seed.map_or("default".into(), |s| s.to_string()),
                training.seconds,
                bytes as f64 / 1e6
            );
            let mut li = 0;
            for &order in &orders {
                let mut est = training.curves_with(order);
                // SWEEP_EST_SEED: the estimator from a training with another seed, the
                // prototypes from this one (which of the two the seed spread comes from).
                if let Some(es) = env("SWEEP_EST_SEED") {
                    let mut cfg = TrainingConfig::for_mission(m);
                    cfg.samples.mixed = mixed.map_or(cfg.samples.mixed, |x| x as usize);
                    cfg.samples.seed = es;
                    est = Training::build(m, &grid, cfg, &mut |_| {}).curves_with(order);
                }
                // SWEEP_MEMBERS: keep only the first members of an ensemble estimator
                // (1 = one draw's curves with the ensemble's prototypes).
                if let (Some(k), Estimator::CurvesEnsemble(es)) = (env("SWEEP_MEMBERS"), &mut est) {
                    es.truncate(k.max(1) as usize);
                    if es.len() == 1 {
                        est = Estimator::Curves(es[0].clone());
                    }
                }
                for s in &settings {
                    let (cs, rule) = parse_setting(s);
                    let mut store = base.clone();
                    store.estimator = match &est {
                        Estimator::Curves(c) => Estimator::Curves(c.clone().with_settings(cs)),
                        Estimator::CurvesEnsemble(es) => Estimator::CurvesEnsemble(
                            es.iter().map(|c| c.clone().with_settings(cs)).collect(),
                        ),
                        other => other.clone(),
                    };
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
                    results[li].last_mut().unwrap().push(f);
                    line += &format!(" [{}] {:.4} (train {:.5})", labels[li], f, train);
                    li += 1;
                }
            }
            eprintln!("{line}");
        }
    }
    for (label, per_mission) in labels.iter().zip(&results) {
        let all: Vec<f64> = per_mission.iter().flatten().copied().collect();
        let k = all.len().max(1) as f64;
        let mean = all.iter().sum::<f64>() / k;
        let worst = all.iter().copied().fold(1.0f64, f64::min);
        // Mean over missions of the standard deviation over seeds.
        let spread = per_mission
            .iter()
            .map(|v| {
                let mu = v.iter().sum::<f64>() / v.len().max(1) as f64;
                (v.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
            })
            .sum::<f64>()
            / per_mission.len().max(1) as f64;
        eprintln!(
            "{label}: mean {mean:.5} worst {worst:.5} seed-sd {spread:.5} ({} runs)",
            all.len()
        );
    }
}

/// Microseconds per call, best of 7 batches (the machine is shared: the best batch is
/// the one least disturbed), of: the neighbour search, the OC estimate (search + every
/// probe), the region choice with the search done, and the whole run-time choice.
fn timing(m: &Mission, grid: &Grid, store: &rover_solver::region::store::RegionStore) -> String {
    use rover_solver::estimator::PlanSummary;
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
