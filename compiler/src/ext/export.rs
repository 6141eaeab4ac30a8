//! An [`ExtSolution`] as a policy library (format of `rover_model::library`,
//! unchanged): the extra state of the extended model, the attempt of a level with
//! `retries = K`, is `K + 1` table rows, row `row_of[l] + a`, exactly the solver's own
//! table. The library is checked against the wire mission of `rover_model::ext_wire`
//! (one level per row, capacities as allocations, so its grid is the extended grid),
//! which makes `(activity, row, q, r)` an ordinary `(activity, level, q, r)` lookup:
//! the controller serves it in place like any exact-mode library.

use rover_model::library::{LibraryBuilder, LibraryError, LibraryMeta, LibraryMode, TableSpec};
use rover_model::{Mission, PlanEntry};

use super::ExtSolution;

/// The exact-mode library of `sol` (solved for `plan`): one table per plan position.
/// `wire` is the wire mission (module counts per row), `hash` its wire hash.
pub fn library(
    wire: &Mission,
    hash: u64,
    epoch: u64,
    plan: &[PlanEntry],
    sol: &ExtSolution,
) -> Result<Vec<u8>, LibraryError> {
    if plan.len() != sol.policies.len() {
        return Err(LibraryError::Build(format!(
            "{} plan positions but {} policies",
            plan.len(),
            sol.policies.len()
        )));
    }
    let counts: Vec<Vec<usize>> = wire
        .activities
        .iter()
        .map(|a| a.levels.iter().map(|l| l.module_count()).collect())
        .collect();
    let mut b = LibraryBuilder::new(LibraryMeta {
        mission_hash: hash,
        region: 0,
        epoch,
        mode: LibraryMode::ExactPerPosition,
        qualities: wire.quality_levels,
        dims: sol.grid.dims.clone(),
    })?;
    for (i, (e, p)) in plan.iter().zip(&sol.policies).enumerate() {
        let module_counts = counts.get(e.activity).ok_or_else(|| {
            LibraryError::Build(format!(
                "plan position {i}: unknown activity {}",
                e.activity
            ))
        })?;
        if module_counts.len() != p.table.levels {
            return Err(LibraryError::Build(format!(
                "plan position {i}: {} wire rows but the policy has {}",
                module_counts.len(),
                p.table.levels
            )));
        }
        b.add_table(TableSpec {
            key: i as u32,
            activity: e.activity as u32,
            levels: p.table.levels,
            table: &p.table.table,
            module_counts,
        })?;
    }
    Ok(b.finish())
}

#[cfg(test)]
mod tests {
    use rover_model::ext_wire;
    use rover_model::library::LibraryView;

    const RETRY: &str = include_str!("../../../missions/ext-retry.toml");

    /// Every decision of the library equals `ExtPolicy::decide` at (row_of[l] + a).
    #[test]
    fn library_serves_the_solution() {
        let rm = ext_wire::parse(RETRY, "retry").unwrap();
        let sol = super::super::solve(&rm.mission, &rm.ext).unwrap();
        let blob = super::library(&rm.wire, rm.hash, 3, &rm.mission.plan, &sol).unwrap();
        let view = LibraryView::parse(&blob).unwrap();
        view.expect_mission(rm.hash).unwrap();
        let grid = rover_model::Grid::new(&rm.wire);
        assert_eq!(grid.dims, sol.grid.dims);
        for (i, e) in rm.mission.plan.iter().enumerate() {
            let t = view.table_for_position(i).unwrap();
            for (l, le) in rm.ext.activities[e.activity].iter().enumerate() {
                for a in 0..=le.retries as usize {
                    for q in 0..rm.mission.quality_levels {
                        for r in 0..grid.len() {
                            assert_eq!(
                                t.decide(rm.row(e.activity, l, a), q, r),
                                Some(sol.policies[i].decide(l, a, q, r))
                            );
                        }
                    }
                }
            }
        }
    }
}
