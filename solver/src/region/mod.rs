//! OC regions (paper section 5, "divide the space of opportunity cost into a small set
//! of regions ... for each region, an optimal policy would be computed off-line"):
//! prototype value-to-go curves chosen by value ([`cluster`]) from random plans drawn
//! from the mission's activity types ([`samples`]), and the `regions:N[:ESTIMATOR]`
//! controllers ([`controller`]) that `rover evaluate` compares.

pub mod cluster;
pub mod controller;
pub mod family;
pub mod heldout;
pub mod occupancy;
pub mod report;
pub mod samples;
pub mod store;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use rover_model::{Grid, Mission};

use crate::estimator::EstimatorKind;
use crate::evaluate::Controller;
use crate::region::store::{RegionStore, StoreError, Training, TrainingConfig};
use crate::solve::PlanSolution;
pub use controller::RegionController;

/// Region counts of the comparison table.
pub const STANDARD_REGIONS: [usize; 6] = [1, 2, 4, 8, 16, 32];
/// The estimator of `regions:N` without a suffix.
/// `curves` kept the most value on the shipped missions and the held-out ones (README);
/// `auto` (pick by training value) is available but the training scores of the three
/// estimators differ by less than their noise.
pub const DEFAULT_ESTIMATOR: EstimatorKind = EstimatorKind::Curves;

/// Names `rover evaluate --controller all` lists after the base controllers.
pub fn standard_names() -> Vec<String> {
    let mut names: Vec<String> = STANDARD_REGIONS
        .iter()
        .map(|n| format!("regions:{n}"))
        .collect();
    for kind in EstimatorKind::ALL {
        if kind != DEFAULT_ESTIMATOR {
            names.extend(
                STANDARD_REGIONS
                    .iter()
                    .map(|n| format!("regions:{n}:{}", kind.name())),
            );
        }
    }
    names
}

/// `regions:N` / `regions:N:ESTIMATOR` -> (N, estimator); `Ok(None)` if the name is not
/// a regions controller, an error if it is one but malformed.
pub fn parse_name(name: &str) -> anyhow::Result<Option<(usize, EstimatorKind)>> {
    let Some(rest) = name.strip_prefix("regions:") else {
        return Ok(None);
    };
    let mut parts = rest.splitn(2, ':');
    let n: usize =
        parts.next().unwrap_or("").parse().map_err(|_| {
            anyhow::anyhow!("`{name}`: expected regions:N with N a positive integer")
        })?;
    anyhow::ensure!((1..=256).contains(&n), "`{name}`: N must be in 1..=256");
    let kind = match parts.next() {
        None => DEFAULT_ESTIMATOR,
        Some(e) => EstimatorKind::parse(e).ok_or_else(|| {
            anyhow::anyhow!(
                "`{name}`: unknown estimator `{e}` (known: {})",
                EstimatorKind::ALL.map(|k| k.name()).join(", ") + ", auto"
            )
        })?,
    };
    Ok(Some((n, kind)))
}

/// The training set of a mission model, built once per process: every `regions:N:E`
/// of one `rover evaluate --controller all` shares it. Keyed by the model hash and the
/// grid, never by the plan's solution.
pub fn training_for(mission: &Mission, grid: &Grid) -> Arc<Training> {
    /// Model hash, grid dims, plan length.
    type Key = (u64, Vec<usize>, usize);
    static CACHE: OnceLock<Mutex<HashMap<Key, Arc<Training>>>> = OnceLock::new();
    let key = (mission.model_hash(), grid.dims.clone(), mission.plan.len());
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(t) = cache.lock().map(|c| c.get(&key).cloned()).ok().flatten() {
        return t;
    }
    let t = Arc::new(Training::build(
        mission,
        grid,
        TrainingConfig::for_mission(mission),
        &mut |m| tracing::info!("regions: {m}"),
    ));
    if let Ok(mut c) = cache.lock() {
        c.insert(key, t.clone());
    }
    t
}

