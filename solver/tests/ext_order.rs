//! The on-board order choice of partially ordered plans (`rover_solver::extended::partial_order`)
//! against the brute force of `ext_common::structured`, which maximises over the ready
//! entries at every (done set, resources) with no ideals and no tables:
//!
//! - the compiled order table (run-length runs, pair positions), *run* with its pairs'
//!   policies and evaluated exactly, is worth the brute-force optimum over adaptive
//!   orders, on random small missions with every extension but task graphs;
//! - the banded approximation is never worse than its base fixed order nor better than
//!   the exact choice; its loss is measured on plans of 6 to 9 entries where both can
//!   be solved, and printed (`-- --nocapture`).

mod ext_common;

use ext_common::close;
use ext_common::structured::{random_structured, BruteS};
use rand::Rng;
use rover_model::mission::PlanOrder;
use rover_model::order_table::OrderTable;
use rover_model::PlanEntry;
use rover_solver::extended::partial_order::{
    compile, evaluate_table, solve_banded, solve_exact, OrderMethod,
};
use rover_solver::extended::structured::{
    approximate_order, solve_order, solve_partial, Activities, Method,
};

#[test]
fn order_table_is_worth_the_brute_force_optimum() {
    let (mut checked, mut beats_fixed) = (0, 0);
    for seed in 0..300u64 {
        let mut g = ext_common::rng(seed ^ 0x0DE0);
        let (m, ext) = random_structured(&mut g, true, false);
        let op = compile(&m, &ext, 1024).expect("small plans compile");
        assert_eq!(op.method, OrderMethod::Exact, "seed {seed}");
        let acts = Activities::new(&m, &ext).unwrap();
        // Through the file bytes, as the executive reads it.
        let table = OrderTable::decode(&op.table(&m, 42).encode().unwrap(), 42).unwrap();
        let run = evaluate_table(&m, &acts, &table, &op.policies).unwrap();
        let mut bf = BruteS::new(&m, &ext);
        let want = bf.plan(0, &bf.start());
        assert!(
            close(run, want, 1e-9),
            "seed {seed}: the table's policy is worth {run}, the brute force {want}"
        );
        assert!(
            close(op.value, want, 1e-9),
            "seed {seed}: DP {} vs {want}",
            op.value
        );
        // Every pair plan position is a ready entry of its set.
        let order = ext.order.as_ref().unwrap();
        for (p, &(s, i)) in table.pairs.iter().enumerate() {
            let i = usize::from(i);
            assert!(s & (1 << i) == 0 && s & order.pred_mask(i) == order.pred_mask(i));
            assert_eq!(op.pair_plan(&m)[p], m.plan[i]);
        }
        let best_fixed =
            rover_solver::extended::structured::linear_extensions(order, m.plan.len(), 200)
                .unwrap()
                .iter()
                .map(|o| solve_order(&m, &acts, o, Method::Exact).unwrap().value)
                .fold(f64::NEG_INFINITY, f64::max);
        beats_fixed += usize::from(run > best_fixed + 1e-9);
        checked += 1;
    }
    println!("{checked} plans: the order table beats the best fixed order on {beats_fixed}");
    assert!(
        beats_fixed > 0,
        "no plan where the dynamic choice adds value"
    );
}

/// A random mission of the generator with a plan of `n` entries and a random order.
fn bigger(seed: u64, n: usize) -> (rover_model::Mission, rover_model::mission::Extensions) {
    let mut g = ext_common::rng(seed ^ 0xBA2D);
    let (mut m, mut ext) = random_structured(&mut g, true, false);
    // More room, so that long plans still do something.
    for r in &mut m.resources {
        r.initial = r.initial.max(6) * 2;
    }
    for (c, r) in ext.capacity.iter_mut().zip(&m.resources) {
        *c = (*c).max(r.initial);
    }
    m.plan = (0..n)
        .map(|_| PlanEntry {
            activity: g.gen_range(0..m.activities.len()),
            weight: [1.0, 0.5, 2.0][g.gen_range(0..3)],
        })
        .collect();
    ext.order = Some(PlanOrder {
        ids: (0..n).map(|i| Some(format!("e{i}"))).collect(),
        after: (0..n)
            .map(|i| (0..i).filter(|_| g.gen_bool(0.15)).collect())
            .collect(),
    });
    assert!(ext.fits(&m));
    (m, ext)
}

