//! Extension missions in the compiler process: exact mode only. The plan in
//! force is solved by the extended solver [`crate::extended::solve`] (renewable resources,
//! abort, bounded retries) or, when the mission has task graphs, by the exact
//! structured solver over the plan in its order ([`crate::extended::structured::solve_order`],
//! frontier states per graph activity), and published as an ordinary exact-mode
//! library over the wire mission ([`crate::extended::export`]). Region libraries are not
//! built for the extended model; `--policy regions:N` on such a file is refused.

use std::collections::HashMap;

use anyhow::Context;
use rover_model::wire::RoleMission;
use rover_model::PlanEntry;

use crate::extended::structured::{solve_order, Activities, Method, StructuredSolution};
use crate::extended::{solve, ExtError, ExtSolution};

/// The exact solution the process set runs for the mission's plan.
enum Solved {
    Linear(ExtSolution),
    Graph(StructuredSolution),
}

impl Solved {
    fn value(&self) -> f64 {
        match self {
            Solved::Linear(s) => s.value,
            Solved::Graph(s) => s.value,
        }
    }

    fn states(&self) -> usize {
        match self {
            Solved::Linear(s) => s.states,
            Solved::Graph(s) => s.states,
        }
    }

    fn seconds(&self) -> f64 {
        match self {
            Solved::Linear(s) => s.seconds,
            Solved::Graph(s) => s.seconds,
        }
    }
}

/// Solve `(mission, ext)` as the process set runs it: the plan in its order, task
/// graphs by their frontier states.
fn solve_run(
    mission: &rover_model::Mission,
    ext: &rover_model::mission::Extensions,
) -> Result<Solved, ExtError> {
    if ext.graphs.iter().any(Option::is_some) {
        let acts = Activities::new(mission, ext)?;
        let order: Vec<usize> = (0..mission.plan.len()).collect();
        return solve_order(mission, &acts, &order, Method::Exact).map(Solved::Graph);
    }
    solve(mission, ext).map(Solved::Linear)
}

/// `V*(r0)` of the policy the process set runs on `rm` (the exact value a run's mean
/// is compared with).
pub fn expected_value(rm: &RoleMission) -> Result<f64, ExtError> {
    solve_run(&rm.mission, &rm.ext).map(|s| s.value())
}

/// Why `--policy regions:N` is refused on an extension file (also `rover up`'s words).
pub const REGIONS_REFUSED: &str = "--policy regions:N is not available for missions that use extension keys (capacity, renew, abort, retries, after): region libraries are built for the base model only; use --policy exact";

/// Extended solutions by plan content.
pub struct ExtCache {
    rm: RoleMission,
    solved: HashMap<Vec<(usize, u64)>, Solved>,
}

impl ExtCache {
    pub fn new(rm: RoleMission) -> ExtCache {
        ExtCache {
            rm,
            solved: HashMap::new(),
        }
    }

    /// The library of the plan in force, solved once per distinct plan.
    pub fn library(&mut self, epoch: u64, plan: &[PlanEntry]) -> anyhow::Result<Vec<u8>> {
        let key: Vec<(usize, u64)> = plan
            .iter()
            .map(|e| (e.activity, e.weight.to_bits()))
            .collect();
        if !self.solved.contains_key(&key) {
            let mut m = self.rm.mission.clone();
            m.plan = plan.to_vec();
            rover_model::heartbeat::quiet_for(std::time::Duration::from_secs(600));
            let s = solve_run(&m, &self.rm.ext).context("solving the extended plan")?;
            tracing::info!(
                "compiler solved the extended plan ({} positions, {} states, value {:.4}) in {:.3} s",
                plan.len(),
                s.states(),
                s.value(),
                s.seconds()
            );
            self.solved.insert(key.clone(), s);
        }
        match &self.solved[&key] {
            Solved::Linear(sol) => {
                crate::extended::export::library(&self.rm.wire, self.rm.hash, epoch, plan, sol)
            }
            Solved::Graph(sol) => {
                crate::extended::export::graph_library(&self.rm, epoch, plan, sol)
            }
        }
        .context("building the extended library")
    }
}
