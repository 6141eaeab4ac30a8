//! Heap tuning for one-shot processes that touch megabytes once (`rover solve`; why
//! it keeps this: `src/oneshot.rs`).
//!
//! Every first touch of a fresh 4 KiB anonymous page is a page fault, while a 2 MiB
//! transparent huge page faults in at once, for a fraction of the cost per byte. A
//! one-shot process exits right after printing, so memory it frees is never worth
//! giving back to the kernel.

use std::sync::Once;

/// glibc's largest accepted `M_MMAP_THRESHOLD` on 64-bit (`4 * 1024 * 1024 *
/// sizeof(long)`): blocks below it come from the heap (so from its huge-page part,
/// see [`huge_page_heap`]) and a freed one is reused instead of unmapped.
const MMAP_THRESHOLD: i32 = 32 << 20;

/// Address space reserved past the heap top at each heap extension: the part
/// [`huge_page_heap`] advises. Reserving touches no page; big solves stay below it.
const TOP_PAD: i32 = 256 << 20;

/// glibc's default `M_TOP_PAD` (128 KiB).
const DEFAULT_TOP_PAD: i32 = 128 << 10;

/// Transparent huge page size on x86-64.
const HUGE_PAGE: usize = 2 << 20;

/// Make glibc malloc keep what a one-shot process frees: no `munmap` of big blocks
/// and no heap trimming (both only make the next big block fault its pages in
/// again), and one arena for all threads, the main heap, which [`huge_page_heap`]
/// backs with huge pages: a second thread's own arena would be faulted in 4 KiB at a
/// time. Every malloc past the thread cache takes that arena's lock, so the code that
/// runs on several cores keeps its allocations few (outcome rows hold their amounts
/// inline; the solver's discretisation and runs allocate per level, not per branch).
pub fn keep_freed_memory() {
    let arenas = 1;
    // SAFETY: `mallopt` only changes malloc's tuning parameters; it takes malloc's
    // lock, and a value it does not accept is refused (status 0) with no effect.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_ARENA_MAX, arenas);
    }
}

/// Extend the heap by [`TOP_PAD`] now, advise the extension for transparent huge
/// pages, and start the blocks allocated from now on at its first huge page, so a
/// big solve faults its memory in 2 MiB at a time. Once per process; calls
/// [`keep_freed_memory`] first (a trimmed top would give the extension back). Only
/// worth it when the process goes on to touch megabytes.
pub fn huge_page_heap() {
    static DONE: Once = Once::new();
    DONE.call_once(|| {
        keep_freed_memory();
        // SAFETY: `sbrk(0)` only reads the program break and `mallinfo2` only reads
        // malloc's statistics. The spacer is malloc's own block, never freed unless
        // it is not where expected (it then is freed at once). `madvise(MADV_HUGEPAGE)`
        // changes how the pages of a range are backed, never their contents, and the
        // range lies inside the heap mapping (between two program breaks); if it
        // fails, pages stay 4 KiB.
        unsafe {
            libc::mallopt(libc::M_TOP_PAD, TOP_PAD);
            let start = libc::sbrk(0) as usize;
            // malloc's top chunk, the free end of the heap: [start - top, start).
            let top = libc::mallinfo2().keepcost;
            if start == usize::MAX || top > start {
                return;
            }
            let top_start = start - top;
            // The first huge page at least one page above the heap end and 1 MiB
            // above the top chunk. A block filling the top chunk up to it makes malloc
            // extend the heap (by the block's excess plus the pad), and the header
            // malloc then writes past the block, like every block allocated after it,
            // starts just below `lo`: no 4 KiB page inside the advised range is touched
            // before the advice. At 1 MiB the block is bigger than any free block a
            // small parse leaves, so it does come from the top chunk.
            let mut lo = (start + 4096).next_multiple_of(HUGE_PAGE);
            if lo - top_start < 1 << 20 {
                lo += HUGE_PAGE;
            }
            let spacer = std::hint::black_box(libc::malloc(lo - top_start - 64));
            let end = libc::sbrk(0) as usize;
            if end.wrapping_sub(start) < TOP_PAD as usize {
                // No such extension (heap not growable, strict overcommit): go back to
                // glibc's default pad rather than ask for 256 MiB at every growth.
                libc::mallopt(libc::M_TOP_PAD, DEFAULT_TOP_PAD);
            }
            let hi = end & !(HUGE_PAGE - 1);
            if spacer as usize != top_start + 16 || hi <= lo {
                libc::free(spacer);
                return;
            }
            libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
        }
    });
}