#[test]
fn banded_choice_loss_against_the_exact_choice() {
    let mut loss = [0.0f64; 4];
    let mut worst = [0.0f64; 4];
    let mut pairs = [0usize; 4];
    let (mut checked, mut exact_pairs) = (0, 0usize);
    for seed in 0..60u64 {
        let n = 6 + (seed % 4) as usize;
        let (m, ext) = bigger(seed, n);
        let order = ext.order.clone().unwrap();
        let acts = Activities::new(&m, &ext).unwrap();
        let Some(exact) = solve_exact(&m, &acts, &order, usize::MAX).unwrap() else {
            continue;
        };
        let dp = solve_partial(&m, &acts, &order).unwrap().value;
        assert!(
            close(exact.value, dp, 1e-9),
            "seed {seed}: {} vs {dp}",
            exact.value
        );
        let base = approximate_order(&m, &acts, &order).unwrap();
        let fixed = solve_order(&m, &acts, &base, Method::GreedyOrder)
            .unwrap()
            .value;
        let scale = exact.value.abs().max(1e-9);
        let mut prev = f64::NEG_INFINITY;
        for d in 0..=3 {
            let b = solve_banded(&m, &acts, &order, &base, d, usize::MAX)
                .unwrap()
                .expect("no limit");
            let table = b.table(&m, 1);
            let v = evaluate_table(&m, &acts, &table, &b.policies).unwrap();
            assert!(
                close(v, b.value, 1e-9),
                "seed {seed} band {d}: {v} vs {}",
                b.value
            );
            assert!(
                v >= fixed - 1e-9 * scale,
                "seed {seed} band {d}: {v} < fixed {fixed}"
            );
            assert!(
                v <= exact.value + 1e-9 * scale,
                "seed {seed} band {d}: {v} > exact"
            );
            // A wider band keeps every set of a narrower one.
            assert!(
                v >= prev - 1e-9 * scale,
                "seed {seed} band {d}: {v} < {prev}"
            );
            if d == 0 {
                assert!(close(v, fixed, 1e-9), "band 0 is the fixed order");
            }
            prev = v;
            let l = (exact.value - v) / scale;
            loss[d] += l;
            worst[d] = worst[d].max(l);
            pairs[d] += b.pairs.len();
        }
        exact_pairs += exact.pairs.len();
        checked += 1;
    }
    assert!(checked >= 40, "{checked}");
    for d in 0..=3 {
        println!(
            "band {d}: mean loss {:.4} %, worst {:.4} %, mean pairs {:.1} (exact {:.1}), {checked} plans of 6-9 entries",
            100.0 * loss[d] / checked as f64,
            100.0 * worst[d],
            pairs[d] as f64 / checked as f64,
            exact_pairs as f64 / checked as f64
        );
    }
}

/// Search (run by hand: `-- --ignored --nocapture`): random drive-then-three-activity
/// missions over time and energy, printing those where the dynamic choice beats the
/// best fixed order by the most. Used to design `missions/ext-order.toml`.
#[test]
#[ignore]
fn search_dynamic_gain() {
    use rover_model::{ActivityType, Level, Mission, Module, Outcome, Resource};
    let mut best = 0.0;
    for seed in 0..20000u64 {
        let mut g = ext_common::rng(seed);
        let res = vec![
            Resource {
                name: "time".into(),
                unit: "s".into(),
                initial: 600,
                step: 50,
            },
            Resource {
                name: "energy".into(),
                unit: "Wh".into(),
                initial: 100,
                step: 10,
            },
        ];
        let module = |g: &mut rand_chacha::ChaCha8Rng, name: &str| {
            let k = g.gen_range(1..=2);
            let mut outcomes = Vec::new();
            for _ in 0..k {
                outcomes.push(Outcome {
                    from: rover_model::QualityRange { lo: 0, hi: 2 },
                    q: g.gen_range(1..=2),
                    p: if k == 1 { 1.0 } else { 0.5 },
                    use_: [50 * g.gen_range(1..=6), 10 * g.gen_range(0..=6)].into(),
                });
            }
            Module {
                name: name.into(),
                outcomes,
            }
        };
        let mut acts = Vec::new();
        for a in 0..4 {
            let nm = g.gen_range(1..=2);
            let modules = (0..nm).map(|j| module(&mut g, &format!("m{j}"))).collect();
            let top = g.gen_range(2..=12) as f64;
            acts.push(ActivityType {
                name: format!("a{a}"),
                reward: vec![0.0, (top / 2.0).round(), top],
                levels: vec![Level {
                    name: "l".into(),
                    modules,
                }],
            });
        }
        let m = Mission {
            name: "search".into(),
            quality_levels: 3,
            resources: res,
            activities: acts,
            plan: (0..4)
                .map(|a| PlanEntry {
                    activity: a,
                    weight: 1.0,
                })
                .collect(),
            extensions: None,
        };
        let mut ext = rover_model::mission::Extensions::none(&m);
        ext.order = Some(PlanOrder {
            ids: (0..4).map(|i| Some(format!("e{i}"))).collect(),
            after: vec![vec![], vec![0], vec![0], vec![0]],
        });
        let acts = Activities::new(&m, &ext).unwrap();
        let order = ext.order.clone().unwrap();
        let exact = solve_partial(&m, &acts, &order).unwrap().value;
        let fixed = rover_solver::extended::structured::linear_extensions(&order, 4, 100)
            .unwrap()
            .iter()
            .map(|o| solve_order(&m, &acts, o, Method::Exact).unwrap().value)
            .fold(f64::NEG_INFINITY, f64::max);
        let gain = (exact - fixed) / exact.max(1e-9);
        if gain > best {
            best = gain;
            println!(
                "seed {seed}: exact {exact:.4} fixed {fixed:.4} gain {:.2} %",
                100.0 * gain
            );
            for a in &m.activities {
                println!("  {} reward {:?}", a.name, a.reward);
                for md in &a.levels[0].modules {
                    let o: Vec<_> = md.outcomes.iter().map(|o| (o.q, o.p, o.use_)).collect();
                    println!("    {}: {:?}", md.name, o);
                }
            }
        }
    }
}
