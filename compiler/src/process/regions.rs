//! Regions mode: the region store (loaded, or built once and saved in the run
//! directory) and the region of the activity about to start.

use std::path::Path;

use anyhow::Context;
use rover_model::{Grid, Mission};
use tracing::info;

use crate::estimator::EstimatorKind;
use crate::region::store::RegionStore;

pub fn load_or_build(
    mission: &Mission,
    grid: &Grid,
    n: usize,
    estimator: EstimatorKind,
    given: Option<&Path>,
    run_dir: &Path,
) -> anyhow::Result<RegionStore> {
    if let Some(p) = given {
        let s = RegionStore::load(p, mission)
            .with_context(|| format!("loading the region store {}", p.display()))?;
        info!(
            "compiler loaded region store {} ({} regions)",
            p.display(),
            s.region_count()
        );
        return Ok(s);
    }
    let cached = super::super::process::region_store_path(run_dir);
    if let Ok(s) = RegionStore::load(&cached, mission) {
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
        peak_rss_mb().map(|m| m.to_string()).unwrap_or_else(|| "?".into())
    );
    if let Err(e) = s.save(&cached) {
        tracing::warn!("compiler could not save its region store: {e}");
    }
    Ok(s)
}

/// This process's peak resident set (VmHWM), MB.
fn peak_rss_mb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: u64 = s
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024)
}
