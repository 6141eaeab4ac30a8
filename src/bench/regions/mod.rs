//! `rover bench regions`: how long the on-board decision pieces of the region
//! libraries take (OC estimate under 10 us, region and policy lookup under
//! 100 ns), per mission and per estimator, against those bounds.

pub mod pieces;
pub mod queries;
pub mod timing;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rover_model::{Grid, Mission};
use rover_solver::estimator::EstimatorKind;
use rover_solver::pru::discretise;
use rover_solver::region::store_cached;
use rover_solver::solve::solve_plan;
use serde::Serialize;

pub use pieces::{Effort, Pieces};

/// The bounds, nanoseconds.
pub const OC_ESTIMATE_BOUND_NS: f64 = 10_000.0;
pub const LOOKUP_BOUND_NS: f64 = 100.0;

/// Estimators measured, in the order of the report.
pub const ESTIMATORS: [EstimatorKind; 3] = [
    EstimatorKind::Learned,
    EstimatorKind::Lagrange,
    EstimatorKind::Curves,
];

pub struct Options {
    pub regions: usize,
    /// Region store cache (as `rover evaluate`); `None`: build afresh, keep nothing.
    pub cache: Option<PathBuf>,
    /// Likely start states per plan position.
    pub per_position: usize,
    pub effort: Effort,
}

/// Measured time / bound (below 1 meets the bound).
#[derive(Debug, Clone, Serialize)]
pub struct Ratios {
    pub oc_estimate_p50: f64,
    pub oc_estimate_p99: f64,
    pub region_lookup_p50: f64,
    pub region_lookup_p99: f64,
    pub policy_lookup_p50: f64,
    pub policy_lookup_p99: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct EstimatorRow {
    pub estimator: &'static str,
    #[serde(flatten)]
    pub pieces: Pieces,
    pub ratios: Ratios,
    /// Whether the store came from the cache (else it was trained in this run).
    pub cached: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct MissionRow {
    pub mission: String,
    pub file: String,
    pub queries: usize,
    pub estimators: Vec<EstimatorRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Bounds {
    pub oc_estimate_ns: f64,
    pub region_lookup_ns: f64,
    pub policy_lookup_ns: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub regions: usize,
    /// 1, 5 and 15 minute load averages when the run ended (idle or loaded).
    pub load_average: Vec<f64>,
    pub bounds: Bounds,
    pub missions: Vec<MissionRow>,
}

fn load_average() -> Vec<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| {
            s.split_whitespace()
                .take(3)
                .filter_map(|x| x.parse().ok())
                .collect()
        })
        .unwrap_or_default()
}

fn ratios(p: &Pieces) -> Ratios {
    Ratios {
        oc_estimate_p50: p.oc_estimate.p50_ns / OC_ESTIMATE_BOUND_NS,
        oc_estimate_p99: p.oc_estimate.p99_ns / OC_ESTIMATE_BOUND_NS,
        region_lookup_p50: p.region_lookup.p50_ns / LOOKUP_BOUND_NS,
        region_lookup_p99: p.region_lookup.p99_ns / LOOKUP_BOUND_NS,
        policy_lookup_p50: p.policy_lookup.p50_ns / LOOKUP_BOUND_NS,
        policy_lookup_p99: p.policy_lookup.p99_ns / LOOKUP_BOUND_NS,
    }
}

fn mission_row(
    path: &Path,
    mission: &Mission,
    opts: &Options,
    progress: &mut dyn FnMut(&str),
) -> Result<MissionRow> {
    let grid = Grid::new(mission);
    let prus = discretise(mission, &grid);
    let plan = solve_plan(mission, &grid);
    let queries = queries::likely_starts(mission, &grid, &prus, &plan, opts.per_position);
    let mut estimators = Vec::new();
    for kind in ESTIMATORS {
        progress(&format!(
            "{}: regions:{}:{} ({} queries)",
            mission.name,
            opts.regions,
            kind.name(),
            queries.len()
        ));
        let (store, cached) =
            store_cached(mission, &grid, opts.regions, kind, opts.cache.as_deref());
        let pieces = pieces::measure_store(mission, &grid, &prus, &store, &queries, opts.effort)
            .with_context(|| format!("{} with estimator {}", path.display(), kind.name()))?;
        estimators.push(EstimatorRow {
            estimator: kind.name(),
            ratios: ratios(&pieces),
            pieces,
            cached,
        });
    }
    Ok(MissionRow {
        mission: mission.name.clone(),
        file: path.display().to_string(),
        queries: queries.len(),
        estimators,
    })
}

/// Measure every mission (already loaded and validated by the caller).
pub fn run(
    missions: &[(PathBuf, Mission)],
    opts: &Options,
    progress: &mut dyn FnMut(&str),
) -> Result<Report> {
    let mut rows = Vec::new();
    for (path, m) in missions {
        rows.push(mission_row(path, m, opts, progress)?);
    }
    Ok(Report {
        regions: opts.regions,
        load_average: load_average(),
        bounds: Bounds {
            oc_estimate_ns: OC_ESTIMATE_BOUND_NS,
            region_lookup_ns: LOOKUP_BOUND_NS,
            policy_lookup_ns: LOOKUP_BOUND_NS,
        },
        missions: rows,
    })
}

/// The human table: one line per mission and estimator.
pub fn table(r: &Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "regions:{} (load average {:?}); p50 / p99 per call, ratio = p50 / bound",
        r.regions, r.load_average
    );
    let _ = writeln!(
        s,
        "{:<14} {:<9} {:>20} {:>20} {:>18} {:>18}",
        "mission",
        "estimator",
        "OC estimate us",
        "region choice us",
        "region lookup ns",
        "policy lookup ns"
    );
    for m in &r.missions {
        for e in &m.estimators {
            let p = &e.pieces;
            let _ = writeln!(
                s,
                "{:<14} {:<9} {:>8.2} / {:>7.2} ({:.2}) {:>8.2} / {:>9.2} {:>6.1} / {:>5.1} ({:.2}) {:>6.1} / {:>5.1} ({:.2})",
                m.mission,
                e.estimator,
                p.oc_estimate.p50_ns / 1e3,
                p.oc_estimate.p99_ns / 1e3,
                e.ratios.oc_estimate_p50,
                p.region_choice.p50_ns / 1e3,
                p.region_choice.p99_ns / 1e3,
                p.region_lookup.p50_ns,
                p.region_lookup.p99_ns,
                e.ratios.region_lookup_p50,
                p.policy_lookup.p50_ns,
                p.policy_lookup.p99_ns,
                e.ratios.policy_lookup_p50,
            );
        }
    }
    s
}
