//! Measurements of the estimators and the region controllers on a mission's plan
//! (`rover compile --report`). This is the only place the exact solution of the plan
//! is used, and only to measure: error of each estimator against the exact OC, value
//! of each `regions:N:E` against the optimum, and timings.

use std::hint::black_box;
use std::time::Instant;

use rover_model::library::LibraryView;
use rover_model::{Grid, Mission};
use serde::Serialize;

use super::controller::RegionController;
use super::occupancy::forward;
use crate::controllers::Myopic;
use crate::estimator::{EstimatorKind, PlanSummary};
use crate::evaluate::evaluate_plan;
use crate::region::store::{RegionStore, Training};
use crate::solve::PlanSolution;

#[derive(Debug, Clone, Serialize)]
pub struct EstimatorReport {
    pub estimator: &'static str,
    /// Mean |estimated OC - exact OC| / mean |exact OC| over the probes of the plan's
    /// likely start states.
    pub oc_relative_error: f64,
    /// Mean |estimated V - exact V| / mean exact V at the same start states.
    pub value_relative_error: f64,
    /// Mean time of one OC estimate (all probes of the activity), microseconds.
    pub oc_estimate_us: f64,
    /// Mean time of one region choice (OC estimate + nearest prototype), microseconds.
    pub region_choice_us: f64,
    pub points: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct ControllerReport {
    pub controller: String,
    /// The estimator the store uses (for `regions:N`, the one `auto` picked).
    pub estimator: &'static str,
    pub value: f64,
    pub fraction: f64,
    pub library_bytes: usize,
    pub compile_seconds: f64,
    /// Training value kept with an oracle region choice (upper bound).
    pub training_value_kept: f64,
    /// Training value kept with the store's estimator-driven region choice.
    pub training_choice_kept: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub mission: String,
    pub optimal: f64,
    pub myopic: f64,
    pub training_seconds: f64,
    pub estimators: Vec<EstimatorReport>,
    pub controllers: Vec<ControllerReport>,
    /// Table lookup in a region library blob + one decision, nanoseconds.
    pub policy_lookup_ns: f64,
}

/// Start states of each plan position weighted by the optimal policy's occupancy
/// (top `per_position` states).
fn likely_starts(
    mission: &Mission,
    grid: &Grid,
    training: &Training,
    plan: &PlanSolution,
    per_position: usize,
) -> Vec<Vec<(usize, f64)>> {
    let mut occ: Vec<f64> = vec![0.0; grid.len()];
    occ[grid.flat(&grid.point(&mission.initial()))] = 1.0;
    let mut out = Vec::new();
    for (i, e) in mission.plan.iter().enumerate() {
        let mut idx: Vec<usize> = (0..occ.len()).filter(|&r| occ[r] > 1e-9).collect();
        idx.sort_by(|&a, &b| occ[b].total_cmp(&occ[a]));
        idx.truncate(per_position);
        out.push(idx.iter().map(|&r| (r, occ[r])).collect());
        occ = forward(
            &training.model.prus[e.activity],
            grid,
            &plan.policies[i],
            &occ,
        );
    }
    out
}

pub fn estimator_report(
    mission: &Mission,
    training: &Training,
    store: &RegionStore,
    plan: &PlanSolution,
) -> EstimatorReport {
    let grid = &training.model.grid;
    let starts = likely_starts(mission, grid, training, plan, 16);
    let (mut err_oc, mut abs_oc, mut err_v, mut abs_v, mut points) = (0.0, 0.0, 0.0, 0.0, 0usize);
    let mut t_est = 0.0;
    let mut t_region = 0.0;
    let mut calls = 0usize;
    for (i, e) in mission.plan.iter().enumerate() {
        let rest = PlanSummary::new(&mission.plan[i + 1..]);
        let probes = &training.model.probes[e.activity];
        let v_next = &plan.v_star[i + 1];
        let mut est = vec![0.0; probes.len()];
        for &(r, _) in &starts[i] {
            let point = grid.unflat(r);
            let t = Instant::now();
            store.estimator.oc(&rest, &point, probes, &mut est);
            t_est += t.elapsed().as_secs_f64();
            let t = Instant::now();
            black_box(store.region_for_summary(e.activity, e.weight, &rest, &point));
            t_region += t.elapsed().as_secs_f64();
            calls += 1;
            for (d, o) in probes.iter().zip(&est) {
                let exact = v_next[r] - v_next[training.model.minus(&point, d)];
                err_oc += (o - exact).abs();
                abs_oc += exact.abs();
            }
            let v_hat = store.estimator.value_to_go(&rest, &point);
            err_v += (v_hat - v_next[r]).abs();
            abs_v += v_next[r].abs();
            points += 1;
        }
    }
    EstimatorReport {
        estimator: store.estimator.kind().name(),
        oc_relative_error: err_oc / abs_oc.max(1e-300),
        value_relative_error: err_v / abs_v.max(1e-300),
        oc_estimate_us: 1e6 * t_est / calls.max(1) as f64,
        region_choice_us: 1e6 * t_region / calls.max(1) as f64,
        points,
    }
}

/// Nanoseconds for `table_for_activity` + `decide` on a region library blob.
pub fn policy_lookup_ns(store: &RegionStore) -> f64 {
    let Ok(blob) = store.library(0, 1) else {
        return f64::NAN;
    };
    let Ok(view) = LibraryView::parse(&blob) else {
        return f64::NAN;
    };
    let types = store.tables[0].len();
    let states = store.grid.len();
    let n = 2_000_000usize;
    let t = Instant::now();
    let mut acc = 0u64;
    for k in 0..n {
        let a = k % types;
        if let Some(tv) = view.table_for_activity(black_box(a)) {
            acc += tv.decide(0, 0, (k * 7919) % states).unwrap_or(0) as u64;
        }
    }
    black_box(acc);
    1e9 * t.elapsed().as_secs_f64() / n as f64
}

pub fn report(
    mission: &Mission,
    grid: &Grid,
    training: &Training,
    plan: &PlanSolution,
    regions: &[usize],
    kinds: &[EstimatorKind],
    progress: &mut dyn FnMut(&str),
) -> Report {
    let r0 = grid.flat(&grid.point(&mission.initial()));
    let optimal = plan.v_star[0][r0];
    let myopic = evaluate_plan(mission, grid, &Myopic::new(mission, grid));
    let mut estimators = Vec::new();
    let mut controllers = Vec::new();
    let mut lookup = f64::NAN;
    for &kind in kinds {
        for &n in regions {
            progress(&format!("regions:{n}:{}", kind.name()));
            let store = training.store(mission, n, kind);
            if kind != EstimatorKind::Auto && n == *regions.iter().max().unwrap_or(&n) {
                estimators.push(estimator_report(mission, training, &store, plan));
                lookup = policy_lookup_ns(&store);
            }
            let kept = store.training_value_kept;
            let choice = store.training_choice_kept;
            let estimator = store.estimator_kind().name();
            let c = RegionController::new(store, mission);
            let value = evaluate_plan(mission, grid, &c);
            controllers.push(ControllerReport {
                controller: if kind == crate::region::DEFAULT_ESTIMATOR {
                    format!("regions:{n}")
                } else {
                    format!("regions:{n}:{}", kind.name())
                },
                estimator,
                value,
                fraction: value / optimal,
                library_bytes: c.store().table_bytes(),
                compile_seconds: c.store().build_seconds,
                training_value_kept: kept,
                training_choice_kept: choice,
            });
        }
    }
    Report {
        mission: mission.name.clone(),
        optimal,
        myopic,
        training_seconds: training.seconds,
        estimators,
        controllers,
        policy_lookup_ns: lookup,
    }
}
