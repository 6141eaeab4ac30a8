//! The example missions of the extensions: each loads, its extended optimum matches
//! the brute force, and the extension adds value over the base model's optimal policy
//! run in the same (extended) world. Prints the extensions' figures
//! (`cargo test --release -p rover-solver --test ext_examples -- --nocapture`).

mod ext_common;

use std::path::Path;

use ext_common::{close, Brute};
use rover_model::mission::load;
use rover_solver::extended::solve_file;

fn example(name: &str, extension: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../missions")
        .join(name);
    let report = solve_file(&path).expect("solves");
    println!("{report}");
    assert_eq!(report.extensions, vec![extension], "{name}");
    assert!(
        report.value_added > 0.1,
        "{name}: adds only {}",
        report.value_added
    );
    assert!(report.base_in_ext_value <= report.ext_value + 1e-9);
    let (m, ext) = load(&path)
        .map(rover_model::Mission::into_parts)
        .expect("loads");
    let mut bf = Brute::new(&m, &ext);
    let want = bf.plan_value(0, &bf.start());
    assert!(
        close(report.ext_value, want, 1e-9),
        "{name}: {} != brute force {want}",
        report.ext_value
    );
}

#[test]
fn renewable_example() {
    example("ext-renewable.toml", "renewable");
}

#[test]
fn abort_example() {
    example("ext-abort.toml", "abort");
}

#[test]
fn retry_example() {
    example("ext-retry.toml", "retries");
}

/// Figures only (no assertion on time): the plain extended solver against the fast
/// base solver on shipped base missions, where both solve the same model.
/// `cargo test --release -p rover-solver --test ext_examples -- --ignored --nocapture`
#[test]
#[ignore = "measurement, prints figures"]
fn figures_on_base_missions() {
    for name in ["picture-demo.toml", "risky.toml", "sol-default.toml"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../missions")
            .join(name);
        let report = solve_file(&path).expect("solves");
        println!("{report}");
        assert!(close(report.ext_value, report.base_model_value, 1e-9));
    }
}

#[test]
fn unbounded_example() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../missions/ext-unbounded.toml");
    let report = solve_file(&path).expect("solves");
    println!("{report}");
    assert_eq!(report.extensions, vec!["unbounded-retries"]);
    let (m, ext) = load(&path)
        .map(rover_model::Mission::into_parts)
        .expect("loads");
    // The bounded optima rise to the unbounded one as K grows (brute force).
    let mut last = f64::NEG_INFINITY;
    for k in [0u32, 1, 2, 4, 8, 16, 32, 64] {
        let mut b = ext.clone();
        for le in b.activities.iter_mut().flatten() {
            if le.unbounded {
                le.unbounded = false;
                le.retries = k;
            }
        }
        let mut bf = Brute::new(&m, &b);
        let v = bf.plan_value(0, &bf.start());
        println!(
            "  retries = {k:>2}: optimum {v:.9} (unbounded {:.9})",
            report.ext_value
        );
        assert!(v >= last - 1e-12 && v <= report.ext_value + 1e-9);
        last = v;
    }
    assert!(
        close(last, report.ext_value, 1e-9),
        "K=64 {last} vs {}",
        report.ext_value
    );
}

fn structured_example(name: &str, extension: &str) -> rover_solver::extended::ExtReport {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../missions")
        .join(name);
    let report = solve_file(&path).expect("solves");
    println!("{report}");
    assert_eq!(report.extensions, vec![extension], "{name}");
    assert_eq!(report.method, Some("exact"));
    assert!(
        report.value_added > 0.1,
        "{name}: adds only {}",
        report.value_added
    );
    let (m, ext) = load(&path)
        .map(rover_model::Mission::into_parts)
        .expect("loads");
    let mut bf = ext_common::structured::BruteS::new(&m, &ext);
    let want = bf.plan(0, &bf.start());
    assert!(
        close(report.ext_value, want, 1e-9),
        "{name}: {} != brute force {want}",
        report.ext_value
    );
    report
}

