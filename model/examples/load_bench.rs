//! Times `mission::load` of one file (issue 3): `cargo run --release -p rover-model
//! --example load_bench -- FILE [REPEATS] [THREADS]`. The first load is what a fresh
//! `rover solve` process pays (the process is tuned as `rover solve` tunes it for a
//! big file, with `rover_model::heap`: malloc keeps freed memory, a huge-page heap,
//! the pool with this thread as worker 0); the later ones are the compute cost alone
//! (memory mostly faulted in).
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

/// The heap as `rover solve` tunes it for a big file ([`rover_model::heap`]);
/// `ARENAS=n` gives malloc `n` arenas instead of one (to compare).
fn oneshot_heap() {
    rover_model::heap::huge_page_heap();
    if let Some(n) = std::env::var("ARENAS").ok().and_then(|s| s.parse().ok()) {
        // SAFETY: `mallopt` only changes malloc's tuning; a refused value changes nothing.
        unsafe { libc::mallopt(libc::M_ARENA_MAX, n) };
    }
}
