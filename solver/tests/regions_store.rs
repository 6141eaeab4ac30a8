//! The region library store and the libraries it publishes: round trips, refusal of
//! corrupted or foreign files and blobs, and consistency between the store's run-time
//! region choice and the evaluation controller.

use rover_model::library::{LibraryError, LibraryView};
use rover_model::{Grid, Mission};
use rover_solver::estimator::EstimatorKind;
use rover_solver::evaluate::Controller;
use rover_solver::region::heldout::random_tight_mission;
use rover_solver::region::store::{RegionStore, StoreError, Training, TrainingConfig};
use rover_solver::region::RegionController;

fn small() -> (Mission, Grid, RegionStore) {
    let m = random_tight_mission(1004, 10);
    let grid = Grid::new(&m);
    let t = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
    let store = t.store(&m, 4, EstimatorKind::Lagrange);
    (m, grid, store)
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rover-regions-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join("store.bin")
}

#[test]
fn store_round_trips_and_publishes_valid_libraries() {
    let (m, grid, store) = small();
    let path = tmp("rt");
    store.save(&path).unwrap();
    let back = RegionStore::load(&path, &m).unwrap();
    assert_eq!(back.region_count(), store.region_count());
    assert_eq!(back.tables, store.tables);
    for region in 0..store.region_count() as u32 {
        let len = store.library_len(region);
        let mut buf = vec![0xEEu8; len];
        store.write_library(region, 7, &mut buf).unwrap();
        assert_eq!(buf, back.library(region, 7).unwrap());
        let view = LibraryView::parse(&buf).unwrap();
        view.expect_mission(m.model_hash()).unwrap();
        assert_eq!(view.header().region, region);
        assert_eq!(view.header().epoch, 7);
        for (a, t) in store.tables[region as usize].iter().enumerate() {
            let tv = view.table_for_activity(a).unwrap();
            for l in 0..t.levels {
                for q in 0..t.qualities {
                    for r in (0..grid.len()).step_by(3) {
                        assert_eq!(tv.decide(l, q, r), Some(t.decide(l, q, r)));
                    }
                }
            }
        }
    }
    // Same run-time choices before and after the round trip.
    for r in 0..grid.len() {
        assert_eq!(
            store.region_for(&m.plan[3..], r),
            back.region_for(&m.plan[3..], r)
        );
    }
    assert!(store.write_library(99, 0, &mut []).is_err());
    assert_eq!(store.library_len(99), 0);
}

#[test]
fn one_flipped_bit_anywhere_in_a_published_library_is_refused() {
    let (_, _, store) = small();
    let blob = store.library(1, 3).unwrap();
    let mut refused = 0usize;
    for byte in 0..blob.len() {
        for bit in 0..8 {
            let mut bad = blob.clone();
            bad[byte] ^= 1 << bit;
            assert!(LibraryView::parse(&bad).is_err(), "byte {byte} bit {bit}");
            refused += 1;
        }
    }
    assert_eq!(refused, blob.len() * 8);
    assert!(matches!(
        LibraryView::parse(&blob[..blob.len() - 1]),
        Err(LibraryError::Truncated { .. })
    ));
}