#[test]
fn task_graph_example() {
    structured_example("ext-graph.toml", "task-graph");
}

#[test]
fn partial_order_example() {
    let r = structured_example("ext-partial.toml", "partial-order");
    let o = r.orders.expect("order figures");
    assert!(o.best_fixed_value.unwrap() <= r.ext_value + 1e-9);
    assert!(o.greedy_value <= r.ext_value + 1e-9);
    assert!(close(o.file_order_value, r.base_in_ext_value, 1e-9));
}

/// Figures only (no assertion on time): the exact partial-order solver against the
/// greedy order as the plan grows. The plan is `ext-partial.toml`'s activities
/// repeated: entry `k` is activity `k mod 4`, and every sample entry must follow the
/// drive entry just before it (so one edge per four entries).
/// `cargo test --release -p rover-solver --test ext_examples -- --ignored --nocapture partial_scaling`
#[test]
#[ignore = "measurement, prints figures"]
fn partial_scaling() {
    use rover_model::mission::PlanOrder;
    use rover_solver::extended::structured::{
        approximate_order, greedy_order, solve_order, solve_partial, Activities, Method,
    };
    use std::time::Instant;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../missions/ext-partial.toml");
    let (base, _) = load(&path)
        .map(rover_model::Mission::into_parts)
        .expect("loads");
    // Types in ext-partial: 0 drive, 1 image, 2 sounding, 3 sample.
    let kinds = [1usize, 2, 0, 3];
    println!("entries  sets  exact_value  exact_s  exact_bytes  greedy_value  greedy_s  greedy_bytes  loss%  file_order_value  approx_value  approx_s  approx_loss%");
    for n in [4usize, 6, 8, 10, 12, 16, 24] {
        let mut m = base.clone();
        m.resources[0].initial = 175 * n as u64;
        m.plan = (0..n)
            .map(|k| rover_model::PlanEntry {
                activity: kinds[k % 4],
                weight: 1.0,
            })
            .collect();
        let mut ext = rover_model::mission::Extensions::none(&m);
        ext.order = Some(PlanOrder {
            ids: vec![None; n],
            after: (0..n)
                .map(|k| {
                    if kinds[k % 4] == 3 {
                        vec![k - 1]
                    } else {
                        vec![]
                    }
                })
                .collect(),
        });
        let acts = Activities::new(&m, &ext).expect("prepares");
        let order = ext.order.clone().unwrap();
        let t0 = Instant::now();
        let exact = solve_partial(&m, &acts, &order);
        let exact_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let g = greedy_order(&m, &acts, &order).expect("greedy");
        let gs = solve_order(&m, &acts, &g, Method::GreedyOrder).expect("solves");
        let greedy_s = t1.elapsed().as_secs_f64();
        let file: Vec<usize> = (0..n).collect();
        let fv = solve_order(&m, &acts, &file, Method::Exact).unwrap().value;
        let t2 = Instant::now();
        let a = approximate_order(&m, &acts, &order).expect("approx");
        let av = solve_order(&m, &acts, &a, Method::GreedyOrder)
            .unwrap()
            .value;
        let approx_s = t2.elapsed().as_secs_f64();
        match exact {
            Ok(e) => {
                let sets = match &e.plan {
                    rover_solver::extended::structured::PlanPolicy::Partial { sets, .. } => sets.len(),
                    _ => 0,
                };
                assert!(gs.value <= e.value + 1e-9);
                println!(
                    "{n:>7} {sets:>5} {:>12.4} {exact_s:>8.4} {:>12} {:>13.4} {greedy_s:>9.4} {:>13} {:>6.2} {fv:>17.4} {av:>13.4} {approx_s:>9.4} {:>13.2}",
                    e.value,
                    e.policy_bytes,
                    gs.value,
                    gs.policy_bytes,
                    100.0 * (e.value - gs.value) / e.value,
                    100.0 * (e.value - av) / e.value
                );
                assert!(av <= e.value + 1e-9);
            }
            Err(err) => println!(
                "{n:>7}     - {:>12} {exact_s:>8.4} {:>12} {:>13.4} {greedy_s:>9.4} {:>13}      - {fv:>17.4} {av:>13.4} {approx_s:>9.4}             -   ({err})",
                "-", "-", gs.value, gs.policy_bytes
            ),
        }
    }
}

