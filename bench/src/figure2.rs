//! The paper's Figure 2 on a generated instance: one PRU of 3 levels, 5 modules plus
//! skip per level, one resource (time) of 10,000 units at unit 1, 101 quality levels,
//! about 30 outcomes per module and input quality. Coarse units `u` coarsen the
//! resource (step `u`) and the quality (`floor(100/u) + 1` levels, `q -> floor(q/u)`),
//! as the paper did; the coarse policy is evaluated in the fine model.

use std::collections::BTreeMap;

use rover_model::{
    ActivityType, Grid, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource, Use,
};
use serde::Serialize;

use super::median_times;
use crate::evaluate::evaluate_pru;
use crate::pru::discretise;
use crate::solve::{
    plan_backups, plan_fmas, solve_plan, solve_plan_dense, solve_plan_terminal, PolicyTable,
    RunPolicy,
};

pub const UNITS: [u64; 5] = [1, 10, 20, 40, 80];
/// Extra units written as mission files for the mdptoolbox comparison.
pub const EXTRA_UNITS: [u64; 2] = [2, 5];
const Q: usize = 101;
const ALLOCATION: u64 = 10_000;

/// The fine (unit 1) instance; deterministic.
pub fn fine_mission() -> Mission {
    // Five durations around the module's mean and six output qualities around its
    // target: 30 outcomes per module and input quality (fewer where clamping merges).
    let dur_factor = [0.6, 0.8, 1.0, 1.25, 1.5];
    let dur_p = [0.1, 0.2, 0.4, 0.2, 0.1];
    let q_off: [i64; 6] = [-12, -6, -2, 2, 6, 10];
    let q_p = [0.05, 0.15, 0.3, 0.3, 0.15, 0.05];
    let levels = (0..3)
        .map(|l| Level {
            name: format!("level{l}"),
            modules: (1..=5)
                .map(|j| {
                    let mean = 380.0 * j as f64 * (1.0 + 0.3 * l as f64);
                    let gain = 0.12 + 0.15 * j as f64; // fraction of the gap to 100 closed
                    let mut outcomes = Vec::new();
                    for q in 0..Q {
                        let target = q as f64 + (100.0 - q as f64) * gain.min(0.95);
                        for (dq, pq) in q_off.iter().zip(q_p) {
                            let q_out = (target.round() as i64 + dq).clamp(0, 100) as usize;
                            for (f, pd) in dur_factor.iter().zip(dur_p) {
                                outcomes.push(Outcome {
                                    from: QualityRange { lo: q, hi: q },
                                    q: q_out,
                                    p: pq * pd,
                                    use_: [(mean * f).round() as u64].into(),
                                });
                            }
                        }
                    }
                    Module {
                        name: format!("m{}-{}", l, j),
                        outcomes,
                    }
                })
                .collect(),
        })
        .collect();
    Mission {
        name: "figure2".into(),
        quality_levels: Q,
        resources: vec![Resource {
            name: "time".into(),
            unit: "s".into(),
            initial: ALLOCATION,
            step: 1,
        }],
        activities: vec![ActivityType {
            name: "task".into(),
            // convex reward: high quality is worth disproportionately more
            reward: (0..Q)
                .map(|q| 10.0 * (q as f64 / 100.0).powf(1.5))
                .collect(),
            levels,
        }],
        plan: vec![PlanEntry {
            activity: 0,
            weight: 1.0,
        }],
    }
}

/// Quality levels at unit `u` and the map of a fine quality to its coarse level.
pub fn coarse_quality(u: u64) -> (usize, impl Fn(usize) -> usize) {
    let levels = (Q - 1) / u as usize + 1;
    (levels, move |q: usize| (q / u as usize).min(levels - 1))
}

/// The mission at unit `u`: resource step `u`, qualities bucketed by `u`. A coarse
/// input quality's rows average the rows of its bucket's fine input qualities, and its
/// reward is the bucket's mean reward.
pub fn coarse_mission(fine: &Mission, u: u64) -> Mission {
    if u == 1 {
        return fine.clone();
    }
    let (nq, map) = coarse_quality(u);
    let fine_q = fine.quality_levels;
    let members = |qc: usize| -> Vec<usize> { (0..fine_q).filter(|&q| map(q) == qc).collect() };
    let mut m = fine.clone();
    m.quality_levels = nq;
    for r in &mut m.resources {
        r.step *= u;
    }
    for (act, fine_act) in m.activities.iter_mut().zip(&fine.activities) {
        act.reward = (0..nq)
            .map(|qc| {
                let v: Vec<f64> = members(qc)
                    .into_iter()
                    .map(|q| fine_act.reward[q])
                    .collect();
                v.iter().sum::<f64>() / v.len() as f64
            })
            .collect();
        for (level, fine_level) in act.levels.iter_mut().zip(&fine_act.levels) {
            for (module, fine_module) in level.modules.iter_mut().zip(&fine_level.modules) {
                let mut rows = Vec::new();
                for qc in 0..nq {
                    let bucket: Vec<usize> = members(qc);
                    let mut agg: BTreeMap<(usize, Use), f64> = BTreeMap::new();
                    for &q in &bucket {
                        for o in fine_module.outcomes_from(q) {
                            *agg.entry((map(o.q), o.use_)).or_default() +=
                                o.p / bucket.len() as f64;
                        }
                    }
                    rows.extend(agg.into_iter().map(|((q, use_), p)| Outcome {
                        from: QualityRange { lo: qc, hi: qc },
                        q,
                        p,
                        use_,
                    }));
                }
                module.outcomes = rows;
            }
        }
    }
    m
}

