//! Compiler benchmarks behind `rover bench compile`: the paper's Figure 2
//! sweep on a generated instance, scaling figures, the machine's FMA peak, peak memory
//! and the Figure 2 plot (the MDP export for third-party solvers is
//! `rover_solver::mdp_export`).
//! Benchmarks only: nothing here is a timed test.

pub mod figure2;
pub mod machine;
pub mod plot;
pub mod scaling;
pub mod toml_out;

use std::time::Instant;

// The benchmarks name the solver's modules from the crate root.
use rover_solver::{evaluate, pru, solve};

/// Median of `repeats` timings of `f` (wall seconds) and the last result.
pub fn median_time<T>(repeats: usize, f: impl FnMut() -> T) -> (f64, T) {
    let (wall, _cpu, out) = median_times(repeats, f);
    (wall, out)
}

/// Median wall seconds, the process CPU seconds (user + system, all threads) of that
/// median run, and the last result. On a shared, loaded machine the wall time
/// includes waiting for a core; the CPU time does not.
pub fn median_times<T>(repeats: usize, mut f: impl FnMut() -> T) -> (f64, f64, T) {
    let mut times = Vec::with_capacity(repeats.max(1));
    let mut last = None;
    for _ in 0..repeats.max(1) {
        // drop the previous result first so peak memory reflects one solution
        drop(last.take());
        let c = machine::cpu_seconds();
        let t = Instant::now();
        let out = f();
        times.push((t.elapsed().as_secs_f64(), machine::cpu_seconds() - c));
        last = Some(out);
    }
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (wall, cpu) = times[times.len() / 2];
    (wall, cpu, last.expect("at least one run"))
}