/// Where the store of `regions:N:E` for this mission lives in cache directory `dir`.
/// The name carries the model hash and a hash of everything else the store depends
/// on (store format, plan length and weights, which the training plans are drawn
/// around, the training sizes, N, the estimator, the choice settings new stores get),
/// so a stale file is never picked up;
/// what is loaded is validated again (checksum, version, mission hash, grid).
pub fn cache_path(dir: &Path, mission: &Mission, n: usize, kind: EstimatorKind) -> PathBuf {
    let mut weights: Vec<u64> = mission.plan.iter().map(|e| e.weight.to_bits()).collect();
    weights.sort_unstable();
    weights.dedup();
    // The choice settings new stores get are part of the key: a store keeps its own
    // (it answers the same way after a reload), so a cached one from before a change
    // of the defaults would otherwise go on choosing the old way.
    let key = format!(
        "v{} len{} w{:?} cfg{:?} n{n} {} {:?} {:?}",
        crate::region::store::STORE_FORMAT_VERSION,
        mission.plan.len(),
        weights,
        TrainingConfig::for_mission(mission),
        kind.name(),
        crate::region::store::Lookahead::default(),
        crate::region::store::choice::DEFAULT_CHOICE,
    );
    dir.join(format!(
        "regions-{:016x}-{:016x}-n{n}-{}.store",
        mission.model_hash(),
        xxhash_rust::xxh3::xxh3_64(key.as_bytes()),
        kind.name()
    ))
}

/// The store of `regions:N:E`: from the cache directory if a valid one is there,
/// else built (training shared within the process) and written there atomically.
/// Returns the store and whether it came from the cache.
pub fn store_cached(
    mission: &Mission,
    grid: &Grid,
    n: usize,
    kind: EstimatorKind,
    cache: Option<&Path>,
) -> (RegionStore, bool) {
    let path = cache.map(|d| cache_path(d, mission, n, kind));
    if let Some(p) = &path {
        match RegionStore::load(p, mission) {
            Ok(s) => {
                tracing::info!("regions:{n}:{}: loaded {}", kind.name(), p.display());
                return (s, true);
            }
            Err(StoreError::Io { .. }) => {}
            Err(e) => tracing::warn!("{e}; rebuilding"),
        }
    }
    let store = training_for(mission, grid).store(mission, n, kind);
    if let Some(p) = &path {
        let saved = p
            .parent()
            .map_or(Ok(()), std::fs::create_dir_all)
            .map_err(|e| e.to_string())
            .and_then(|_| store.save(p).map_err(|e| e.to_string()));
        if let Err(e) = saved {
            tracing::warn!("could not cache the region store {}: {e}", p.display());
        }
    }
    (store, false)
}

/// The regions' hook of `rover evaluate`. `plan` (the exact solution of the plan being
/// evaluated) is deliberately unused: the regions controllers must not see it.
pub fn controller_by_name(
    name: &str,
    mission: &Mission,
    grid: &Grid,
    _plan: &PlanSolution,
) -> anyhow::Result<Option<Box<dyn Controller>>> {
    let Some((n, kind)) = parse_name(name)? else {
        return Ok(None);
    };
    let training = training_for(mission, grid);
    let store = training.store(mission, n, kind);
    Ok(Some(Box::new(RegionController::new(store, mission))))
}

/// [`controller_by_name`] with the store taken from / saved to cache directory `cache`.
pub fn controller_by_name_cached(
    name: &str,
    mission: &Mission,
    grid: &Grid,
    _plan: &PlanSolution,
    cache: Option<&Path>,
) -> anyhow::Result<Option<Box<dyn Controller>>> {
    let Some((n, kind)) = parse_name(name)? else {
        return Ok(None);
    };
    let (store, _) = store_cached(mission, grid, n, kind, cache);
    Ok(Some(Box::new(RegionController::new(store, mission))))
}
