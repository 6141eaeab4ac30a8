//! Process tuning for `rover solve`, a one-shot command that outside programs time as
//! a whole process (issue 3).
//!
//! On the target VM (Firecracker) every first touch of a fresh 4 KiB anonymous page
//! costs ~3.7 us, while a 2 MiB transparent huge page faults in for ~0.25 ms (0.5 us
//! per 4 KiB): a big solve spends more time faulting pages in than solving, and a
//! small one would lose to a huge page that zeroes 2 MiB to use a few KiB. Starting
//! threads is not free either. A one-shot process exits right after printing, so
//! memory it frees is never worth giving back to the kernel.

use std::sync::{Arc, Mutex, OnceLock, PoisonError};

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
pub use rover_solver::solve::PARALLEL_STATES;

/// `grid points x quality levels` from which the solver's parallel levels get more
/// than the calling thread. Below it a level is ~0.1 ms of work, and starting a worker
/// and waking it for each level cost more than the second core gives: single-threaded
/// whole processes were faster on the 2-core VM for risky (23,004: 3.2 vs 3.8 ms),
/// tight-long (30,805: 8.3 vs 10.3 ms) and figure2-unit5 (42,021: 9.7 vs 10.2 ms);
/// sol-100 (189,100) was faster with both cores.
pub const THREADED_VALUES: usize = 1 << 17;

/// Build the solver's pool, with the calling thread as worker 0 and `threads` threads
/// in all (0: rayon's default count), and keep it for the life of the process. The
/// calling thread stays registered as that pool's worker, so the parallel loops it
/// runs (the parse, discretisation and levels) use the pool without `install`.
/// Compared with the pool rayon builds lazily: one thread fewer to start, the calling
/// thread works instead of sleeping until the workers are done, and with 1 no thread
/// is started at all (parallel loops run inline). A no-op after the first call.
///
/// The workers are started on the other cores ([`spawn_on_other_cores`]) and not
/// waited for. On the 2-core VM a new thread is queued on its creator's core: it
/// started 0.10 ms after spawn while the creator slept, but 2.1-2.8 ms after while the
/// creator kept working, the idle core not taking it (`/tmp` microbenchmark, medians of
/// 60 processes). So rayon's `build_global`, which waits for every worker, was the
/// better of the two plain pools (a non-waiting one left the parse's second half
/// 0.7-1.3 ms late), and its wait still cost the calling thread ~0.3 ms. Placed on the
/// other core from the start, the worker started 0.10 ms after spawn with the creator
/// busy meanwhile. Against `build_global`, whole `rover solve` processes took 5.87
/// against 6.97 ms on figure2-unit2 and 6.22 against 7.30 ms on unit1 (61 and 41
/// alternating runs, a busy host).
pub fn solver_pool(threads: usize) {
    static POOL: OnceLock<Option<rayon::ThreadPool>> = OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(if threads == 0 {
                default_threads()
            } else {
                threads
            })
            .use_current_thread()
            .spawn_handler(spawn_on_other_cores)
            .build()
            .ok()
    });
}

/// The cores this process may run on, as `nproc` counts them; 0 (rayon's default,
/// `available_parallelism`) if they cannot be read or `RAYON_NUM_THREADS` is set.
/// `available_parallelism` also reads the cgroup's CPU quota, 15 system calls through
/// `/proc/self/cgroup` and `/sys/fs/cgroup` (~60 us of a ~3 ms process); a quota below
/// the allowed cores only time-slices the threads, which split their work by stealing.
fn default_threads() -> usize {
    if std::env::var_os("RAYON_NUM_THREADS").is_some() {
        return 0;
    }
    affinity::current().map_or(0, |set| affinity::count(&set))
}

