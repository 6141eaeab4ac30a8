//! The validation family of the region controllers (`region::family`), a fast subset:
//! its missions are valid models, and on a fixed set of seeds `regions:16` with the
//! default estimator keeps at least a floor of the optimum on every mission (exact
//! evaluation; the exact solution is used only to measure). Choosing with the exact
//! value-to-go in place of the estimate must keep nearly all of it: the regions
//! themselves are not what loses value. The full table is
//! `cargo run --release -p rover-solver --example regions_family -- --seeds 0..4`.

use rover_model::Grid;
use rover_solver::region::family::{cells_cap, family_mission, measure, Cell, Tightness};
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

/// One resource, tight and very tight, every length band, seeds 0 and 1 (12 missions
/// of at most 160 grid points: seconds). Measured with the shipped settings: worst
/// 99.08 % (k1 very-tight 4-12 seed 0), so a floor of 98 % fails on a real regression.
#[test]
fn regions_16_keeps_98_percent_on_one_resource_family_cells() {
    let mut worst: f64 = 1.0;
    for cell in Cell::all()
        .into_iter()
        .filter(|c| c.resources == 1 && c.tightness != Tightness::Slack)
    {
        for seed in 0..2 {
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
                exact >= 0.995,
                "{} seed {seed}: exact choice {exact:.4}",
                cell.name()
            );
            assert!(
                f >= 0.98,
                "{} seed {seed}: regions:16 kept {f:.4}",
                cell.name()
            );
            worst = worst.min(f);
        }
    }
    eprintln!("worst {worst:.4}");
}
