//! The paper's Figure 2 on a generated instance: one PRU of 3 levels, 5 modules plus
//! skip per level, one resource (time) of 10,000 units at unit 1, 101 quality levels,
//! about 30 outcomes per module and input quality. Coarse units `u` coarsen the
//! resource (step `u`) and the quality (`floor(100/u) + 1` levels, `q -> floor(q/u)`),
//! as the paper did; the coarse policy is evaluated in the fine model.

use std::collections::BTreeMap;

use rover_model::mission::{ConsumptionRow, Factored, QualityRow};
use rover_model::{ActivityType, Grid, Level, Mission, Module, PlanEntry, QualityRange, Resource};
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

/// The factored descriptor of every module, by level then module: what the mission
/// files are written with (`toml_out::factored_toml`), and what a [`Mission`]'s outcome
/// rows are the product of.
pub type Forms = Vec<Vec<Factored>>;

/// Five durations around the module's mean, with their probabilities.
const DUR_FACTOR: [f64; 5] = [0.6, 0.8, 1.0, 1.25, 1.5];
const DUR_P: [f64; 5] = [0.1, 0.2, 0.4, 0.2, 0.1];
/// Six output qualities around the module's target, with their probabilities.
const Q_OFF: [i64; 6] = [-12, -6, -2, 2, 6, 10];
const Q_P: [f64; 6] = [0.05, 0.15, 0.3, 0.3, 0.15, 0.05];

/// The fine (unit 1) instance; deterministic.
pub fn fine_mission() -> Mission {
    instance(1).0
}

/// The instance at unit `u` (resource step `u`, qualities bucketed by `u`, see
/// [`coarse_mission`]) and the factored form of its modules. The mission's outcome
/// rows are exactly the product of the factors ([`Factored::expand`]), which is what
/// its mission file (written factored) loads as.
pub fn instance(u: u64) -> (Mission, Forms) {
    let fine = fine_forms();
    let forms = if u == 1 {
        fine
    } else {
        fine.iter()
            .map(|level| level.iter().map(|f| coarse_form(f, u)).collect())
            .collect()
    };
    let (nq, map) = coarse_quality(u);
    let members = |qc: usize| -> Vec<usize> { (0..Q).filter(|&q| map(q) == qc).collect() };
    // Convex reward: high quality is worth disproportionately more. A coarse level's
    // reward is the mean reward of its bucket.
    let fine_reward: Vec<f64> = (0..Q)
        .map(|q| 10.0 * (q as f64 / 100.0).powf(1.5))
        .collect();
    let reward = if u == 1 {
        fine_reward
    } else {
        (0..nq)
            .map(|qc| {
                let v: Vec<f64> = members(qc).into_iter().map(|q| fine_reward[q]).collect();
                v.iter().sum::<f64>() / v.len() as f64
            })
            .collect()
    };
    let levels = forms
        .iter()
        .enumerate()
        .map(|(l, level)| Level {
            name: format!("level{l}"),
            modules: level
                .iter()
                .enumerate()
                .map(|(j, f)| Module {
                    name: format!("m{}-{}", l, j + 1),
                    outcomes: f.expand(),
                })
                .collect(),
        })
        .collect();
    let mission = Mission {
        name: "figure2".into(),
        quality_levels: nq,
        resources: vec![Resource {
            name: "time".into(),
            unit: "s".into(),
            initial: ALLOCATION,
            step: u,
        }],
        activities: vec![ActivityType {
            name: "task".into(),
            reward,
            levels,
        }],
        plan: vec![PlanEntry {
            activity: 0,
            weight: 1.0,
        }],
    };
    (mission, forms)
}

