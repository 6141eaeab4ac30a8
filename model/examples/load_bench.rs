//! Times `mission::load` of one file (issue 3): `cargo run --release -p rover-model
//! --example load_bench -- FILE [REPEATS] [THREADS]`. The first load is what a fresh
//! `rover solve` process pays (the process is tuned as `src/oneshot.rs` tunes it for a
//! big file: malloc keeps freed memory, a huge-page heap, the pool with this thread as
//! worker 0); the later ones are the compute cost alone (memory mostly faulted in).
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .expect("usage: load_bench FILE [REPEATS] [THREADS]");
    let repeats: usize = args.next().map_or(20, |s| s.parse().expect("REPEATS"));
    let threads: usize = args.next().map_or(0, |s| s.parse().expect("THREADS"));
    oneshot_heap();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .use_current_thread()
        .build_global()
        .expect("rayon pool");
    let mut times = Vec::new();
    // Each mission is dropped after its timer stops, so that later loads reuse the
    // memory (the compute cost alone); the first one is kept, as `rover solve` does.
    let mut kept = None;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let m = rover_model::mission::load(path.as_ref()).expect("load");
        times.push(t.elapsed().as_secs_f64() * 1e3);
        if kept.is_none() {
            kept = Some(m);
        }
    }
    let hash = kept.as_ref().map_or(0, |m| m.model_hash());
    let first = times[0];
    times.sort_by(f64::total_cmp);
    println!(
        "first {first:.3} ms, min {:.3} ms, median {:.3} ms, hash {hash:016x}",
        times[0],
        times[times.len() / 2]
    );
    std::mem::forget(kept);
}

/// A copy of `src/oneshot.rs`'s `keep_freed_memory` and `huge_page_heap` (the
/// binary's module, not reachable from here), so the first load is timed as in
/// `rover solve`.
fn oneshot_heap() {
    const HUGE_PAGE: usize = 2 << 20;
    // SAFETY: as in `src/oneshot.rs`: malloc tuning, reads of the break and of
    // malloc's statistics, one spacer block, and MADV_HUGEPAGE on a range inside the
    // heap (never changes contents).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(
            libc::M_ARENA_MAX,
            // One arena as `rover solve` (`ARENAS=2`: the second thread gets its own).
            std::env::var("ARENAS").map_or(1, |s| s.parse().unwrap_or(1)),
        );
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
        let start = libc::sbrk(0) as usize;
        let top = libc::mallinfo2().keepcost;
        if start == usize::MAX || top > start {
            return;
        }
        let top_start = start - top;
        let mut lo = (start + 4096).next_multiple_of(HUGE_PAGE);
        if lo - top_start < 1 << 20 {
            lo += HUGE_PAGE;
        }
        let spacer = std::hint::black_box(libc::malloc(lo - top_start - 64));
        let end = libc::sbrk(0) as usize;
        let hi = end & !(HUGE_PAGE - 1);
        if spacer as usize != top_start + 16 || hi <= lo {
            libc::free(spacer);
            return;
        }
        libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
    }
}