#[test]
fn corrupted_or_foreign_store_files_are_refused() {
    let (m, _, store) = small();
    let path = tmp("bad");
    store.save(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    // A sample of single-bit flips across the whole file.
    let step = (good.len() / 2000).max(1);
    for byte in (0..good.len()).step_by(step) {
        let mut bad = good.clone();
        bad[byte] ^= 1 << (byte % 8);
        assert!(
            RegionStore::decode(&path, &bad, &m).is_err(),
            "flip at {byte} accepted"
        );
    }
    assert!(RegionStore::decode(&path, &good[..good.len() / 2], &m).is_err());
    let other = random_tight_mission(77, 9);
    assert!(matches!(
        RegionStore::decode(&path, &good, &other),
        Err(StoreError::MissionMismatch { .. })
    ));
    assert!(matches!(
        RegionStore::decode(&path, b"not a store", &m),
        Err(StoreError::BadMagic { .. })
    ));
}

#[test]
fn run_time_region_choice_matches_the_evaluation_controller() {
    let (m, grid, store) = small();
    let c = RegionController::new(store.clone(), &m);
    let mut disagree = 0;
    for i in 0..m.plan.len() {
        for r in 0..grid.len() {
            if store.region_for(&m.plan[i..], r) as usize != c.policy_key(i, r) {
                disagree += 1;
            }
        }
    }
    // The two compute the same expectation in different summation orders: only exact
    // ties may break differently.
    let total = m.plan.len() * grid.len();
    assert!(
        disagree * 100 <= total,
        "{disagree} of {total} choices differ"
    );
    assert!(c.library_bytes().unwrap() > 0);
}

/// The `rover evaluate` cache: a store is built once, then loaded (same tables, same
/// run-time choices, curves estimator included); a cached file with one flipped bit is
/// refused by its checksum and rebuilt, never used.
#[test]
fn cached_curves_store_is_reused_and_a_corrupted_one_is_rebuilt() {
    use rover_solver::region::{cache_path, store_cached};
    let m = random_tight_mission(1007, 10);
    let grid = Grid::new(&m);
    let dir = tmp("cache").parent().unwrap().to_path_buf();
    let kind = EstimatorKind::Curves;
    let (a, hit) = store_cached(&m, &grid, 4, kind, Some(&dir));
    assert!(!hit, "a fresh cache directory cannot hold the store");
    let (b, hit) = store_cached(&m, &grid, 4, kind, Some(&dir));
    assert!(hit);
    assert_eq!(a.tables, b.tables);
    assert_eq!(b.estimator_kind(), EstimatorKind::Curves);
    for r in 0..grid.len() {
        assert_eq!(a.region_for(&m.plan[2..], r), b.region_for(&m.plan[2..], r));
    }
    let p = cache_path(&dir, &m, 4, kind);
    let mut bytes = std::fs::read(&p).unwrap();
    let i = bytes.len() / 2;
    bytes[i] ^= 0x10;
    std::fs::write(&p, &bytes).unwrap();
    assert!(RegionStore::load(&p, &m).is_err());
    let (_, hit) = store_cached(&m, &grid, 4, kind, Some(&dir));
    assert!(!hit, "a corrupted cached store must not be used");
    assert!(
        RegionStore::load(&p, &m).is_ok(),
        "the rebuilt store is cached again"
    );
}

/// A `curves` store that scores each neighbour curve separately (the robust rule): the
/// run-time choice agrees with the evaluation controller, so exact evaluation
/// measures what flies.
#[test]
fn robust_run_time_choice_matches_the_evaluation_controller() {
    use rover_solver::region::store::ChoiceRule;
    let m = random_tight_mission(1004, 10);
    let grid = Grid::new(&m);
    let t = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
    let mut store = t.store(&m, 8, EstimatorKind::Curves);
    store.choice = ChoiceRule::Robust { beta: 0.25 };
    let c = RegionController::new(store.clone(), &m);
    let (mut disagree, mut switched) = (0, 0);
    for i in 0..m.plan.len() {
        for r in 0..grid.len() {
            let k = store.region_for(&m.plan[i..], r);
            disagree += usize::from(k as usize != c.policy_key(i, r));
            switched += usize::from(k != 0);
        }
    }
    let total = m.plan.len() * grid.len();
    assert!(
        disagree * 100 <= total,
        "{disagree} of {total} choices differ"
    );
    assert!(switched > 0, "the choice never leaves region 0");
}

/// With `beta = 0` the robust rule scores the weighted mean of the neighbours' values,
/// which by linearity of the expectation is the value against the mean estimate: the
/// per-neighbour machinery must reproduce the mean rule (up to rounding ties).
#[test]
fn robust_rule_without_penalty_is_the_mean_rule() {
    use rover_solver::region::store::ChoiceRule;
    let m = random_tight_mission(1007, 12);
    let grid = Grid::new(&m);
    let t = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
    let mut a = t.store(&m, 8, EstimatorKind::Curves);
    // The robust rule never looks ahead: compare it with the mean rule's one-step form.
    a.lookahead = rover_solver::region::store::Lookahead::NONE;
    let mut b = a.clone();
    a.choice = ChoiceRule::Mean;
    b.choice = ChoiceRule::Robust { beta: 0.0 };
    let (ca, cb) = (RegionController::new(a, &m), RegionController::new(b, &m));
    let differ: usize = ca
        .keys()
        .iter()
        .flatten()
        .zip(cb.keys().iter().flatten())
        .filter(|(x, y)| x != y)
        .count();
    let total = m.plan.len() * grid.len();
    assert!(differ * 100 <= total, "{differ} of {total} choices differ");
}

/// The look-ahead choice (the default near the end of a plan): from one state at run
/// time and over the whole grid in the evaluation controller, the same regions (up to
/// rounding ties); and it is active: without it some choices of the positions it
/// reaches differ, while the earlier positions (beyond its reach) never do.
#[test]
fn lookahead_run_time_choice_matches_the_evaluation_controller() {
    use rover_solver::region::store::Lookahead;
    let m = random_tight_mission(1011, 14);
    let grid = Grid::new(&m);
    let t = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
    let store = t.store(&m, 8, EstimatorKind::Curves);
    assert_eq!(store.lookahead, Lookahead::default());
    assert!(store.lookahead.depth > 0);
    let c = RegionController::new(store.clone(), &m);
    let mut plain = store.clone();
    plain.lookahead = Lookahead::NONE;
    let p = RegionController::new(plain, &m);
    let n = m.plan.len();
    let (mut disagree, mut changed, mut ahead) = (0, 0, 0);
    for i in 0..n {
        let reach = store.lookahead_depth(n - i - 1) > 0;
        for r in 0..grid.len() {
            let differs = c.policy_key(i, r) != p.policy_key(i, r);
            if reach {
                let k = store.region_for(&m.plan[i..], r) as usize;
                disagree += usize::from(k != c.policy_key(i, r));
                ahead += 1;
                changed += usize::from(differs);
            } else {
                assert!(!differs, "position {i} is beyond the look-ahead's reach");
            }
        }
    }
    // Only where the look-ahead acts: the last position (nothing after it) has many
    // candidates of exactly equal value, whose ties the two summation orders break
    // differently (`run_time_region_choice_matches_the_evaluation_controller`).
    assert!(ahead > 0);
    assert!(
        disagree * 100 <= ahead,
        "{disagree} of {ahead} look-ahead choices differ"
    );
    assert!(changed > 0, "the look-ahead never changes a choice");
}

/// The look-ahead choice walks all candidate regions of an activity together (one node
/// per distinct decision, `region/store/lookahead.rs`); region by region
/// (`region_for_plain`) is the straightforward form. The two must pick the same region
/// from every state, on missions of one to three resources and with 4 to 16 regions:
/// every value is the same sum in the same order, so not even ties may differ.
#[test]
fn grouped_lookahead_choice_is_the_plain_walk() {
    use rover_solver::region::family::{family_mission, Cell, Length, Tightness};
    use rover_solver::region::store::Lookahead;
    let cells = [
        (1, Tightness::VeryTight, Length::Short, 16),
        (2, Tightness::Tight, Length::Short, 8),
        (3, Tightness::VeryTight, Length::Medium, 4),
    ];
    let mut compared = 0;
    for (seed, &(resources, tightness, length, n)) in cells.iter().enumerate() {
        let m = family_mission(
            seed as u64 + 7,
            Cell {
                resources,
                tightness,
                length,
            },
        );
        let grid = Grid::new(&m);
        let t = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
        let mut store = t.store(&m, n, EstimatorKind::Curves);
        // Every position looks ahead as far as it can (depth 3 near the end).
        store.lookahead = Lookahead {
            depth: 3,
            within: m.plan.len(),
        };
        let step = (grid.len() / 400).max(1);
        // Without look-ahead too: the grouped walk with no stage ahead against the
        // region-by-region choice.
        for lookahead in [store.lookahead, Lookahead::NONE] {
            store.lookahead = lookahead;
            for i in 0..m.plan.len() {
                for r in (0..grid.len()).step_by(step) {
                    assert_eq!(
                        store.region_for(&m.plan[i..], r),
                        store.region_for_plain(&m.plan[i..], r),
                        "{} position {i} state {r} look-ahead {lookahead:?}",
                        m.name
                    );
                    compared += 1;
                }
            }
        }
    }
    assert!(compared > 2000, "only {compared} choices compared");
}
