//! Extension missions (issue 8) in the compiler process: exact mode only. The plan in
//! force is solved by the extended solver [`crate::ext::solve`] (renewable resources,
//! abort, bounded retries) and published as an ordinary exact-mode library over the
//! wire mission ([`crate::ext::export`]). Region libraries are not built for the
//! extended model; `--policy regions:N` on such a file is refused.

use std::collections::HashMap;

use anyhow::Context;
use rover_model::ext_wire::RoleMission;
use rover_model::PlanEntry;

use crate::ext::{solve, ExtSolution};

/// Why `--policy regions:N` is refused on an extension file (also `rover up`'s words).
pub const REGIONS_REFUSED: &str = "--policy regions:N is not available for missions that use extension keys (capacity, renew, abort, retries): region libraries are built for the base model only; use --policy exact";

/// Extended solutions by plan content.
pub struct ExtCache {
    rm: RoleMission,
    solved: HashMap<Vec<(usize, u64)>, ExtSolution>,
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
            let s = solve(&m, &self.rm.ext).context("solving the extended plan")?;
            tracing::info!(
                "compiler solved the extended plan ({} positions, {} states, value {:.4}) in {:.3} s",
                plan.len(),
                s.states,
                s.value,
                s.seconds
            );
            self.solved.insert(key.clone(), s);
        }
        let sol = &self.solved[&key];
        crate::ext::export::library(&self.rm.wire, self.rm.hash, epoch, plan, sol)
            .context("building the extended library")
    }
}