/// Figures only (no assertion on time): a task graph's states, solve time and policy
/// size as it widens: `k` alternative roots (each a scoop that works with p = 0.5)
/// joined by `after_any` into one analysis level, against the same levels as a
/// sequence (the base model).
/// `cargo test --release -p rover-solver --test ext_examples -- --ignored --nocapture graph_scaling`
#[test]
#[ignore = "measurement, prints figures"]
fn graph_scaling() {
    use rover_model::mission::{Extensions, Join, TaskGraph};
    use rover_model::{
        ActivityType, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource,
    };
    use rover_solver::extended::{solve, solve_structured};
    println!("alternatives  graph_states_per_entry  ext_states  ext_s  ext_bytes  value  seq_states  seq_s  seq_bytes  seq_value");
    for k in 1..=8usize {
        let all = QualityRange { lo: 0, hi: 2 };
        let scoop = |c: u64| Module {
            name: "scoop".into(),
            outcomes: vec![
                Outcome {
                    from: all,
                    q: 2,
                    p: 0.5,
                    use_: [c].into(),
                },
                Outcome {
                    from: all,
                    q: 0,
                    p: 0.5,
                    use_: [c].into(),
                },
            ],
        };
        let mut levels: Vec<Level> = (0..k)
            .map(|i| Level {
                name: format!("try{i}"),
                modules: vec![scoop(10 + 5 * i as u64)],
            })
            .collect();
        levels.push(Level {
            name: "analyse".into(),
            modules: vec![Module {
                name: "analyse".into(),
                outcomes: vec![
                    Outcome {
                        from: QualityRange { lo: 2, hi: 2 },
                        q: 2,
                        p: 1.0,
                        use_: [10].into(),
                    },
                    Outcome {
                        from: QualityRange { lo: 0, hi: 1 },
                        q: 0,
                        p: 1.0,
                        use_: [0].into(),
                    },
                ],
            }],
        });
        let m = Mission {
            name: format!("graph-{k}"),
            quality_levels: 3,
            resources: vec![Resource {
                name: "time".into(),
                unit: "s".into(),
                initial: 400,
                step: 1,
            }],
            activities: vec![ActivityType {
                name: "sample".into(),
                reward: vec![0.0, 1.0, 10.0],
                levels,
            }],
            plan: (0..3)
                .map(|_| PlanEntry {
                    activity: 0,
                    weight: 1.0,
                })
                .collect(),
            extensions: None,
        };
        let mut ext = Extensions::none(&m);
        let mut preds = vec![Vec::new(); k + 1];
        preds[k] = (0..k).collect();
        let mut join = vec![Join::All; k + 1];
        join[k] = Join::Any;
        ext.graphs[0] = Some(TaskGraph { preds, join });
        let g = solve_structured(&m, &ext).expect("solves");
        let lin = solve(&m, &Extensions::none(&m)).expect("solves");
        let gs = rover_solver::extended::task_graph::GraphStates::new(
            ext.graphs[0].as_ref().unwrap(),
            3,
        );
        println!(
            "{k:>12} {:>23} {:>11} {:>6.4} {:>10} {:>6.3} {:>11} {:>6.4} {:>10} {:>9.3}",
            gs.len(),
            g.states,
            g.seconds,
            g.policy_bytes,
            g.value,
            lin.states,
            lin.seconds,
            lin.policy_bytes,
            lin.value
        );
        assert!(g.value + 1e-9 >= lin.value);
    }
}
