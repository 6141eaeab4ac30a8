//! Time the mission loader on files: `load` (read, `toml_edit`, the walker that checks
//! every rule, the factored modules' products), first call and best of 20 after it,
//! and `toml_edit`'s parse alone.
//! The first call is what a fresh `rover solve` process pays, less the page faults of
//! a fresh process.
//!
//!     cargo run --release -p rover-model --example parse_time -- FILE.toml...
use std::time::Instant;

use rover_model::mission::load;

fn main() {
    for path in std::env::args().skip(1) {
        let bytes = std::fs::metadata(&path).map_or(0, |m| m.len());
        let mut times = Vec::new();
        let mut rows = 0;
        for _ in 0..21 {
            let t = Instant::now();
            let m = load(std::path::Path::new(&path));
            times.push(t.elapsed().as_secs_f64() * 1e3);
            match m {
                Ok(m) => {
                    rows = m
                        .activities
                        .iter()
                        .flat_map(|a| &a.levels)
                        .flat_map(|l| &l.modules)
                        .map(|md| md.outcomes.len())
                        .sum();
                }
                Err(e) => {
                    eprintln!("{e}");
                    std::process::exit(1);
                }
            }
        }
        // The TOML parse alone (the rest of `load` is the walker and the products).
        let text = std::fs::read_to_string(&path).expect("read above");
        let toml = (0..5)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(toml_edit::ImDocument::parse(text.clone()).is_ok());
                t.elapsed().as_secs_f64() * 1e3
            })
            .fold(f64::INFINITY, f64::min);
        let first = times[0];
        let best = times[1..].iter().copied().fold(f64::INFINITY, f64::min);
        println!(
            "{path}: {bytes} bytes, {rows} outcome rows: load first {first:.2} ms, best {best:.2} ms \
             (of which toml_edit's parse, best of 5: {toml:.2} ms)"
        );
    }
}
