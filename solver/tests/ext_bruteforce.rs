//! `extended::solve` and `extended::evaluate` against the independent brute-force recursion of
//! `ext_common` on hundreds of random small missions, for each extension alone and all
//! together, at every plan position and every start vector up to the capacities.

mod ext_common;

use ext_common::{close, random_ext, random_mission, rng, Brute, Features, ALL};
use rover_model::Grid;
use rover_solver::extended::{evaluate_values, solve, BaseInExt, ExtController};
use rover_solver::solve::solve_plan;

const MISSIONS: u64 = 400;

fn check(features: Features, salt: u64) {
    let mut checked = 0;
    let mut differs = 0;
    for seed in 0..MISSIONS {
        let mut g = rng(seed ^ salt);
        let m = random_mission(&mut g, features.abort);
        let ext = random_ext(&mut g, &m, features);
        let sol = solve(&m, &ext).expect("solvable");
        let mut bf = Brute::new(&m, &ext);
        assert_eq!(bf.dims, sol.grid.dims);
        for i in 0..=m.plan.len() {
            for r in bf.all_points() {
                let want = bf.plan_value(i, &r);
                let got = sol.v_star[i][bf.flat(&r)];
                assert!(
                    close(got, want, 1e-9),
                    "seed {seed} {features:?}: V*({i}, {r:?}) = {got}, brute force {want}"
                );
                checked += 1;
            }
        }
        assert!(close(sol.value, bf.plan_value(0, &bf.start()), 1e-9));
        // The optimal policy, evaluated, has the optimal values.
        let (values, start) = evaluate_values(&m, &ext, &sol).expect("evaluable");
        assert_eq!(start, sol.start);
        for (r, (&v, &w)) in values[0].iter().zip(&sol.v_star[0]).enumerate() {
            assert!(
                close(v, w, 1e-9),
                "seed {seed}: optimal policy at {r} = {v}, optimum {w}"
            );
        }
        // The base model's policy in the extended world: brute force following it.
        let base_grid = Grid::new(&m);
        let base = solve_plan(&m, &base_grid);
        let c = BaseInExt {
            base: &base,
            base_grid: &base_grid,
            ext_grid: &sol.grid,
        };
        let (bvalues, _) = evaluate_values(&m, &ext, &c).expect("evaluable");
        let decide = |i: usize, l: usize, a: usize, q: usize, r: usize| c.decide(i, l, a, q, r);
        let mut bfe = Brute::following(&m, &ext, &decide);
        for r in bfe.all_points() {
            let want = bfe.plan_value(0, &r);
            let got = bvalues[0][bfe.flat(&r)];
            assert!(
                close(got, want, 1e-9),
                "seed {seed}: base policy from {r:?} = {got}, brute force {want}"
            );
            let opt = sol.v_star[0][bfe.flat(&r)];
            assert!(
                got <= opt + 1e-9 * opt.abs().max(1.0),
                "seed {seed}: base policy {got} above the optimum {opt}"
            );
        }
        // Does the extension change the optimum anywhere (against the base model's
        // optimum at the same start inside the base grid)?
        let changed = bf.all_points().iter().any(|r| {
            let inside = r.iter().zip(&base_grid.dims).all(|(x, d)| x < d);
            inside
                && !close(
                    sol.v_star[0][bf.flat(r)],
                    base.v_star[0][base_grid.flat(r)],
                    1e-9,
                )
        });
        differs += usize::from(changed);
    }
    assert!(checked > 1000, "{checked}");
    // The extension must change the optimum on some random missions, or the test would
    // not be testing it (many random missions are degenerate: nothing fits, or no
    // failure outcome is worth retrying; the example missions show large effects).
    println!("{features:?}: the extension changed the optimum on {differs} of {MISSIONS} missions");
    assert!(
        differs as u64 >= MISSIONS / 50,
        "{features:?}: the extension changed the value on only {differs} missions"
    );
}

#[test]
fn renewable_matches_brute_force() {
    check(
        Features {
            renew: true,
            abort: false,
            retries: false,
        },
        0x1000,
    );
}

#[test]
fn abort_matches_brute_force() {
    check(
        Features {
            renew: false,
            abort: true,
            retries: false,
        },
        0x2000,
    );
}

#[test]
fn retries_match_brute_force() {
    check(
        Features {
            renew: false,
            abort: false,
            retries: true,
        },
        0x3000,
    );
}

#[test]
fn all_extensions_together_match_brute_force() {
    check(ALL, 0x4000);
}
