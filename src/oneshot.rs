//! How `rover solve` sets up its process for the solve it runs once and exits.
//!
//! This is the one place that says which process tuning `rover solve` keeps and why.
//! Its performance goal is the solve as measured inside the process (the `seconds` of
//! `--json`, compared with the third-party solver's own solve: `bench/README.md`),
//! not the start of the process, so only what makes that solve faster is kept:
//!
//! - **Memory.** A big solve spends much of its time faulting fresh pages in: its
//!   value and policy arrays are megabytes, touched once. Freed memory is kept
//!   rather than given back to the kernel (the next array would fault it in again),
//!   and a big solve's heap is backed by transparent huge pages (one fault per 2 MiB
//!   instead of one per 4 KiB). A small solve keeps 4 KiB pages: zeroing a huge page
//!   costs more than the few pages it needs. See `rover_model::heap`.
//! - **Threads.** The solver's pool is built for the size of the mission: none for a
//!   small one, the calling thread alone below [`THREADED_VALUES`] (waking a worker
//!   for every level costs more than a level's work), every core above. The calling
//!   thread is worker 0, so it works during the parallel loops instead of waiting.
//!
//! Start-up shortcuts that only shortened the process (a hand-written argument
//! parser, a statically linked non-PIE executable, thread pinning) are not used: a
//! user of `rover solve` does not gain from them in the solve itself.

use std::sync::OnceLock;

pub use rover_model::heap::{huge_page_heap, keep_freed_memory};

/// Mission files at least this big use huge pages from the start: parsing them
/// fills several MiB, which the solve then reuses.
pub const HUGE_FILE_BYTES: u64 = 64 << 10;

/// Solves whose value array over all qualities (`grid points x quality levels` f64s)
/// is at least this big use huge pages for the solve: the solver's few working arrays
/// of that size then fill most of a huge page.
pub const HUGE_VALUE_BYTES: usize = 128 << 10;

/// `grid points x quality levels` from which the solver may run a level on several
/// threads (a level's reachable rows x states): below it the pool would never be
/// used, so it is not started.
pub use rover_solver::solve::PARALLEL_STATES;

/// `grid points x quality levels` from which the solver's parallel levels get more
/// than the calling thread. Below it a level is about a tenth of a millisecond of
/// work, less than starting a worker and waking it for each level costs.
pub const THREADED_VALUES: usize = 1 << 17;

/// Build the solver's pool, with the calling thread as worker 0 and `threads` threads
/// in all (0: rayon's default count), and keep it for the life of the process. The
/// calling thread stays registered as that pool's worker, so the parallel loops it
/// runs (the discretisation and the levels) use the pool without `install`, and
/// with 1 no thread is started at all (parallel loops run inline). A no-op after the
/// first call.
pub fn solver_pool(threads: usize) {
    static POOL: OnceLock<Option<rayon::ThreadPool>> = OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .use_current_thread()
            .build()
            .ok()
    });
}
