//! `retries = "unbounded"` against the brute force of `ext_common` with a large bound
//! `K`: the bounded optima increase with `K` and never pass the unbounded optimum, and
//! where every failure probability is at most 0.6 the bound `K = 40` is within
//! `0.6^41` (about 1e-9) of it — the brute force converging to the fixed point.

mod ext_common;

use ext_common::{close, random_ext, random_mission, rng, Brute, Features};
use rover_model::mission::Extensions;
use rover_model::Mission;
use rover_solver::extended::{evaluate_values, solve};

const MISSIONS: u64 = 300;
const BIG_K: u32 = 40;

/// The unbounded extension (every level the random extension gave retries) and the
/// same with a bound `k` instead, for the brute force.
fn pair(ext: &Extensions) -> (Extensions, impl Fn(u32) -> Extensions + '_) {
    let mut unb = ext.clone();
    for le in unb.activities.iter_mut().flatten() {
        if le.retries > 0 {
            le.retries = 0;
            le.unbounded = true;
        }
    }
    let bounded = move |k: u32| {
        let mut b = ext.clone();
        for le in b.activities.iter_mut().flatten() {
            if le.retries > 0 {
                le.retries = k;
            }
        }
        b
    };
    (unb, bounded)
}

/// Largest failure probability (rows of output quality 0) of a declared module of an
/// unbounded level; 1 when such a level allows abort (any row may fail).
fn max_failure(m: &Mission, ext: &Extensions) -> f64 {
    let mut worst: f64 = 0.0;
    for (a, act) in m.activities.iter().enumerate() {
        for (l, level) in act.levels.iter().enumerate() {
            let le = &ext.activities[a][l];
            if !le.unbounded {
                continue;
            }
            if le.abort && !level.modules.is_empty() {
                return 1.0;
            }
            for module in &level.modules {
                for q in 0..m.quality_levels {
                    let p: f64 = module
                        .outcomes_from(q)
                        .filter(|o| o.q == 0)
                        .map(|o| o.p)
                        .sum();
                    worst = worst.max(p);
                }
            }
        }
    }
    worst
}

#[test]
fn unbounded_retries_are_the_limit_of_the_brute_force() {
    let features = Features {
        renew: true,
        abort: true,
        retries: true,
    };
    let (mut strong, mut with_retry, mut differs) = (0, 0, 0);
    for seed in 0..MISSIONS {
        let mut g = rng(seed ^ 0x5000);
        let m = random_mission(&mut g, seed % 3 == 0);
        let ext = random_ext(&mut g, &m, features);
        let (unb, bounded) = pair(&ext);
        if !unb.activities.iter().flatten().any(|l| l.unbounded) {
            continue;
        }
        with_retry += 1;
        let sol = solve(&m, &unb).expect("solvable");
        let pmax = max_failure(&m, &unb);
        let tight = pmax <= 0.6;
        strong += usize::from(tight);
        let b1 = bounded(1);
        let b4 = bounded(4);
        let bk = bounded(BIG_K);
        let mut bf1 = Brute::new(&m, &b1);
        let mut bf4 = Brute::new(&m, &b4);
        let mut bfk = Brute::new(&m, &bk);
        let mut changed = false;
        for r in bfk.all_points() {
            let got = sol.v_star[0][bfk.flat(&r)];
            let (v1, v4, vk) = (
                bf1.plan_value(0, &r),
                bf4.plan_value(0, &r),
                bfk.plan_value(0, &r),
            );
            let tol = 1e-9 * got.abs().max(1.0);
            assert!(
                v1 <= v4 + tol && v4 <= vk + tol && vk <= got + tol,
                "seed {seed} at {r:?}: K=1 {v1}, K=4 {v4}, K={BIG_K} {vk}, unbounded {got}"
            );
            if tight {
                assert!(
                    close(got, vk, 1e-8),
                    "seed {seed} at {r:?}: unbounded {got}, K={BIG_K} {vk} (failure p <= {pmax})"
                );
            }
            changed |= !close(v1, got, 1e-9);
        }
        differs += usize::from(changed);
        // The optimal policy, evaluated as a controller, has the optimal values.
        let (values, _) = evaluate_values(&m, &unb, &sol).expect("evaluable");
        for (r, (&v, &w)) in values[0].iter().zip(&sol.v_star[0]).enumerate() {
            assert!(
                close(v, w, 1e-9),
                "seed {seed}: policy at {r} = {v}, optimum {w}"
            );
        }
    }
    println!(
        "{with_retry} missions with unbounded levels, {strong} checked to 1e-8 against K={BIG_K}, \
         {differs} where unbounded beats K=1"
    );
    assert!(with_retry > MISSIONS as usize / 4, "{with_retry}");
    assert!(strong > 20, "{strong}");
    assert!(differs > 5, "{differs}");
}
