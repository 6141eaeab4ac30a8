//! Exact mode: the optimal (exact-OC) policy of every position of the plan in force,
//! solved once per distinct plan.

use std::collections::HashMap;

use rover_model::library::{LibraryBuilder, LibraryError, LibraryMeta, LibraryMode, TableSpec};
use rover_model::{Grid, Mission, PlanEntry};

use crate::solve::{solve_plan, PlanSolution};

/// Solutions by plan content.
#[derive(Default)]
pub struct ExactCache {
    solved: HashMap<Vec<(usize, u64)>, PlanSolution>,
}

fn key(plan: &[PlanEntry]) -> Vec<(usize, u64)> {
    plan.iter()
        .map(|e| (e.activity, e.weight.to_bits()))
        .collect()
}

impl ExactCache {
    pub fn solution(
        &mut self,
        mission: &Mission,
        grid: &Grid,
        plan: &[PlanEntry],
    ) -> &PlanSolution {
        self.solved.entry(key(plan)).or_insert_with(|| {
            let mut m = mission.clone();
            m.plan = plan.to_vec();
            rover_model::heartbeat::quiet_for(std::time::Duration::from_secs(600));
            let s = solve_plan(&m, grid);
            tracing::info!(
                "compiler solved the plan ({} positions, {} states) in {:.3} s",
                plan.len(),
                s.states,
                s.seconds
            );
            s
        })
    }
}

/// The exact-mode library blob: one table per plan position (key = position).
pub fn library(
    mission: &Mission,
    grid: &Grid,
    hash: u64,
    epoch: u64,
    plan: &[PlanEntry],
    sol: &PlanSolution,
) -> Result<Vec<u8>, LibraryError> {
    library_from(mission, grid, hash, epoch, plan, 0, &sol.policies)
}

/// The exact library of the plan's positions `first..`: `policies[i]` is the policy
/// of position `first + i` (the solution of the plan's suffix from `first`, which is
/// the whole plan's from there on: backward induction never looks behind).
pub fn library_from(
    mission: &Mission,
    grid: &Grid,
    hash: u64,
    epoch: u64,
    plan: &[PlanEntry],
    first: usize,
    policies: &[crate::solve::PolicyTable],
) -> Result<Vec<u8>, LibraryError> {
    let counts: Vec<Vec<usize>> = mission
        .activities
        .iter()
        .map(|a| a.levels.iter().map(|l| l.module_count()).collect())
        .collect();
    let mut b = LibraryBuilder::new(LibraryMeta {
        mission_hash: hash,
        region: 0,
        epoch,
        mode: LibraryMode::ExactPerPosition,
        qualities: mission.quality_levels,
        dims: grid.dims.clone(),
    })?;
    for (i, (e, p)) in plan.iter().skip(first).zip(policies).enumerate() {
        b.add_table(TableSpec {
            key: (first + i) as u32,
            activity: e.activity as u32,
            levels: p.levels,
            table: &p.table,
            module_counts: &counts[e.activity],
        })?;
    }
    Ok(b.finish())
}

/// [`library_from`] of policies kept as runs, each written straight into the blob
/// (the same bytes).
pub fn library_from_runs(
    mission: &Mission,
    grid: &Grid,
    hash: u64,
    epoch: u64,
    plan: &[PlanEntry],
    first: usize,
    policies: &[crate::solve::RunPolicy],
) -> Result<Vec<u8>, LibraryError> {
    let counts: Vec<Vec<usize>> = mission
        .activities
        .iter()
        .map(|a| a.levels.iter().map(|l| l.module_count()).collect())
        .collect();
    let tables: Vec<_> = plan
        .iter()
        .skip(first)
        .zip(policies)
        .enumerate()
        .map(|(i, (e, p))| {
            (
                (first + i) as u32,
                e.activity as u32,
                p,
                counts[e.activity].as_slice(),
            )
        })
        .collect();
    super::serving::library_from_runs(
        LibraryMeta {
            mission_hash: hash,
            region: 0,
            epoch,
            mode: LibraryMode::ExactPerPosition,
            qualities: mission.quality_levels,
            dims: grid.dims.clone(),
        },
        &tables,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::{solve_plan_policy, RunPolicy};
    use rover_model::mission;

    #[test]
    fn an_exact_library_from_runs_is_the_plain_one() {
        let text = include_str!("../../../missions/tight-long.toml");
        let m = mission::parse_str(text, "tight-long").unwrap();
        let grid = Grid::new(&m);
        let sol = solve_plan_policy(&m, &grid);
        let runs: Vec<RunPolicy> = sol
            .policies
            .iter()
            .map(|p| RunPolicy::from_table(p).unwrap())
            .collect();
        for first in [0, m.plan.len() - 2] {
            let plain = library_from(&m, &grid, 9, 3, &m.plan, first, &sol.policies[first..]);
            let from_runs = library_from_runs(&m, &grid, 9, 3, &m.plan, first, &runs[first..]);
            assert!(plain.unwrap() == from_runs.unwrap(), "first {first}");
        }
    }
}
