//! The four on-board decision pieces of one region store, each measured on the same
//! queries through the public API the compiler and controller processes call:
//!
//! - `oc_estimate`: the rest of the plan summarised and the OC estimated at the
//!   store's probe offsets around the resources now (`Estimator::oc`);
//! - `region_choice`: `RegionStore::region_for` (estimate + the region whose policy
//!   does best against it), what the compiler process runs at each activity start;
//! - `region_lookup`: in the library blob of the chosen region, the table of the
//!   activity about to run (`LibraryView::table_for_activity`, the controller's
//!   first step of every decision);
//! - `policy_lookup`: one whole decision as the controller serves it
//!   (`HeldLibrary::decide`: table, cell, block check, module byte).

use std::hint::black_box;

use anyhow::{Context, Result};
use rover_controller::HeldLibrary;
use rover_model::library::LibraryView;
use rover_model::msg::DecisionRequest;
use rover_model::{Grid, Mission};
use rover_solver::estimator::PlanSummary;
use rover_solver::pru::Pru;
use rover_solver::region::store::RegionStore;
use serde::Serialize;

use super::queries::Query;
use super::timing::{measure, Timing};

/// How many samples each piece gets, and calls per sample.
#[derive(Debug, Clone, Copy)]
pub struct Effort {
    /// Samples of the microsecond pieces (each call timed on its own).
    pub slow_samples: usize,
    /// Samples of the nanosecond pieces.
    pub fast_samples: usize,
    /// Calls per sample of the nanosecond pieces.
    pub fast_batch: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Pieces {
    pub oc_estimate: Timing,
    pub region_choice: Timing,
    pub region_lookup: Timing,
    pub policy_lookup: Timing,
    /// Distinct regions the queries chose (how many blobs the lookups ran over).
    pub regions_chosen: usize,
}

pub fn measure_store(
    mission: &Mission,
    grid: &Grid,
    prus: &[Pru],
    store: &RegionStore,
    queries: &[Query],
    effort: Effort,
) -> Result<Pieces> {
    anyhow::ensure!(!queries.is_empty(), "no queries to measure on");
    let n = queries.len();
    let points: Vec<Vec<usize>> = queries.iter().map(|q| grid.unflat(q.r_flat)).collect();
    let max_probes = store.probes.iter().map(Vec::len).max().unwrap_or(0);
    let mut out = vec![0.0; max_probes];

    let oc_estimate = measure(n, 1, effort.slow_samples, |k| {
        let q = &queries[k];
        let a = mission.plan[q.position].activity;
        let probes = &store.probes[a];
        let rest = PlanSummary::new(black_box(&mission.plan[q.position + 1..]));
        store.estimator.oc(
            &rest,
            black_box(&points[k]),
            probes,
            &mut out[..probes.len()],
        );
        black_box(&out);
    });

    let region_choice = measure(n, 1, effort.slow_samples, |k| {
        let q = &queries[k];
        black_box(store.region_for(black_box(&mission.plan[q.position..]), q.r_flat));
    });

    // The region each query is served from, and its library as the controller holds it.
    let chosen: Vec<u32> = queries
        .iter()
        .map(|q| store.region_for(&mission.plan[q.position..], q.r_flat))
        .collect();
    let mut regions: Vec<u32> = chosen.clone();
    regions.sort_unstable();
    regions.dedup();
    let mut blobs = vec![Vec::new(); store.region_count()];
    for &k in &regions {
        blobs[k as usize] = store
            .library(k, 1)
            .with_context(|| format!("building the library of region {k}"))?;
    }
    let views: Vec<Option<LibraryView<'_>>> = blobs
        .iter()
        .map(|b| (!b.is_empty()).then(|| LibraryView::parse(b)).transpose())
        .collect::<Result<_, _>>()
        .context("parsing a library blob")?;
    let held: Vec<Option<HeldLibrary>> = blobs
        .iter()
        .map(|b| {
            (!b.is_empty())
                .then(|| HeldLibrary::from_bytes(b.clone(), 0, mission, store.mission_hash, grid))
                .transpose()
        })
        .collect::<Result<_, _>>()
        .context("holding a library blob as the controller does")?;

    let activities: Vec<usize> = queries
        .iter()
        .map(|q| mission.plan[q.position].activity)
        .collect();
    let region_lookup = measure(n, effort.fast_batch, effort.fast_samples, |k| {
        if let Some(v) = &views[chosen[k] as usize] {
            black_box(v.table_for_activity(black_box(activities[k])));
        }
    });

    // Requests at reachable (level, quality) rows, cycling through the levels.
    let requests: Vec<DecisionRequest> = queries
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let a = activities[k];
            let pru = &prus[a];
            let l = k % pru.level_count().max(1);
            let qualities: Vec<usize> = pru.reachable[l]
                .iter()
                .enumerate()
                .filter_map(|(q, &r)| r.then_some(q))
                .collect();
            let quality = qualities
                .get(k % qualities.len().max(1))
                .copied()
                .unwrap_or(0);
            // The controller is asked in resource units, not grid indices.
            let amounts: Vec<u64> = points[k]
                .iter()
                .zip(&grid.steps)
                .map(|(&x, &step)| x as u64 * step)
                .collect();
            DecisionRequest::new(
                store.mission_hash,
                k as u64,
                0,
                q.position as u32,
                a as u32,
                l as u32,
                quality as u32,
                &amounts,
            )
        })
        .collect();
    let policy_lookup = measure(n, effort.fast_batch, effort.fast_samples, |k| {
        if let Some(h) = &held[chosen[k] as usize] {
            black_box(h.decide(black_box(&requests[k])));
        }
    });
    Ok(Pieces {
        oc_estimate,
        region_choice,
        region_lookup,
        policy_lookup,
        regions_chosen: regions.len(),
    })
}
