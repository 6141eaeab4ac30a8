//! Regions mode: the region store (loaded, or built once and saved in the run
//! directory) and the region of the activity about to start.

use std::path::Path;

use anyhow::Context;
use rover_model::{Grid, Mission};
use tracing::info;

use super::serving::Served;
use crate::estimator::EstimatorKind;
use crate::region::store::{RegionStore, ServingStore};

pub fn load_or_build(
    mission: &Mission,
    grid: &Grid,
    n: usize,
    estimator: EstimatorKind,
    given: Option<&Path>,
    run_dir: &Path,
) -> anyhow::Result<Served> {
    // Loading reads the whole store (a fraction of a second of CPU, many seconds
    // under a small `--cpu-budget`): no beats until it is done.
    rover_model::heartbeat::quiet_for(std::time::Duration::from_secs(600));
    if let Some(p) = given {
        let s = Served::new(
            ServingStore::load(p, mission)
                .with_context(|| format!("loading the region store {}", p.display()))?,
        );
        info!(
            "compiler loaded region store {} ({} regions, tables as runs {} kB, peak RSS {} MB)",
            p.display(),
            s.region_count(),
            s.run_bytes() / 1024,
            rss_mb(),
        );
        return Ok(s);
    }
    let cached = super::super::process::region_store_path(run_dir);
    if let Ok(s) = ServingStore::load(&cached, mission) {
        let s = Served::new(s);
        if s.region_count() == n
            && (estimator == EstimatorKind::Auto || s.estimator_kind() == estimator)
        {
            info!(
                "compiler reloaded its region store {} ({} regions)",
                cached.display(),
                n
            );
            return Ok(s);
        }
    }
    rover_model::heartbeat::quiet_for(std::time::Duration::from_secs(3600));
    let s = RegionStore::build(mission, grid, n, estimator)?;
    // What training on board costs (build it on the ground with `rover compile` and
    // load it with `--store` instead).
    info!(
        "compiler trained a region store on board: {} regions, estimator {}, {:.2} s, peak RSS {} MB",
        s.region_count(),
        estimator.name(),
        s.build_seconds,
        rss_mb()
    );
    if let Err(e) = s.save(&cached) {
        tracing::warn!("compiler could not save its region store: {e}");
    }
    Served::from_store(s)
}

/// `VmRSS` and `VmHWM` (peak) of this process, kB.
pub fn rss_kb() -> Option<(u64, u64)> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| -> Option<u64> {
        s.lines()
            .find_map(|l| l.strip_prefix(name))?
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// This process's peak resident set, MB, for the log ("?" off Linux).
fn rss_mb() -> String {
    rss_kb().map_or_else(|| "?".into(), |(_, hwm)| (hwm / 1024).to_string())
}
