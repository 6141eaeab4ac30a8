//! Compiler benchmarks behind `rover bench compile` (issue 3): the paper's Figure 2
//! sweep on a generated instance, scaling figures, the machine's FMA peak, peak memory,
//! and the export of a mission flattened to an explicit MDP for third-party solvers.
//! Benchmarks only: nothing here is a timed test.

pub mod figure2;
pub mod machine;
pub mod mdp_export;
pub mod plot;
pub mod scaling;
pub mod toml_out;

use std::time::Instant;

/// Median of `repeats` timings of `f` (seconds) and the last result.
pub fn median_time<T>(repeats: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::with_capacity(repeats.max(1));
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let out = f();
        times.push(t.elapsed().as_secs_f64());
        last = Some(out);
    }
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], last.expect("at least one run"))
}
