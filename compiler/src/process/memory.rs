//! How the compiler process uses malloc: its buffers are large (plain region tables,
//! exact libraries), and what it frees must leave its resident set, or the process
//! set does not fit a flight computer's memory.

/// Every buffer of 128 KiB or more (a plain region table, 1-2 MB on sol-default; an
/// exact library, 18-25 MB) in a mapping of its own, given back to the kernel when it
/// is freed. glibc's default threshold rises to the size of the largest mapping freed
/// so far (up to 32 MB); from then on such buffers come from the heap, which keeps
/// their pages once they are freed, so the compiler's resident set crept up by every
/// plain table the region choice had made (anytime:16 on sol-default under
/// `--cpu-budget compiler=0.02`: compiler peak 227 MB, 171 MB with the threshold
/// fixed; `bench/RESULTS.md`).
pub fn fixed_mmap_threshold() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets one of malloc's own parameters, before this process
    // starts any thread.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

/// Give malloc's free pages back to the kernel (glibc keeps the top of the heap and
/// the free chunks of every arena resident otherwise).
pub fn trim_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks malloc's own free lists.
    unsafe {
        libc::malloc_trim(0);
    }
}
