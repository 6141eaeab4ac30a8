//! Theorem 3, state by state: the OC-policy of the first activity, built from the exact
//! opportunity cost for a start vector `r_start`, has the optimal values (up to the
//! constant `V*(1, r_start)`) at every state `[l, q, r]`, and takes the optimal
//! decision wherever the optimum is unique by a margin (checked against the brute
//! force's own per-module values).

mod solver_common;

use proptest::prelude::*;
use rover_model::Grid;
use rover_solver::oc::oc_terminal;
use rover_solver::pru::discretise;
use rover_solver::solve::{solve_plan, solve_plan_terminal, solve_pru_levels};
use solver_common::{close, random_mission, Brute};

fn theorem3(seed: u64) -> Result<usize, TestCaseError> {
    let m = random_mission(seed);
    let grid = Grid::new(&m);
    let sol = solve_plan(&m, &grid);
    let prus = discretise(&m, &grid);
    let e = &m.plan[0];
    let pru = &prus[e.activity];
    let v_next = &sol.v_star[1];
    let states = grid.len();
    let opt = solve_pru_levels(pru, &grid, &solve_plan_terminal(pru, e.weight, v_next));
    let mut bf = Brute::new(&m);
    let mut unique_checked = 0;
    for r_start in 0..states {
        let c = v_next[r_start];
        let oc = solve_pru_levels(pru, &grid, &oc_terminal(pru, e.weight, v_next, r_start));
        for l in 0..=pru.level_count() {
            for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
                for r in 0..states {
                    let a = oc.values[l][q * states + r] + c;
                    let b = opt.values[l][q * states + r];
                    prop_assert!(
                        close(a, b, 1e-9),
                        "seed {seed} r_start {r_start} [{l},{q},{r}]: {a} vs {b}"
                    );
                }
            }
        }
        // decisions on the states reachable from r_start, where the optimum is unique
        let corner = grid.unflat(r_start);
        for r in (0..states).filter(|&r| grid.unflat(r).iter().zip(&corner).all(|(x, c)| x <= c)) {
            let point = grid.unflat(r);
            for l in 0..pru.level_count() {
                for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
                    let mut vals: Vec<(usize, f64)> = (0..pru.levels[l].modules.len())
                        .filter_map(|j| bf.module_value(0, l, q, &point, j).map(|v| (j, v)))
                        .collect();
                    vals.sort_by(|x, y| y.1.total_cmp(&x.1));
                    let unique =
                        vals.len() == 1 || vals[0].1 - vals[1].1 > 1e-7 * vals[0].1.abs().max(1.0);
                    if unique {
                        let want = vals[0].0 as u8;
                        prop_assert_eq!(oc.policy.decide(l, q, r), want, "seed {} OC-policy", seed);
                        prop_assert_eq!(opt.policy.decide(l, q, r), want, "seed {} optimal", seed);
                        unique_checked += 1;
                    }
                }
            }
        }
    }
    Ok(unique_checked)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn oc_policy_equals_optimal_state_by_state(seed in any::<u64>()) {
        theorem3(seed)?;
    }
}

#[test]
fn theorem3_checks_many_unique_decisions() {
    // guards against the proptest passing vacuously
    let total: usize = (0..50).map(|s| theorem3(s).expect("theorem 3")).sum();
    assert!(total > 500, "only {total} unique decisions checked");
}
