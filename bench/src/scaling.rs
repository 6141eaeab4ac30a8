//! Scaling figures: plan length (10, 100, 1000 activities), number of resources (1, 2,
//! 3, with grid size growing accordingly) and a 100-activity sol built from the
//! embedded default mission (3 resources). Each figure is the median of `repeats`.

use rover_model::{
    ActivityType, Grid, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource,
};
use serde::Serialize;

use super::{machine::peak_rss_bytes, median_times};
use crate::pru::discretise;
use crate::solve::{plan_backups, plan_fmas, solve_plan_policy, solve_plan_runs};

#[derive(Debug, Clone, Serialize)]
pub struct ScalingRow {
    pub case: String,
    pub activities: usize,
    pub resources: usize,
    pub grid_states: usize,
    pub seconds: f64,
    /// CPU seconds (all threads) of the median run.
    pub cpu_seconds: f64,
    pub states: usize,
    /// Outcome backups of the model and the dense kernel's multiply-adds (as
    /// [`super::figure2::SweepRow`]), per second of `seconds`. With one resource some
    /// levels may be held as runs (`solve::steps`), which execute fewer: `fmas_per_s`
    /// is then the dense kernel's work per second of the solve, not what ran.
    pub backups: u64,
    pub backups_per_s: f64,
    pub fmas: u64,
    pub fmas_per_s: f64,
    /// Peak RSS of the whole process after this row (monotone over the run; the
    /// solves keep only live value arrays and hold policies as runs, like `rover solve`).
    pub peak_rss_bytes: u64,
}

/// splitmix64: a tiny deterministic generator (no dependency needed for a fixed instance).
struct Mix(u64);
impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// A generated sol: 4 activity types of 3 levels x 3 modules, 6 quality levels,
/// quality-dependent rows; `resources` resources with the given grid points each.
pub fn generated_mission(activities: usize, resources: usize, points: u64) -> Mission {
    let mut rng = Mix(42 + resources as u64);
    let nq = 6;
    let types = (0..4)
        .map(|a| ActivityType {
            name: format!("type{a}"),
            reward: (0..nq)
                .map(|q| (q * q) as f64 * (1.0 + a as f64 * 0.5))
                .collect(),
            levels: (0..3)
                .map(|l| Level {
                    name: format!("l{l}"),
                    modules: (1..=3u64)
                        .map(|j| {
                            let mut outcomes = Vec::new();
                            for (lo, hi) in [(0, 2), (3, nq - 1)] {
                                for k in 0..4 {
                                    outcomes.push(Outcome {
                                        from: QualityRange { lo, hi },
                                        q: ((j as usize + k + lo / 2) % nq).max(1),
                                        p: 0.25,
                                        use_: (0..resources)
                                            .map(|_| (points / 40) * j + rng.below(points / 20 + 1))
                                            .collect(),
                                    });
                                }
                            }
                            Module {
                                name: format!("m{j}"),
                                outcomes,
                            }
                        })
                        .collect(),
                })
                .collect(),
        })
        .collect();
    Mission {
        name: format!("generated-{activities}x{resources}"),
        quality_levels: nq,
        resources: (0..resources)
            .map(|k| Resource {
                name: format!("r{k}"),
                unit: "u".into(),
                initial: points - 1,
                step: 1,
            })
            .collect(),
        activities: types,
        plan: (0..activities)
            .map(|i| PlanEntry {
                activity: i % 4,
                weight: 1.0,
            })
            .collect(),
    }
}

/// The embedded default mission with its plan cycled to `n` activities.
pub fn sol_of(n: usize) -> Mission {
    let mut m = rover_model::mission::default_mission();
    let base = m.plan.clone();
    m.plan = (0..n).map(|i| base[i % base.len()].clone()).collect();
    m.name = format!("{}-x{n}", m.name);
    m
}

fn measure(case: &str, m: &Mission, repeats: usize) -> ScalingRow {
    let grid = Grid::new(m);
    // What `rover solve` does: only the live value arrays, policies held as runs.
    let (seconds, cpu_seconds, states) = median_times(repeats, || {
        solve_plan_runs(m, &grid)
            .map(|s| s.states)
            .unwrap_or_else(|| solve_plan_policy(m, &grid).states)
    });
    let prus = discretise(m, &grid);
    let backups = plan_backups(m, &prus, &grid);
    let fmas = plan_fmas(m, &prus, &grid);
    ScalingRow {
        case: case.into(),
        activities: m.plan.len(),
        resources: m.resources.len(),
        grid_states: grid.len(),
        seconds,
        cpu_seconds,
        states,
        backups,
        backups_per_s: backups as f64 / seconds,
        fmas,
        fmas_per_s: fmas as f64 / seconds,
        peak_rss_bytes: peak_rss_bytes(),
    }
}

/// Grid points per resource for the resource sweep (about 2k, 22k, 64k states).
const POINTS: [u64; 3] = [2001, 150, 40];

/// The scaling instances as `(file stem, mission)`, for `rover solve` and memory
/// measurements outside this process (`bench-plan-<n>`, `bench-resources-<k>`).
pub fn instances() -> Vec<(String, Mission)> {
    let mut v: Vec<(String, Mission)> = [10, 100, 1000]
        .into_iter()
        .map(|n| {
            (
                format!("bench-plan-{n}"),
                generated_mission(n, 2, POINTS[1]),
            )
        })
        .collect();
    for k in 1..=3 {
        v.push((
            format!("bench-resources-{k}"),
            generated_mission(100, k, POINTS[k - 1]),
        ));
    }
    v
}

pub fn scaling(repeats: usize) -> Vec<ScalingRow> {
    let mut rows = Vec::new();
    for n in [10, 100, 1000] {
        rows.push(measure(
            "plan-length",
            &generated_mission(n, 2, POINTS[1]),
            repeats,
        ));
    }
    for k in 1..=3 {
        rows.push(measure(
            "resources",
            &generated_mission(100, k, POINTS[k - 1]),
            repeats,
        ));
    }
    rows.push(measure("sol-default-x100", &sol_of(100), repeats));
    rows
}
