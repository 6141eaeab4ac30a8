//! A partially ordered plan in the compiler process: the order choice is
//! compiled once (`crate::extended::partial_order::compile`, exact or banded), its order table is
//! written to the run directory for the executive, and the library is the exact-mode
//! library of the pair plan (one table per (done set, entry) pair).

use std::path::Path;

use anyhow::{bail, Context};
use rover_model::order_table::ORDER_TABLE;
use rover_model::wire::RoleMission;
use rover_model::{Mission, PlanEntry};
use tracing::{info, warn};

use crate::extended::partial_order::{compile, OrderPolicy};

/// Why `--policy regions:N` is refused on a partially ordered plan.
pub const REGIONS_REFUSED: &str = "--policy regions:N is not available for partially ordered plans: the order choice and its pairs' policies are compiled exactly; use --policy exact";

pub struct OrderMode {
    policy: OrderPolicy,
    wire: Mission,
    hash: u64,
}

impl OrderMode {
    /// Compile the order choice of the partial-order file at `path`, check that the
    /// run's mission is its pair plan, and write the order table.
    pub fn new(path: &Path, rm: &RoleMission, run_dir: &Path) -> anyhow::Result<OrderMode> {
        let (m, ext) = rover_model::mission::load(path)
            .map(rover_model::Mission::into_parts)
            .with_context(|| format!("loading the partially ordered plan {}", path.display()))?;
        rover_model::heartbeat::quiet_for(std::time::Duration::from_secs(600));
        let policy = compile(&m, &ext, rover_transport::msg::MAX_PLAN)
            .context("compiling the order choice")?;
        let pairs = policy.pair_plan(&m);
        if pairs != rm.mission.plan {
            bail!(
                "the mission's plan ({} positions) is not the pair plan of {} ({} pairs)",
                rm.mission.plan.len(),
                path.display(),
                pairs.len()
            );
        }
        let table = policy.table(&m, rm.hash);
        let out = run_dir.join(ORDER_TABLE);
        table
            .write(&out)
            .with_context(|| format!("writing {}", out.display()))?;
        info!(
            "compiler: order choice of {} entries ({}): {} sets, {} pairs, {} runs, value {:.4}, {:.3} s; table {}",
            policy.entries,
            table.method,
            policy.sets.len(),
            policy.pairs.len(),
            table.runs(),
            policy.value,
            policy.seconds,
            out.display()
        );
        Ok(OrderMode {
            policy,
            wire: rm.wire.clone(),
            hash: rm.hash,
        })
    }

    /// The pair plan's library (the same for every epoch: plan updates are refused by
    /// the executive on a pair plan).
    pub fn library(&self, epoch: u64, plan: &[PlanEntry]) -> anyhow::Result<Vec<u8>> {
        if plan != self.wire.plan.as_slice() {
            warn!("compiler: the executive reports a plan other than the pair plan; serving the pair plan");
        }
        self.policy
            .library(&self.wire, self.hash, epoch)
            .context("building the pair plan's library")
    }
}
