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

/// Build rayon's global pool with the calling thread as worker 0 and `threads`
/// threads in all (0: rayon's default count). Compared with the pool rayon builds
/// lazily: one thread fewer to start, the calling thread works instead of sleeping
/// until the workers are done, and with 1 no thread is started at all (parallel
/// loops run inline). A no-op if the pool exists already.
///
/// `build_global` waits until every worker has started. On the 2-core VM that wait
/// took 0.5-3.4 ms at times (ten runs on a busy host), so a pool that does not wait
/// (`ThreadPoolBuilder::build`, the calling thread as its worker 0) was tried: in
/// another busy spell its second worker then began its share of the parse 0.7-1.3 ms
/// late (figure2-unit1 and unit2, medians of 40 runs), against 0.04 ms after the
/// wait, and whole runs were 0.5-1.2 ms slower. A new thread starts fastest here while the
/// calling thread sleeps and leaves its core free; a bounded wait on a start handler
/// did not get that either. So the pool waits.
pub fn solver_pool(threads: usize) {
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .use_current_thread()
        .build_global();
}
