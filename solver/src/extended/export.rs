//! An [`ExtSolution`] as a policy library (format of `rover_model::library`,
//! unchanged): the extra state of the extended model, the attempt of a level with
//! `retries = K`, is `K + 1` table rows, row `row_of[l] + a`, exactly the solver's own
//! table. The library is checked against the wire mission of `rover_model::wire`
//! (one level per row, capacities as allocations, so its grid is the extended grid),
//! which makes `(activity, row, q, r)` an ordinary `(activity, level, q, r)` lookup:
//! the controller serves it in place like any exact-mode library.
//!
//! A mission with task graphs ([`graph_library`]): the table of a graph activity holds
//! at the decision key `(row, q)` of frontier state `s` (`WireGraph::key`: `s / Q`,
//! `s % Q`, the wire rows of `rover_model::wire`) the solver's (level, module)
//! decision in `s` as its wire choice; a finished state (and the padding of the last
//! row) holds 0.

use rover_model::library::{LibraryBuilder, LibraryError, LibraryMeta, LibraryMode, TableSpec};
use rover_model::wire::RoleMission;
use rover_model::{Mission, PlanEntry};

use super::structured::{ActPolicy, PlanPolicy, StructuredSolution};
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

/// The wire table of a graph policy: at key `(row, q)` of frontier state `s`, i.e. at
/// `table[(row * Q + q) * states + r] = table[s * states + r]`, the choice of
/// `policy.decide(s, r)` (0 in a finished state and in the padding).
pub fn graph_table(
    rm: &RoleMission,
    activity: usize,
    policy: &super::task_graph::GraphPolicy,
) -> Result<Vec<u8>, LibraryError> {
    let g = rm
        .graph(activity)
        .ok_or_else(|| LibraryError::Build(format!("activity {activity} is not a task graph")))?;
    let (nq, states) = (rm.wire.quality_levels, policy.grid_len);
    let frontier = g.states.len();
    if policy.level.len() != frontier * states || g.states.nq() != nq {
        return Err(LibraryError::Build(format!(
            "graph policy of activity {activity}: {} decisions for {frontier} frontier states x {states} points",
            policy.level.len()
        )));
    }
    let mut table = vec![0u8; g.rows() * nq * states];
    for s in 0..frontier {
        if g.states.finished(s) {
            continue;
        }
        let row: Vec<u8> = (0..states)
            .map(|r| {
                let (l, j) = policy.decide(s, r);
                g.choices
                    .encode(usize::from(l), usize::from(j))
                    .and_then(|c| u8::try_from(c).ok())
                    .ok_or_else(|| {
                        LibraryError::Build(format!(
                            "graph policy of activity {activity}: level {l} module {j} has no wire choice"
                        ))
                    })
            })
            .collect::<Result<_, _>>()?;
        let (wr, q) = g.key(s);
        let at = (wr * nq + q) * states;
        table[at..at + states].copy_from_slice(&row);
    }
    Ok(table)
}

/// The exact-mode library of a mission with task graphs, solved for `plan` in its
/// order (a [`PlanPolicy::Sequence`] over `0..plan.len()`).
pub fn graph_library(
    rm: &RoleMission,
    epoch: u64,
    plan: &[PlanEntry],
    sol: &StructuredSolution,
) -> Result<Vec<u8>, LibraryError> {
    let PlanPolicy::Sequence { order, policies } = &sol.plan else {
        return Err(LibraryError::Build(
            "a partially ordered plan has no per-position library".to_string(),
        ));
    };
    if order.len() != plan.len() || order.iter().enumerate().any(|(k, &i)| k != i) {
        return Err(LibraryError::Build(format!(
            "the solution's order {order:?} is not the plan's {} positions",
            plan.len()
        )));
    }
    let wire = &rm.wire;
    let counts: Vec<Vec<usize>> = wire
        .activities
        .iter()
        .map(|a| a.levels.iter().map(|l| l.module_count()).collect())
        .collect();
    let tables: Vec<Vec<u8>> = plan
        .iter()
        .zip(policies)
        .map(|(e, p)| match p {
            ActPolicy::Linear(p) => Ok(p.table.table.clone()),
            ActPolicy::Graph(p) => graph_table(rm, e.activity, p),
        })
        .collect::<Result<_, _>>()?;
    let mut b = LibraryBuilder::new(LibraryMeta {
        mission_hash: rm.hash,
        region: 0,
        epoch,
        mode: LibraryMode::ExactPerPosition,
        qualities: wire.quality_levels,
        dims: sol.grid.dims.clone(),
    })?;
    for (i, (e, t)) in plan.iter().zip(&tables).enumerate() {
        let module_counts = counts.get(e.activity).ok_or_else(|| {
            LibraryError::Build(format!(
                "plan position {i}: unknown activity {}",
                e.activity
            ))
        })?;
        b.add_table(TableSpec {
            key: i as u32,
            activity: e.activity as u32,
            levels: module_counts.len(),
            table: t,
            module_counts,
        })?;
    }
    Ok(b.finish())
}

#[cfg(test)]
mod tests {
    use rover_model::library::LibraryView;
    use rover_model::wire;

    const RETRY: &str = include_str!("../../../missions/ext-retry.toml");
    const GRAPH: &str = include_str!("../../../missions/ext-graph.toml");

    /// Every decision of the graph library decodes to the solver's (level, module) at
    /// every unfinished frontier state, every input quality and every grid point.
    #[test]
    fn graph_library_serves_the_solution() {
        use crate::extended::structured::{ActPolicy, PlanPolicy};
        let rm = wire::parse(GRAPH, "graph").unwrap();
        let sol = crate::extended::solve_structured(&rm.mission, &rm.ext).unwrap();
        let blob = super::graph_library(&rm, 4, &rm.mission.plan, &sol).unwrap();
        let view = LibraryView::parse(&blob).unwrap();
        view.expect_mission(rm.hash).unwrap();
        let PlanPolicy::Sequence { policies, .. } = &sol.plan else {
            panic!("a totally ordered plan");
        };
        let grid = rover_model::Grid::new(&rm.wire);
        assert_eq!(grid.dims, sol.grid.dims);
        let mut graphs = 0;
        for (i, e) in rm.mission.plan.iter().enumerate() {
            let t = view.table_for_position(i).unwrap();
            let ActPolicy::Graph(p) = &policies[i] else {
                continue;
            };
            graphs += 1;
            let g = rm.graph(e.activity).unwrap();
            for row in 0..g.rows() {
                for q in 0..rm.mission.quality_levels {
                    let s = g.state_of(row, q);
                    for r in 0..grid.len() {
                        let c = t.decide(row, q, r).unwrap();
                        if s >= g.states.len() || g.states.finished(s) {
                            assert_eq!(c, 0);
                            continue;
                        }
                        let (l, j) = p.decide(s, r);
                        assert_eq!(g.choices.decode(usize::from(c)), Some((l.into(), j.into())));
                        assert!(g.states.ready(s, l.into()));
                    }
                }
            }
        }
        assert_eq!(graphs, 3, "sample, image, sample");
    }

    /// Every decision of the library equals `ExtPolicy::decide` at (row_of[l] + a).
    #[test]
    fn library_serves_the_solution() {
        let rm = wire::parse(RETRY, "retry").unwrap();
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
