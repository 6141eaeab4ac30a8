//! The validation family of the region controllers (`region::family`), a fast subset:
//! its missions are valid models, and on a fixed set of seeds `regions:16` with the
//! default estimator keeps at least a floor of the optimum on every mission (exact
//! evaluation; the exact solution is used only to measure). Choosing with the exact
//! value-to-go in place of the estimate must keep nearly all of it: the regions
//! themselves are not what loses value. The full table is
//! `cargo run --release -p rover-solver --example regions_family -- --seeds 0..2`.

use rover_model::Grid;
use rover_solver::region::family::{cells_cap, family_mission, measure, Cell, Length, Tightness};
use rover_solver::region::DEFAULT_ESTIMATOR;

#[test]
fn family_missions_are_valid_models() {
    for cell in Cell::all() {
        for seed in 0..6 {
            let m = family_mission(seed, cell);
            assert_eq!(m.resources.len(), cell.resources);
            let (lo, hi) = cell.length.range();
            assert!((lo..=hi).contains(&m.plan.len()), "{}", m.name);
            assert!((2..=8).contains(&m.quality_levels));
            assert!((1..=6).contains(&m.activities.len()));
            assert!(m.resources.iter().all(|r| (1..=10).contains(&r.step)));
            let grid = Grid::new(&m);
            assert!(grid
                .dims
                .iter()
                .all(|&d| d <= cells_cap(cell.resources) + 1));
            for a in &m.activities {
                assert_eq!(a.reward.len(), m.quality_levels);
                for l in &a.levels {
                    for md in &l.modules {
                        for q in 0..m.quality_levels {
                            let p: f64 = md.outcomes_from(q).map(|o| o.p).sum();
                            assert!((p - 1.0).abs() < 1e-9, "{}: p {p}", m.name);
                        }
                        assert!(md.outcomes.iter().all(|o| o.q < m.quality_levels));
                    }
                }
            }
            // Deterministic: the same seed and cell give the same mission.
            assert_eq!(m, family_mission(seed, cell));
        }
    }
}

/// Exact value of `regions:16` (default estimator) and of the same library choosing
/// with the exact value-to-go, as fractions of the optimum; asserts the floors on each.
fn check_cells(cells: &[Cell], seeds: std::ops::Range<u64>, floor: f64) -> Vec<f64> {
    let mut kept = Vec::new();
    for &cell in cells {
        for seed in seeds.clone() {
            let r = measure(seed, cell, 16, &[DEFAULT_ESTIMATOR], true);
            let exact = r.fractions[0].1;
            let f = r.fractions[1].1;
            eprintln!(
                "{} seed {seed}: myopic {:.4} exact-choice {exact:.4} regions:16 {f:.4}",
                cell.name(),
                r.myopic
            );
            assert!(f <= 1.0 + 1e-9 && exact <= 1.0 + 1e-9, "beat the optimum");
            assert!(
                exact >= 0.985,
                "{} seed {seed}: exact choice {exact:.4}",
                cell.name()
            );
            assert!(
                f >= floor,
                "{} seed {seed}: regions:16 kept {f:.4}",
                cell.name()
            );
            kept.push(f);
        }
    }
    kept
}

/// The short plans (4-12 entries), tight and very tight, 1-3 resources, seeds 0 and 1
/// (12 missions, seconds): where the estimate of a short rest is weakest. Without the
/// choice's look-ahead, k2 very-tight seed 0 (6 entries of 6 types) kept 89.85 % and
/// k1 very-tight seed 0 99.08 %; with it every one of the 12 keeps 100.00 %, so a floor
/// of 98 % fails on the old choice and on a real regression.
#[test]
fn regions_16_keeps_98_percent_on_short_tight_family_plans() {
    let cells: Vec<Cell> = Cell::all()
        .into_iter()
        .filter(|c| c.length == Length::Short && c.tightness != Tightness::Slack)
        .collect();
    let kept = check_cells(&cells, 0..2, 0.98);
    let mean = kept.iter().sum::<f64>() / kept.len() as f64;
    eprintln!("mean {mean:.4}");
    assert!(mean >= 0.995, "mean {mean:.4}");
}

/// The whole family, seeds 0 and 1 (54 missions, 3-5 minutes on 2 cores): every
/// mission at least 98 % of the optimum and 99.5 % on average (measured: worst 98.19 %,
/// mean 99.90 %). Run it with
/// `cargo test --release -p rover-solver --test regions_family -- --ignored`.
#[test]
#[ignore = "minutes: the whole validation family"]
fn regions_16_keeps_98_percent_on_every_family_cell() {
    let kept = check_cells(&Cell::all(), 0..2, 0.98);
    let mean = kept.iter().sum::<f64>() / kept.len() as f64;
    eprintln!("mean {mean:.4}");
    assert!(mean >= 0.995, "mean {mean:.4}");
}
