//! Process tuning for `rover solve`, a one-shot command that outside programs time as
//! a whole process (issue 3).
//!
//! On the target VM (Firecracker) every first touch of a fresh 4 KiB anonymous page
//! costs ~3.7 us, while a 2 MiB transparent huge page faults in for ~0.25 ms (0.5 us
//! per 4 KiB): a big solve spends more time faulting pages in than solving, and a
//! small one would lose to a huge page that zeroes 2 MiB to use a few KiB. Starting
//! threads is not free either. A one-shot process exits right after printing, so
//! memory it frees is never worth giving back to the kernel.

pub use rover_model::heap::{huge_page_heap, keep_freed_memory};

/// Mission files at least this big use huge pages from the start: parsing them fills
/// several MiB (figure2-unit2, 1.5 MB: 3,300 page faults with 4 KiB pages, 600 with
/// huge pages).
pub const HUGE_FILE_BYTES: u64 = 64 << 10;

/// Solves whose value array over all qualities (`grid points x quality levels` f64s)
/// is at least this big use huge pages for the solve: the solver's few working arrays
/// of that size then fill most of a huge page (risky: 184 KB, 3 arrays, 135 faults).
pub const HUGE_VALUE_BYTES: usize = 128 << 10;

/// `grid points x quality levels` from which the solver may run a level on several
/// threads (a level's reachable rows x states): below it the pool would never be
/// used, so it is not started.
pub use rover_compiler::solve::PARALLEL_STATES;

/// `grid points x quality levels` from which the solver's parallel levels get more
/// than the calling thread. Below it a level is ~0.1 ms of work, and starting a worker
/// and waking it for each level cost more than the second core gives: single-threaded
/// whole processes were faster on the 2-core VM for risky (23,004: 3.2 vs 3.8 ms),
/// tight-long (30,805: 8.3 vs 10.3 ms) and figure2-unit5 (42,021: 9.7 vs 10.2 ms);
/// sol-100 (189,100) was faster with both cores.
pub const THREADED_VALUES: usize = 1 << 17;

/// Make the calling thread worker 0 of a rayon pool of `threads` threads in all (0:
/// rayon's default count), for the rest of the process: every parallel loop this
/// thread starts runs in that pool. Compared with the global pool rayon builds
/// lazily: one thread fewer to start, the calling thread works instead of sleeping
/// until the workers are done, and with 1 no thread is started at all (parallel
/// loops run inline). A no-op if the calling thread is in a pool already.
///
/// Not `build_global`: it waits until every worker thread has started, and on the
/// 2-core VM waking the idle second vCPU for a new thread took 0.5-3.4 ms, most of a
/// 4.5 ms `rover solve` of figure2-unit2. This pool's workers join whenever they get
/// to run and steal work then; until they do, the calling thread does it all.
pub fn solver_pool(threads: usize) {
    if let Ok(pool) = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .use_current_thread()
        .build()
    {
        // The calling thread stays the pool's worker 0 until the process exits, so the
        // pool must too: dropping it would stop the other workers.
        std::mem::forget(pool);
    }
}
