//! Plan repair by value curves against the first rule (descriptor value per resource)
//! on generated perturbed plans: random missions of several activity types (1-3
//! levels, 1-3 modules, costs and qualities drawn), a remaining plan of 3-6 entries
//! and resources left drawn below what it needs, as an uplink or a perturbation
//! leaves it. Each repaired rest is valued exactly (the compiler's `solve_plan` of the
//! repaired plan from the resources left, as `rover up`'s summary does); the curve
//! rule must never lose more than a small tolerance to the density rule and must be
//! better on average.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_executive::repair::{plan, RepairRule};
use rover_model::{
    ActivityType, Grid, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource,
};

fn mission(rng: &mut ChaCha8Rng) -> Mission {
    let nres = rng.gen_range(1..=2);
    let nq = rng.gen_range(2..=4);
    let resources: Vec<Resource> = (0..nres)
        .map(|k| Resource {
            name: format!("r{k}"),
            unit: "u".into(),
            initial: 60,
            step: rng.gen_range(1..=2),
        })
        .collect();
    let types = rng.gen_range(3..=5);
    let activities = (0..types)
        .map(|a| {
            // Rewards rising with quality, of different scales per type.
            let scale = rng.gen_range(1.0..10.0);
            let mut reward: Vec<f64> = (0..nq).map(|_| rng.gen_range(0.0..1.0)).collect();
            reward.sort_by(f64::total_cmp);
            reward[0] = 0.0;
            ActivityType {
                name: format!("a{a}"),
                reward: reward.iter().map(|r| r * scale).collect(),
                levels: (0..rng.gen_range(1..=3))
                    .map(|l| Level {
                        name: format!("l{l}"),
                        modules: (0..rng.gen_range(1..=3))
                            .map(|j| module(rng, j, nq, nres))
                            .collect(),
                    })
                    .collect(),
            }
        })
        .collect();
    Mission {
        name: "generated-repair".into(),
        quality_levels: nq,
        resources,
        activities,
        plan: Vec::new(),
    }
}

fn module(rng: &mut ChaCha8Rng, j: usize, nq: usize, nres: usize) -> Module {
    let rows = rng.gen_range(1..=3);
    let weights: Vec<f64> = (0..rows).map(|_| rng.gen_range(0.1..1.0)).collect();
    let total: f64 = weights.iter().sum();
    let base: Vec<u64> = (0..nres).map(|_| rng.gen_range(1..=14)).collect();
    Module {
        name: format!("m{j}"),
        outcomes: weights
            .iter()
            .map(|w| Outcome {
                from: QualityRange { lo: 0, hi: nq - 1 },
                q: rng.gen_range(0..nq),
                p: w / total,
                use_: base.iter().map(|&b| b + rng.gen_range(0..=b)).collect(),
            })
            .collect(),
    }
}

/// Exact value of `rest` from `left` (the summary's `value_repaired`), written
/// independently of the repair's own exact valuation.
fn value(m: &Mission, rest: &[PlanEntry], left: &[u64]) -> f64 {
    if rest.is_empty() {
        return 0.0;
    }
    let mut sub = m.clone();
    sub.plan = rest.to_vec();
    for (r, &l) in sub.resources.iter_mut().zip(left) {
        r.initial = l;
    }
    let grid = Grid::new(&sub);
    let r0 = grid.flat(&grid.point(&sub.initial()));
    rover_solver::solve::solve_plan(&sub, &grid).v_star[0][r0]
}

#[derive(Default)]
struct Tally {
    compared: usize,
    better: usize,
    worse: usize,
    same: usize,
    curves: f64,
    density: f64,
    unrepaired: f64,
    worst: f64,
}

impl Tally {
    fn add(&mut self, vc: f64, vd: f64, vu: f64) {
        self.compared += 1;
        self.curves += vc;
        self.density += vd;
        self.unrepaired += vu;
        let tol = 1e-9 * vd.abs().max(1.0);
        if vc > vd + tol {
            self.better += 1;
        } else if vc < vd - tol {
            self.worse += 1;
            self.worst = self.worst.max((vd - vc) / vd.abs().max(1e-9));
        } else {
            self.same += 1;
        }
    }

    fn print(&self, what: &str) {
        let n = self.compared.max(1) as f64;
        eprintln!(
            "repair {what}: {} over-budget plans: value curves better {}, worse {}, equal {}; \
             mean exact value curves {:.4}, density {:.4}, unrepaired {:.4}; \
             worst loss of the curves to density {:.2} %",
            self.compared,
            self.better,
            self.worse,
            self.same,
            self.curves / n,
            self.density / n,
            self.unrepaired / n,
            100.0 * self.worst
        );
    }
}

/// Over-budget cases of `entries` remaining activities, each `(curves, density,
/// unrepaired)` exact values.
fn tally(seed: u64, entries: std::ops::RangeInclusive<usize>, want: usize) -> Tally {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t = Tally::default();
    let mut cases = 0;
    while t.compared < want {
        cases += 1;
        assert!(cases < 50 * want, "too few over-budget cases generated");
        let m = mission(&mut rng);
        let grid = Grid::new(&m);
        let types = m.activities.len();
        let rest: Vec<PlanEntry> = (0..rng.gen_range(entries.clone()))
            .map(|_| PlanEntry {
                activity: rng.gen_range(0..types),
                weight: [0.5, 1.0, 2.0][rng.gen_range(0..3)],
            })
            .collect();
        let left: Vec<u64> = (0..m.resources.len())
            .map(|_| rng.gen_range(8..=40))
            .collect();
        let budget: Vec<u64> = grid.point(&left).iter().map(|&p| p as u64).collect();
        let by = |rule| plan(&m, &grid, &rest, 0, &left, &budget, rule).map(|r| r.rest);
        let (c, d) = (by(RepairRule::Curves), by(RepairRule::Density));
        if c.is_none() && d.is_none() {
            continue;
        }
        t.add(
            value(&m, c.as_deref().unwrap_or(&rest), &left),
            value(&m, d.as_deref().unwrap_or(&rest), &left),
            value(&m, &rest, &left),
        );
    }
    t
}

/// Short rests (at most 5 kept entries): orders valued exactly, so never worse.
#[test]
fn value_curves_repair_never_loses_on_short_plans() {
    let t = tally(8, 3..=5, 150);
    t.print("short (3-5 entries, exact order)");
    assert_eq!(t.worse, 0, "worst relative loss {}", t.worst);
    assert!(t.curves > t.density, "not better on average");
    assert!(t.better > 0);
}

/// Longer rests: the best of the uplinked, density and greedy-curve orders by exact
/// value: never worse than the density rule (up to rounding), better on average.
#[test]
fn value_curves_repair_never_loses_on_long_plans() {
    let t = tally(9, 7..=8, 60);
    t.print("long (7-8 entries, best of three orders)");
    assert_eq!(t.worse, 0, "worst relative loss {}", t.worst);
    assert!(t.curves >= t.density, "below density on average");
}
