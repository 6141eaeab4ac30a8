//! The reachable-only discretisation keeps the full one's reachable branches, on the
//! Figure 2 instance (a coarse unit) and on the default mission.

use rover_bench::figure2::{coarse_mission, fine_mission};
use rover_model::Grid;
use rover_solver::pru::{discretise, discretise_reachable};

/// The reachable-only PRUs have the full ones' reachable branches, bit for bit,
/// and the same reachability.
#[test]
fn reachable_branches_are_the_full_ones() {
    for m in [
        rover_model::mission::default_mission(),
        coarse_mission(&fine_mission(), 20),
    ] {
        let grid = Grid::new(&m);
        let (full, lean) = (discretise(&m, &grid), discretise_reachable(&m, &grid));
        assert_eq!(full.len(), lean.len());
        for (f, r) in full.iter().zip(&lean) {
            assert_eq!(f.reachable, r.reachable, "{}", m.name);
            for (l, (fl, rl)) in f.levels.iter().zip(&r.levels).enumerate() {
                for (fm, rm) in fl.modules.iter().zip(&rl.modules) {
                    for q in (0..f.qualities).filter(|&q| f.reachable[l][q]) {
                        assert_eq!(fm.branches[q], rm.branches[q], "{} l{l} q{q}", m.name);
                    }
                }
            }
        }
    }
}
