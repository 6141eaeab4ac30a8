//! `cargo bench -p rover-bench --bench solve_phases`: where the time of the unit-1
//! Figure 2 solve goes: discretisation (every row, and reachable rows only), then the backward pass as `rover solve` runs
//! it (separable last level, policy as runs), once with fresh memory as in a one-shot
//! process and once reusing the workspace (memory warm: the kernels alone), and the
//! same pass with every level through the dense kernel (no level held as runs,
//! `solve::steps`). Medians of `REPEATS` (default 15) in one process; `UNIT=u` for the
//! sweep's coarser instances.

use std::time::Instant;

use rover_bench::figure2::{coarse_mission, fine_mission};
use rover_model::Grid;
use rover_solver::pru::{discretise, discretise_reachable};
use rover_solver::solve::{
    plan_backups, plan_fmas, solve_pru_separable_runs_in, tie_tolerance, Separable, Workspace,
};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let unit: u64 = std::env::var("UNIT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let m = if unit == 1 {
        fine_mission()
    } else {
        coarse_mission(&fine_mission(), unit)
    };
    let grid = Grid::new(&m);
    let n: usize = std::env::var("REPEATS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(15);
    let prus = discretise(&m, &grid);
    let pru = &prus[0];
    let g = vec![0.0; grid.len()];
    let u = pru.reward.clone();
    let tol = tie_tolerance(&u);
    let mut warm = Workspace::default();
    let mut warm_dense = Workspace::dense_only();
    let (mut d, mut dr, mut fresh, mut reused) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut dense = Vec::new();
    for _ in 0..n {
        let a = Instant::now();
        std::hint::black_box(discretise(&m, &grid));
        d.push(a.elapsed().as_secs_f64());
        let a = Instant::now();
        std::hint::black_box(discretise_reachable(&m, &grid));
        dr.push(a.elapsed().as_secs_f64());
        for (ws, times) in [
            (&mut Workspace::default(), &mut fresh),
            (&mut warm, &mut reused),
            (&mut warm_dense, &mut dense),
        ] {
            let mut value0 = Vec::new();
            let a = Instant::now();
            let sol = solve_pru_separable_runs_in(
                pru,
                &grid,
                Separable { u: &u, g: &g },
                tol,
                ws,
                &mut value0,
            );
            times.push(a.elapsed().as_secs_f64());
            std::hint::black_box(sol);
        }
    }
    let (backups, fmas) = (plan_backups(&m, &prus, &grid), plan_fmas(&m, &prus, &grid));
    let (fresh, reused, dense) = (median(fresh), median(reused), median(dense));
    println!(
        "unit {unit}: discretise {:.3} ms (reachable rows only, as the solve does: {:.3} ms); backward, fresh memory {:.3} ms, reused {:.3} ms ({:.3e} backups/s); dense kernel only, reused {:.3} ms ({:.3e} backups/s, {:.3e} FMA/s); runs / dense {:.2}",
        median(d) * 1e3,
        median(dr) * 1e3,
        fresh * 1e3,
        reused * 1e3,
        backups as f64 / reused,
        dense * 1e3,
        backups as f64 / dense,
        fmas as f64 / dense,
        reused / dense,
    );
}
