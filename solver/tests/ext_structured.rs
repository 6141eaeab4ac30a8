//! Task graphs and partially ordered plans against the brute force of
//! `ext_common::structured` on random small missions: the exact solver's optimum,
//! the value of its policy, the fixed-order solver, and the greedy approximation
//! (never above the optimum; its loss is printed).

mod ext_common;

use ext_common::close;
use ext_common::structured::{random_structured, BruteS};
use rover_solver::extended::solve_structured;
use rover_solver::extended::structured::{
    approximate_order, greedy_order, linear_extensions, linearised_in_structured, solve_order,
    solve_partial, Activities, Method,
};

const MISSIONS: u64 = 400;

fn flat(dims: &[usize], r: &[usize]) -> usize {
    r.iter().zip(dims).fold(0, |acc, (x, d)| acc * d + x)
}

#[test]
fn task_graphs_match_brute_force() {
    let (mut graphs, mut differs) = (0, 0);
    for seed in 0..MISSIONS {
        let mut g = ext_common::rng(seed ^ 0x6000);
        let (m, ext) = random_structured(&mut g, false, true);
        graphs += ext.graphs.iter().flatten().count();
        let sol = solve_structured(&m, &ext).expect("solvable");
        assert_eq!(sol.method, Method::Exact);
        let mut bf = BruteS::new(&m, &ext);
        let want = bf.plan(0, &bf.start());
        assert!(
            close(sol.value, want, 1e-9),
            "seed {seed}: exact {} != brute force {want}",
            sol.value
        );
        // The linearised mission's policy, run in the graph world, never beats it.
        let lin = linearised_in_structured(&m, &ext).expect("linearised");
        assert!(
            lin <= sol.value + 1e-9 * sol.value.abs().max(1.0),
            "seed {seed}: {lin} > {}",
            sol.value
        );
        differs += usize::from(sol.value - lin > 1e-9);
        // Every start vector, through the sequence solver's values.
        let acts = Activities::new(&m, &ext).expect("prepares");
        let order: Vec<usize> = (0..m.plan.len()).collect();
        let (v, policies, _) = acts.solve_sequence(&m, &order).expect("solves");
        let dims = bf.dims.clone();
        let mut r = vec![0; dims.len()];
        loop {
            let want = bf.plan(0, &r);
            let got = v[0][flat(&dims, &r)];
            assert!(
                close(got, want, 1e-9),
                "seed {seed} at {r:?}: {got} != {want}"
            );
            let mut k = dims.len();
            loop {
                if k == 0 {
                    break;
                }
                k -= 1;
                r[k] += 1;
                if r[k] < dims[k] {
                    break;
                }
                r[k] = 0;
            }
            if r.iter().all(|&x| x == 0) {
                break;
            }
        }
        // The optimal policies, evaluated, give the optimal values.
        let mut next = vec![0.0; acts.grid.len()];
        for k in (0..m.plan.len()).rev() {
            let e = &m.plan[k];
            let pru = &acts.prus[e.activity];
            let w: Vec<f64> = pru
                .reward
                .iter()
                .flat_map(|u| next.iter().map(move |x| e.weight * u + x))
                .collect();
            next = acts
                .evaluate_entry(e.activity, &policies[k], &w)
                .expect("evaluates");
            for (got, want) in next.iter().zip(&v[k]) {
                assert!(
                    close(*got, *want, 1e-9),
                    "seed {seed}: policy {got} != optimum {want}"
                );
            }
        }
    }
    println!("{graphs} task graphs; the graph optimum beats the linearised policy on {differs} of {MISSIONS} missions");
    assert!(graphs > 200, "{graphs}");
    // Many random missions are degenerate (nothing fits, one module); the example
    // mission shows the large effect.
    assert!(differs as u64 >= MISSIONS / 100, "{differs}");
}

#[test]
fn partial_order_plans_match_brute_force() {
    let (mut total_loss, mut lost, mut beats_file, mut checked, mut beats_fixed) =
        (0.0, 0, 0, 0, 0);
    let (mut approx_loss, mut approx_lost) = (0.0, 0);
    for seed in 0..MISSIONS {
        let mut g = ext_common::rng(seed ^ 0x7000);
        let (m, ext) = random_structured(&mut g, true, seed % 2 == 0);
        let order = ext.order.clone().expect("partial");
        let acts = Activities::new(&m, &ext).expect("prepares");
        let exact = solve_partial(&m, &acts, &order).expect("small plans are exact");
        let mut bf = BruteS::new(&m, &ext);
        let want = bf.plan(0, &bf.start());
        assert!(
            close(exact.value, want, 1e-9),
            "seed {seed}: exact {} != brute force {want}",
            exact.value
        );
        // Every fixed order is a restriction: solved exactly, matches the brute force
        // restricted to it, and never beats the partial-order optimum.
        let orders = linear_extensions(&order, m.plan.len(), 200).expect("few orders");
        let mut best_fixed = f64::NEG_INFINITY;
        for o in &orders {
            let s = solve_order(&m, &acts, o, Method::Exact).expect("solves");
            let mut bfo = BruteS::new(&m, &ext);
            bfo.fixed = Some(o.clone());
            let w = bfo.plan(0, &bfo.start());
            assert!(
                close(s.value, w, 1e-9),
                "seed {seed} order {o:?}: {} != {w}",
                s.value
            );
            assert!(s.value <= exact.value + 1e-9 * exact.value.abs().max(1.0));
            best_fixed = best_fixed.max(s.value);
        }
        let file: Vec<usize> = (0..m.plan.len()).collect();
        let file_v = solve_order(&m, &acts, &file, Method::Exact).unwrap().value;
        beats_file += usize::from(exact.value > file_v + 1e-9);
        let greedy = greedy_order(&m, &acts, &order).expect("greedy");
        assert!(
            orders.contains(&greedy),
            "seed {seed}: greedy {greedy:?} is not a linear extension"
        );
        let gv = solve_order(&m, &acts, &greedy, Method::GreedyOrder)
            .unwrap()
            .value;
        assert!(gv <= exact.value + 1e-9 * exact.value.abs().max(1.0));
        let a = approximate_order(&m, &acts, &order).expect("approx");
        assert!(
            orders.contains(&a),
            "seed {seed}: {a:?} is not a linear extension"
        );
        let av = solve_order(&m, &acts, &a, Method::GreedyOrder)
            .unwrap()
            .value;
        assert!(
            av >= gv.max(file_v) - 1e-9 && av <= exact.value + 1e-9 * exact.value.abs().max(1.0)
        );
        approx_lost += usize::from(exact.value - av > 1e-9);
        let scale = exact.value.abs().max(1e-12);
        approx_loss += (exact.value - av) / scale;
        total_loss += (exact.value - gv) / scale;
        lost += usize::from(exact.value - gv > 1e-9);
        checked += 1;
        beats_fixed += usize::from(exact.value > best_fixed + 1e-9);
    }
    println!(
        "{checked} partially ordered plans: exact beats file order on {beats_file}, the best fixed \
         order on {beats_fixed}; greedy order loses on {lost}, mean relative loss {:.4}%; \
         approximate order loses on {approx_lost}, mean relative loss {:.4}%",
        100.0 * total_loss / checked as f64,
        100.0 * approx_loss / checked as f64
    );
    assert!(beats_file > 20, "{beats_file}");
}