/// The fine modules: from input quality `q`, module `j` of level `l` closes a share of
/// the gap to quality 100 (six output qualities around that target) and takes one of
/// five durations around its mean, independently: 30 outcomes per input quality (fewer
/// distinct ones where clamping at 100 merges qualities).
fn fine_forms() -> Forms {
    (0..3)
        .map(|l| {
            (1..=5)
                .map(|j| {
                    let mean = 380.0 * j as f64 * (1.0 + 0.3 * l as f64);
                    let gain = 0.12 + 0.15 * j as f64; // fraction of the gap to 100 closed
                    let per_q: Vec<Vec<(usize, usize, f64)>> = (0..Q)
                        .map(|q| {
                            let target = q as f64 + (100.0 - q as f64) * gain.min(0.95);
                            Q_OFF
                                .iter()
                                .zip(Q_P)
                                .enumerate()
                                .map(|(i, (dq, pq))| {
                                    let q_out = (target.round() as i64 + dq).clamp(0, 100) as usize;
                                    (i, q_out, pq)
                                })
                                .collect()
                        })
                        .collect();
                    Factored {
                        quality: merge_runs(&per_q),
                        consumption: DUR_FACTOR
                            .iter()
                            .zip(DUR_P)
                            .map(|(f, pd)| ConsumptionRow {
                                from: QualityRange { lo: 0, hi: Q - 1 },
                                p: pd,
                                use_: [(mean * f).round() as u64].into(),
                            })
                            .collect(),
                    }
                })
                .collect()
        })
        .collect()
}

/// A coarse module at unit `u`: a coarse input quality's output-quality distribution
/// averages those of its bucket's fine input qualities (output qualities mapped to
/// their coarse level); the durations are the fine ones (the resource's step coarsens
/// them).
fn coarse_form(fine: &Factored, u: u64) -> Factored {
    let (nq, map) = coarse_quality(u);
    let per_q: Vec<Vec<(usize, usize, f64)>> = (0..nq)
        .map(|qc| {
            let bucket: Vec<usize> = (0..Q).filter(|&q| map(q) == qc).collect();
            let mut agg: BTreeMap<usize, f64> = BTreeMap::new();
            for &q in &bucket {
                for r in fine.quality.iter().filter(|r| r.from.contains(q)) {
                    *agg.entry(map(r.q)).or_default() += r.p / bucket.len() as f64;
                }
            }
            agg.into_iter().map(|(q, p)| (q, q, p)).collect()
        })
        .collect();
    let all = QualityRange { lo: 0, hi: nq - 1 };
    Factored {
        quality: merge_runs(&per_q),
        consumption: fine
            .consumption
            .iter()
            .map(|c| ConsumptionRow { from: all, ..*c })
            .collect(),
    }
}

/// Quality rows from each input quality's `(key, q, p)` entries (keys distinct and
/// ascending within an input quality): one row per run of consecutive input qualities
/// with the same entry for a key, rows ordered by key then run. Every input quality
/// then meets its entries in key order, so the product rows that apply to it come in
/// the order of writing them out one input quality at a time.
fn merge_runs(per_q: &[Vec<(usize, usize, f64)>]) -> Vec<QualityRow> {
    let mut runs: Vec<(usize, QualityRow)> = Vec::new();
    for (q, entries) in per_q.iter().enumerate() {
        for &(key, q_out, p) in entries {
            // The open run of this key, if it ends at the previous input quality with
            // the same entry.
            let open = runs
                .iter_mut()
                .rev()
                .find(|(k, _)| *k == key)
                .filter(|(_, r)| {
                    r.from.hi + 1 == q && r.q == q_out && r.p.to_bits() == p.to_bits()
                });
            match open {
                Some((_, r)) => r.from.hi = q,
                None => runs.push((
                    key,
                    QualityRow {
                        from: QualityRange { lo: q, hi: q },
                        q: q_out,
                        p,
                    },
                )),
            }
        }
    }
    // Stable: runs of a key stay in input-quality order.
    runs.sort_by_key(|(k, _)| *k);
    runs.into_iter().map(|(_, r)| r).collect()
}

/// Quality levels at unit `u` and the map of a fine quality to its coarse level.
pub fn coarse_quality(u: u64) -> (usize, impl Fn(usize) -> usize) {
    let levels = (Q - 1) / u as usize + 1;
    (levels, move |q: usize| (q / u as usize).min(levels - 1))
}

/// The mission at unit `u`: resource step `u`, qualities bucketed by `u` (the
/// modules of [`instance`]); `fine` is the unit-1 instance, returned for `u = 1`.
pub fn coarse_mission(fine: &Mission, u: u64) -> Mission {
    if u == 1 {
        return fine.clone();
    }
    instance(u).0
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
