//! Time the mission loader on files: `load` (the file mapped, then the fast path; what
//! `rover solve` calls), the fast path alone on text in memory, `parse_extended_str`
//! and the full `toml_edit` loader, best of 5 each (issue 3). Warm numbers: a fresh
//! process also pays a page fault for every fresh page the loader touches.
//!
//!     cargo run --release -p rover-model --example parse_time -- FILE.toml...
use std::time::Instant;

use rover_model::mission::{load, parse_extended_str, parse_str_fast, parse_str_full};

fn best_of_5<T>(mut f: impl FnMut() -> T) -> f64 {
    (0..5)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    for path in std::env::args().skip(1) {
        let text = std::fs::read_to_string(&path).expect("readable file");
        let loaded = best_of_5(|| load(std::path::Path::new(&path)).is_ok());
        let fast = best_of_5(|| parse_str_fast(&text, &path).is_some());
        let took = parse_str_fast(&text, &path).is_some();
        let ext = best_of_5(|| parse_extended_str(&text, &path).is_ok());
        let full = best_of_5(|| parse_str_full(&text, &path).is_ok());
        println!(
            "{path}: {} bytes; load {:.2} ms; fast path {} {:.2} ms ({:.0} MB/s); parse_extended_str {:.2} ms; full loader {:.1} ms",
            text.len(),
            loaded * 1e3,
            if took { "took it in" } else { "gave up after" },
            fast * 1e3,
            text.len() as f64 / fast / 1e6,
            ext * 1e3,
            full * 1e3
        );
    }
}
