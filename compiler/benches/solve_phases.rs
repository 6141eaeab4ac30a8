//! `cargo bench -p rover-compiler --bench solve_phases`: where the time of the unit-1
//! Figure 2 solve goes: discretisation (every row, and reachable rows only), then the backward pass as `rover solve` runs
//! it (separable last level, policy as runs), once with fresh memory as in a one-shot
//! process and once reusing the workspace (memory warm: the kernels alone). Medians of
//! `REPEATS` (default 15) in one process.

use std::time::Instant;

use rover_compiler::bench::figure2::fine_mission;
use rover_compiler::pru::{discretise, discretise_reachable};
use rover_compiler::solve::{
    plan_backups, plan_fmas, solve_pru_separable_runs_in, tie_tolerance, Separable, Workspace,
};
use rover_model::Grid;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let m = fine_mission();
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
    let (mut d, mut dr, mut fresh, mut reused) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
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
    let (fresh, reused) = (median(fresh), median(reused));
    println!(
        "discretise {:.2} ms (reachable rows only, as the solve does: {:.2} ms); backward, fresh memory {:.2} ms, reused {:.2} ms ({:.3e} backups/s, {:.3e} FMA/s)",
        median(d) * 1e3,
        median(dr) * 1e3,
        fresh * 1e3,
        reused * 1e3,
        backups as f64 / reused,
        fmas as f64 / reused,
    );
}