/// rayon's spawn handler: a std thread that runs `worker`, allowed at first only on
/// the cores other than the calling thread's, and on all of this process's cores
/// again once it runs. The scheduler then places it on an idle core at once rather
/// than behind its busy creator. Where the cores cannot be read or there is no other
/// one, the thread is started unpinned.
///
/// The new thread often runs before its creator pins it (33 of 40 figure2-unit2
/// processes): a thread that already runs is left unpinned, and a pinned one unpins
/// itself when it runs, so it never stays pinned. Left pinned (the first version of
/// this), a worker woken between two parallel loops could only run on its one core:
/// whole processes were 0.4-0.7 ms slower (figure2-unit2 4.49 and 5.72 ms against 4.06
/// and 5.00, unit1 7.00 against 6.51; alternating runs, a busy host).
fn spawn_on_other_cores(worker: rayon::ThreadBuilder) -> std::io::Result<()> {
    let allowed = affinity::current();
    let elsewhere = allowed.as_ref().and_then(affinity::without_current_core);
    let placement = Arc::new(Mutex::new(Placement::New));
    let mut builder = std::thread::Builder::new();
    if let Some(size) = worker.stack_size() {
        builder = builder.stack_size(size);
    }
    let handle = {
        let placement = Arc::clone(&placement);
        builder.spawn(move || {
            let mut p = placement.lock().unwrap_or_else(PoisonError::into_inner);
            if let (Placement::Pinned, Some(all)) = (*p, &allowed) {
                affinity::set_own(all);
            }
            *p = Placement::Running;
            drop(p);
            worker.run()
        })?
    };
    if let Some(cores) = &elsewhere {
        let mut p = placement.lock().unwrap_or_else(PoisonError::into_inner);
        if *p == Placement::New {
            affinity::set_for(&handle, cores);
            *p = Placement::Pinned;
        }
    }
    Ok(())
}

/// Where a new worker stands (see [`spawn_on_other_cores`]): not yet running, pinned
/// by its creator before it ran, or running.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Placement {
    New,
    Pinned,
    Running,
}

/// CPU affinity masks through `sched_getaffinity` and `pthread_setaffinity_np`.
/// Failures only lose the placement, never correctness, so they are not reported.
mod affinity {
    use std::os::unix::thread::JoinHandleExt;

    const SIZE: usize = std::mem::size_of::<libc::cpu_set_t>();

    /// The calling thread's allowed cores.
    pub fn current() -> Option<libc::cpu_set_t> {
        // SAFETY: `cpu_set_t` is a plain bit array, valid zeroed; `sched_getaffinity`
        // writes at most `SIZE` bytes into it.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        (unsafe { libc::sched_getaffinity(0, SIZE, &mut set) } == 0).then_some(set)
    }

    /// The number of cores in `set`.
    pub fn count(set: &libc::cpu_set_t) -> usize {
        // SAFETY: counting only reads the set.
        let n = unsafe { libc::CPU_COUNT(set) };
        usize::try_from(n).unwrap_or(0)
    }

    /// `allowed` without the core the calling thread runs on, if any core is left.
    pub fn without_current_core(allowed: &libc::cpu_set_t) -> Option<libc::cpu_set_t> {
        // SAFETY: `sched_getcpu` only reads the current core's number.
        let cpu = unsafe { libc::sched_getcpu() };
        let cpu = usize::try_from(cpu)
            .ok()
            .filter(|&c| c < libc::CPU_SETSIZE as usize)?;
        let mut set = *allowed;
        // SAFETY: `cpu` is below `CPU_SETSIZE`, inside the set.
        unsafe { libc::CPU_CLR(cpu, &mut set) };
        (count(&set) > 0).then_some(set)
    }

    /// Allow the calling thread the cores of `set`.
    pub fn set_own(set: &libc::cpu_set_t) {
        // SAFETY: `set` is a valid mask of `SIZE` bytes; 0 names the calling thread.
        unsafe { libc::sched_setaffinity(0, SIZE, set) };
    }

    /// Allow the thread of `handle` (still running or not yet started: a handle that
    /// has not been joined keeps its pthread id valid) the cores of `set`.
    pub fn set_for<T>(handle: &std::thread::JoinHandle<T>, set: &libc::cpu_set_t) {
        // SAFETY: the pthread id comes from a live, unjoined handle; `set` is a valid
        // mask of `SIZE` bytes.
        unsafe { libc::pthread_setaffinity_np(handle.as_pthread_t(), SIZE, set) };
    }
}
