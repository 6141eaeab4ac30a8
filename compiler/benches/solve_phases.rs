//! `cargo bench -p rover-compiler --bench solve_phases`: where the time of the unit-1
//! Figure 2 solve goes (discretisation, terminal, backward pass), median of 7.

use std::time::Instant;

use rover_compiler::bench::figure2::fine_mission;
use rover_compiler::pru::discretise;
use rover_compiler::solve::{plan_backups, solve_plan_terminal, solve_pru};
use rover_model::Grid;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let m = fine_mission();
    let grid = Grid::new(&m);
    let (mut d, mut t, mut s) = (Vec::new(), Vec::new(), Vec::new());
    let mut backups = 0;
    for _ in 0..7 {
        let a = Instant::now();
        let prus = discretise(&m, &grid);
        d.push(a.elapsed().as_secs_f64());
        let a = Instant::now();
        let w = solve_plan_terminal(&prus[0], 1.0, &vec![0.0; grid.len()]);
        t.push(a.elapsed().as_secs_f64());
        let a = Instant::now();
        let sol = solve_pru(&prus[0], &grid, &w);
        s.push(a.elapsed().as_secs_f64());
        std::hint::black_box(sol);
        backups = plan_backups(&m, &prus, &grid);
    }
    let solve = median(s);
    println!(
        "discretise {:.2} ms, terminal {:.2} ms, backward {:.2} ms ({:.3e} backups/s)",
        median(d) * 1e3,
        median(t) * 1e3,
        solve * 1e3,
        backups as f64 / solve
    );
}