/// The coarse policy as a fine table: fine state `(l, q, r)` takes the coarse decision
/// at `(l, floor(q/u), floor(r/u))`.
pub fn lift_policy(coarse: &PolicyTable, u: u64, fine_states: usize) -> PolicyTable {
    let (_, map) = coarse_quality(u);
    let mut t = PolicyTable::new(coarse.levels, Q, fine_states);
    for l in 0..coarse.levels {
        for q in 0..Q {
            let src = coarse.row(l, map(q));
            for (r, d) in t.row_mut(l, q).iter_mut().enumerate() {
                *d = src[(r / u as usize).min(coarse.states - 1)];
            }
        }
    }
    t
}

#[derive(Debug, Clone, Serialize)]
pub struct SweepRow {
    pub unit: u64,
    /// Median wall time of the solve (discretisation included), seconds.
    pub seconds: f64,
    /// CPU seconds (all threads) of the median run.
    pub cpu_seconds: f64,
    pub states: usize,
    /// One byte per state (every `(l, q)` row, reachable or not).
    pub policy_bytes: usize,
    /// The same tables with runs of equal decisions along `r` stored once
    /// ([`RunPolicy`]); `None` if a table is too big for its u32 indices.
    pub policy_bytes_rle: Option<usize>,
    /// `1 - V(coarse policy in the fine model) / V*(fine)` at the initial allocation.
    pub value_loss: f64,
    pub value: f64,
    /// Outcome backups of the model (outcomes x admissible states: what an explicit
    /// MDP solver does per transition), and per second of `seconds`. Levels held as
    /// runs (`solve::steps`) sum once per run instead of once per state, so this can
    /// exceed the machine's FMA rate.
    pub backups: u64,
    pub backups_per_s: f64,
    /// The same solve with every level through the dense kernel (`solve_plan_dense`,
    /// timed in the same run): median wall seconds, and backups per second.
    pub dense_seconds: f64,
    pub dense_backups_per_s: f64,
    /// Multiply-adds the dense kernel executes (fewer than the backups: the last
    /// level sums over distinct costs, factored modules mix first, see
    /// `solve::plan_fmas`), and per second of `dense_seconds`.
    pub fmas: u64,
    pub fmas_per_s: f64,
}

/// The sweep: each unit solved `repeats` times (median), its policy evaluated in the
/// fine model.
pub fn sweep(repeats: usize) -> Vec<SweepRow> {
    let fine = fine_mission();
    let fine_grid = Grid::new(&fine);
    let fine_prus = discretise(&fine, &fine_grid);
    let zero = vec![0.0; fine_grid.len()];
    let fine_w = solve_plan_terminal(&fine_prus[0], 1.0, &zero);
    let r0 = fine_grid.len() - 1;
    let mut rows = Vec::new();
    let mut optimum = f64::NAN;
    for u in UNITS {
        let m = coarse_mission(&fine, u);
        let grid = Grid::new(&m);
        let (seconds, cpu_seconds, sol) = median_times(repeats, || solve_plan(&m, &grid));
        let (dense_seconds, _, dense) = median_times(repeats, || solve_plan_dense(&m, &grid));
        assert!(
            dense.v_star[0] == sol.v_star[0] && dense.policies == sol.policies,
            "unit {u}: the dense kernel and the runs disagree"
        );
        let prus = discretise(&m, &grid);
        let backups = plan_backups(&m, &prus, &grid);
        let fmas = plan_fmas(&m, &prus, &grid);
        let lifted = lift_policy(&sol.policies[0], u, fine_grid.len());
        let value = evaluate_pru(&fine_prus[0], &fine_grid, &lifted, &fine_w)[r0];
        if u == 1 {
            optimum = sol.v_star[0][r0];
        }
        rows.push(SweepRow {
            unit: u,
            seconds,
            cpu_seconds,
            states: sol.states,
            policy_bytes: sol.policies.iter().map(|p| p.bytes()).sum(),
            policy_bytes_rle: sol
                .policies
                .iter()
                .map(|p| RunPolicy::from_table(p).map(|c| c.bytes()))
                .sum(),
            value_loss: 1.0 - value / optimum,
            value,
            backups,
            backups_per_s: backups as f64 / seconds,
            dense_seconds,
            dense_backups_per_s: backups as f64 / dense_seconds,
            fmas,
            fmas_per_s: fmas as f64 / dense_seconds,
        });
    }
    rows
}
