//! OC regions (paper section 5, "divide the space of opportunity cost into a small set
//! of regions ... for each region, an optimal policy would be computed off-line"):
//! prototype value-to-go curves chosen by value ([`cluster`]) from random plans drawn
//! from the mission's activity types ([`samples`]), and the `regions:N[:ESTIMATOR]`
//! controllers ([`controller`]) that `rover evaluate` compares.

pub mod cluster;
pub mod controller;
pub mod heldout;
pub mod occupancy;
pub mod report;
pub mod samples;

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use rover_model::{Grid, Mission};

use crate::estimator::EstimatorKind;
use crate::evaluate::Controller;
use crate::library::{Training, TrainingConfig};
use crate::solve::PlanSolution;
pub use controller::RegionController;

/// Region counts of the comparison table.
pub const STANDARD_REGIONS: [usize; 6] = [1, 2, 4, 8, 16, 32];
/// The estimator of `regions:N` without a suffix.
pub const DEFAULT_ESTIMATOR: EstimatorKind = EstimatorKind::Auto;

/// Names `rover evaluate --controller all` lists after the base controllers.
pub fn standard_names() -> Vec<String> {
    let mut names: Vec<String> = STANDARD_REGIONS
        .iter()
        .map(|n| format!("regions:{n}"))
        .collect();
    for kind in EstimatorKind::ALL {
        {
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
    static CACHE: OnceLock<Mutex<HashMap<(u64, Vec<usize>, usize), Arc<Training>>>> =
        OnceLock::new();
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
