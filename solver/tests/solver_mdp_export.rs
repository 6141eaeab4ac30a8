//! The explicit MDP that bench/mdptoolbox_compare.py hands to mdptoolbox-hiive is the
//! same problem: finite-horizon backward induction on the exported file (written here
//! as plainly as the toolbox does it: `V <- max_a R[:, a] + P_a V`, `N` times) gives
//! `V*(0, r0)`. Also: the lean plan solve (`solve_plan_policy`, only live value arrays)
//! gives the same policies and `V*(0, ·)` bit for bit as `solve_plan`, and so does the
//! one that holds its policies as runs along r (`solve_plan_runs`).

mod solver_common;

use rover_model::Grid;
use rover_solver::mdp_export;
use rover_solver::pru::discretise;
use rover_solver::solve::{
    solve_plan, solve_plan_policy, solve_plan_runs, solve_plan_terminal, solve_position, solve_pru,
    solve_pru_separable_in, tie_tolerance, Separable, Workspace,
};
use solver_common::{close, random_mission, random_mission_shaped};

struct Csr {
    indptr: Vec<i64>,
    indices: Vec<i32>,
    data: Vec<f64>,
}

struct Read {
    states: usize,
    actions: usize,
    horizon: usize,
    initial: usize,
    p: Vec<Csr>,
    rewards: Vec<f64>,
}

fn take<'a>(b: &mut &'a [u8], n: usize) -> &'a [u8] {
    let (h, t) = b.split_at(n);
    *b = t;
    h
}

fn u64s(b: &mut &[u8]) -> u64 {
    u64::from_le_bytes(take(b, 8).try_into().unwrap())
}

fn parse(mut b: &[u8]) -> Read {
    assert_eq!(take(&mut b, 8), b"RVRMDP2\0");
    let (states, actions, horizon, initial) = (
        u64s(&mut b) as usize,
        u64s(&mut b) as usize,
        u64s(&mut b) as usize,
        u64s(&mut b) as usize,
    );
    let mut p = Vec::new();
    for _ in 0..actions {
        let nnz = u64s(&mut b) as usize;
        let indptr = (0..=states).map(|_| u64s(&mut b) as i64).collect();
        let indices = (0..nnz)
            .map(|_| i32::from_le_bytes(take(&mut b, 4).try_into().unwrap()))
            .collect();
        let data = (0..nnz)
            .map(|_| f64::from_le_bytes(take(&mut b, 8).try_into().unwrap()))
            .collect();
        p.push(Csr {
            indptr,
            indices,
            data,
        });
    }
    let rewards = (0..states * actions)
        .map(|_| f64::from_le_bytes(take(&mut b, 8).try_into().unwrap()))
        .collect();
    assert!(b.is_empty(), "trailing bytes");
    Read {
        states,
        actions,
        horizon,
        initial,
        p,
        rewards,
    }
}

fn backward_induction(m: &Read) -> Vec<f64> {
    let mut v = vec![0.0; m.states];
    for _ in 0..m.horizon {
        let mut next = vec![f64::NEG_INFINITY; m.states];
        for (a, csr) in m.p.iter().enumerate() {
            for (s, best) in next.iter_mut().enumerate() {
                let (lo, hi) = (csr.indptr[s] as usize, csr.indptr[s + 1] as usize);
                let mut q = m.rewards[s * m.actions + a];
                let mut mass = 0.0;
                for k in lo..hi {
                    q += csr.data[k] * v[csr.indices[k] as usize];
                    mass += csr.data[k];
                }
                assert!((mass - 1.0).abs() < 1e-9, "row {s} action {a}: mass {mass}");
                if q > *best {
                    *best = q;
                }
            }
        }
        v = next;
    }
    v
}

#[test]
fn exported_mdp_has_the_solvers_value() {
    let mut checked = 0;
    for seed in 0..150u64 {
        let m = if seed % 5 == 4 {
            random_mission_shaped(seed, true)
        } else {
            random_mission(seed)
        };
        let grid = Grid::new(&m);
        let flat = mdp_export::flatten(&m, &grid).expect("small mission");
        let mut bytes = Vec::new();
        mdp_export::write(&flat, &mut bytes).expect("write to memory");
        let read = parse(&bytes);
        for csr in &read.p {
            for row in csr.indptr.windows(2) {
                let cols = &csr.indices[row[0] as usize..row[1] as usize];
                assert!(
                    cols.windows(2).all(|w| w[0] < w[1]),
                    "sorted, no duplicates"
                );
            }
        }
        let v = backward_induction(&read);
        let sol = solve_plan(&m, &grid);
        let r0 = grid.flat(&grid.point(&m.initial()));
        let want = sol.v_star[0][r0];
        assert!(
            close(v[read.initial], want, 1e-9),
            "seed {seed}: flat MDP {} vs solver {want}",
            v[read.initial]
        );
        checked += 1;
    }
    assert_eq!(checked, 150);
}

#[test]
fn lean_plan_solve_equals_the_full_one() {
    for seed in 0..200u64 {
        let m = if seed % 4 == 3 {
            random_mission_shaped(seed, true)
        } else {
            random_mission(seed)
        };
        let grid = Grid::new(&m);
        let full = solve_plan(&m, &grid);
        let lean = solve_plan_policy(&m, &grid);
        assert_eq!(lean.policies, full.policies, "seed {seed}");
        assert_eq!(lean.states, full.states, "seed {seed}");
        let same = lean
            .value0
            .iter()
            .zip(&full.v_star[0])
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "seed {seed}: V*(0, ·) differs");
        // The plan solve computes the near-tie tolerance without scanning the terminal
        // and never builds the Q x states terminal: solving each position alone
        // through the separable path with the scanned tolerance must agree bit for
        // bit, and the explicit terminal (every outcome a tap) to rounding.
        let prus = discretise(&m, &grid);
        for (i, e) in m.plan.iter().enumerate() {
            let pru = &prus[e.activity];
            let w = solve_plan_terminal(pru, e.weight, &full.v_star[i + 1]);
            let u: Vec<f64> = pru.reward.iter().map(|r| e.weight * r).collect();
            let sep = Separable {
                u: &u,
                g: &full.v_star[i + 1],
            };
            let mut alone_v0 = Vec::new();
            let alone = solve_pru_separable_in(
                pru,
                &grid,
                sep,
                tie_tolerance(&w),
                &mut Workspace::default(),
                &mut alone_v0,
            );
            assert_eq!(alone, full.policies[i], "seed {seed}, position {i}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&alone_v0),
                bits(&full.v_star[i]),
                "seed {seed}, position {i}"
            );
            assert_eq!(
                solve_position(pru, &grid, e.weight, &full.v_star[i + 1]).value0,
                alone_v0,
                "seed {seed}, position {i}"
            );
            let explicit = solve_pru(pru, &grid, &w);
            assert_eq!(
                explicit.policy, full.policies[i],
                "seed {seed}, position {i}"
            );
            for (a, b) in explicit.value0.iter().zip(&full.v_star[i]) {
                assert!(
                    close(*a, *b, 1e-12),
                    "seed {seed}, position {i}: {a} vs {b}"
                );
            }
        }
        let runs = solve_plan_runs(&m, &grid).expect("small grid");
        assert_eq!(runs.value0, lean.value0, "seed {seed}");
        for (r, d) in runs.policies.iter().zip(&full.policies) {
            assert_eq!(
                &r.to_table(),
                d,
                "seed {seed}: runs decode to the dense table"
            );
            assert!(r.bytes() <= 4 * (d.levels * d.qualities + 1) + 5 * d.bytes());
        }
    }
}
