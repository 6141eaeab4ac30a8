//! A validation family of missions for the region controllers, drawn independently of
//! the held-out generator ([`super::heldout`]) and of the training plans: its own
//! random streams, its own shapes of activity types, and a far wider range of them —
//! 2 to 8 quality levels, 1 to 6 activity types, 1 to 3 resources with steps of 1 to 10
//! base units (consumptions that are not multiples of the step), plans of 4 to 60
//! entries from slack to very tight, modules whose quality and consumption are
//! independent (factored tables) or not, and rows that depend on the input quality.
//!
//! The family is laid out in cells (resources x tightness x plan length band) so a
//! report can give the worst case of each kind of mission, not only an average. Region
//! settings are chosen on this family, never on the shipped missions.
//!
//! The generator knows nothing about the region compiler: it only keeps grids small
//! enough for exact evaluation (the measure) to take about a second per mission.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha12Rng;
use rover_model::{
    ActivityType, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource, Use,
};

/// How much of the plan's demand the allocation covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Tightness {
    /// 60-100 % of the demand of the most expensive module paths.
    Slack,
    /// 30-60 %.
    Tight,
    /// 10-30 %.
    VeryTight,
}

impl Tightness {
    pub const ALL: [Tightness; 3] = [Tightness::Slack, Tightness::Tight, Tightness::VeryTight];

    pub fn name(self) -> &'static str {
        match self {
            Tightness::Slack => "slack",
            Tightness::Tight => "tight",
            Tightness::VeryTight => "very-tight",
        }
    }

    fn range(self) -> (f64, f64) {
        match self {
            Tightness::Slack => (0.6, 1.0),
            Tightness::Tight => (0.3, 0.6),
            Tightness::VeryTight => (0.1, 0.3),
        }
    }
}

/// Plan length bands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Length {
    /// 4-12 entries.
    Short,
    /// 13-30.
    Medium,
    /// 31-60.
    Long,
}

impl Length {
    pub const ALL: [Length; 3] = [Length::Short, Length::Medium, Length::Long];

    pub fn name(self) -> &'static str {
        match self {
            Length::Short => "4-12",
            Length::Medium => "13-30",
            Length::Long => "31-60",
        }
    }

    pub fn range(self) -> (usize, usize) {
        match self {
            Length::Short => (4, 12),
            Length::Medium => (13, 30),
            Length::Long => (31, 60),
        }
    }
}

/// One cell of the family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Cell {
    pub resources: usize,
    pub tightness: Tightness,
    pub length: Length,
}

impl Cell {
    /// Every cell: 1-3 resources x 3 tightness bands x 3 length bands.
    pub fn all() -> Vec<Cell> {
        let mut out = Vec::new();
        for resources in 1..=3 {
            for tightness in Tightness::ALL {
                for length in Length::ALL {
                    out.push(Cell {
                        resources,
                        tightness,
                        length,
                    });
                }
            }
        }
        out
    }

    pub fn name(&self) -> String {
        format!(
            "k{} {} len {}",
            self.resources,
            self.tightness.name(),
            self.length.name()
        )
    }
}

/// Most grid points per resource, by number of resources: exact evaluation of a
/// 60-entry plan stays around a second, and the library's training (which scales its
/// sample count with the grid) a few seconds.
pub fn cells_cap(k: usize) -> usize {
    match k {
        1 => 160,
        2 => 36,
        _ => 12,
    }
}

/// A module before discretisation: consumptions as real multiples of a resource scale.
struct RawModule {
    /// Per input-quality range: `(range, [(q_out, p, raw use per resource)])`.
    rows: Vec<(QualityRange, Vec<(usize, f64, Vec<f64>)>)>,
}

fn split_ranges(rng: &mut ChaCha12Rng, q: usize) -> Vec<QualityRange> {
    let parts = rng.gen_range(1..=q.min(3));
    let mut cuts: Vec<usize> = Vec::new();
    while cuts.len() + 1 < parts {
        let c = rng.gen_range(1..q);
        if !cuts.contains(&c) {
            cuts.push(c);
        }
    }
    cuts.sort_unstable();
    let mut out = Vec::new();
    let mut lo = 0;
    for c in cuts.into_iter().chain([q]) {
        out.push(QualityRange { lo, hi: c - 1 });
        lo = c;
    }
    out
}

/// Output qualities around `centre` (1..q-1), `n` distinct ones.
fn qualities_near(rng: &mut ChaCha12Rng, q: usize, centre: f64, n: usize) -> Vec<usize> {
    let mut out: Vec<usize> = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 50 {
        tries += 1;
        let x = centre + rng.gen_range(-1.5f64..1.5);
        let v = x.round().clamp(0.0, (q - 1) as f64) as usize;
        if !out.contains(&v) {
            out.push(v);
        }
    }
    if out.is_empty() {
        out.push(centre.round().clamp(0.0, (q - 1) as f64) as usize);
    }
    out
}

fn probabilities(rng: &mut ChaCha12Rng, n: usize) -> Vec<f64> {
    let g: Vec<f64> = (0..n).map(|_| rng.gen_range(0.2f64..1.0)).collect();
    let s: f64 = g.iter().sum();
    g.iter().map(|x| x / s).collect()
}

fn raw_module(
    rng: &mut ChaCha12Rng,
    q: usize,
    k: usize,
    tier: f64,
    first_level: bool,
    uses: &[bool],
) -> RawModule {
    // Rows that depend on the input quality: after the first level, about half of the
    // modules do better on a better input.
    let dependent = !first_level && q > 2 && rng.gen_bool(0.5);
    let ranges = if dependent {
        split_ranges(rng, q)
    } else {
        vec![QualityRange { lo: 0, hi: q - 1 }]
    };
    let factored = rng.gen_bool(0.5);
    // Cost scale of this module per resource (raw units): dearer modules do better.
    let base: Vec<f64> = (0..k)
        .map(|r| {
            if uses[r] {
                (0.3 + 1.7 * tier) * rng.gen_range(0.5f64..1.5)
            } else {
                0.0
            }
        })
        .collect();
    let cost = |rng: &mut ChaCha12Rng| -> Vec<f64> {
        base.iter()
            .map(|&b| {
                if b > 0.0 {
                    b * rng.gen_range(0.4f64..1.8)
                } else {
                    0.0
                }
            })
            .collect()
    };
    let top = (q - 1) as f64;
    let rows = ranges
        .iter()
        .map(|range| {
            let input = if dependent {
                (range.lo + range.hi) as f64 / 2.0 / top
            } else {
                0.5
            };
            let centre =
                top * (0.25 + 0.75 * tier) * if dependent { 0.6 + 0.6 * input } else { 1.0 };
            let outcomes = if factored {
                let nq = rng.gen_range(1..=3usize.min(q));
                let nd = rng.gen_range(1..=3);
                let qs = qualities_near(rng, q, centre, nq);
                let pq = probabilities(rng, qs.len());
                let ds: Vec<Vec<f64>> = (0..nd).map(|_| cost(rng)).collect();
                let pd = probabilities(rng, nd);
                let mut o = Vec::new();
                for (qi, &qo) in qs.iter().enumerate() {
                    for (di, d) in ds.iter().enumerate() {
                        o.push((qo, pq[qi] * pd[di], d.clone()));
                    }
                }
                o
            } else {
                let n = rng.gen_range(1..=4);
                let ps = probabilities(rng, n);
                (0..n)
                    .map(|i| {
                        let qo = qualities_near(rng, q, centre, 1)[0];
                        (qo, ps[i], cost(rng))
                    })
                    .collect()
            };
            (*range, outcomes)
        })
        .collect();
    RawModule { rows }
}

struct RawType {
    reward: Vec<f64>,
    levels: Vec<Vec<RawModule>>,
}

fn raw_type(rng: &mut ChaCha12Rng, q: usize, k: usize) -> RawType {
    let scale = rng.gen_range(1.0f64..10.0);
    let gamma = rng.gen_range(0.5f64..2.5);
    let reward = (0..q)
        .map(|i| scale * (i as f64 / (q - 1) as f64).powf(gamma))
        .collect();
    // Which resources this type uses at all (at least one).
    let mut uses: Vec<bool> = (0..k).map(|_| rng.gen_bool(0.8)).collect();
    if !uses.iter().any(|&u| u) {
        let r = rng.gen_range(0..k);
        uses[r] = true;
    }
    let levels = (0..rng.gen_range(1..=4))
        .map(|l| {
            let n = rng.gen_range(1..=3);
            (0..n)
                .map(|_| {
                    let tier = rng.gen_range(0.0f64..1.0);
                    raw_module(rng, q, k, tier, l == 0, &uses)
                })
                .collect()
        })
        .collect();
    RawType { reward, levels }
}

/// Raw worst-case demand per resource of one run of `t` along its dearest path.
fn raw_heavy(t: &RawType, r: usize) -> f64 {
    t.levels
        .iter()
        .map(|l| {
            l.iter()
                .flat_map(|m| m.rows.iter().flat_map(|(_, o)| o.iter().map(|x| x.2[r])))
                .fold(0.0, f64::max)
        })
        .sum()
}

/// The family's mission `seed` in `cell` (deterministic).
pub fn family_mission(seed: u64, cell: Cell) -> Mission {
    let cell_key = (cell.resources as u64) << 8 | (cell.tightness as u64) << 4 | cell.length as u64;
    let mut rng = ChaCha12Rng::seed_from_u64(seed.wrapping_mul(0xa076_1d64_78bd_642f) ^ cell_key);
    let k = cell.resources;
    let q = rng.gen_range(2..=8);
    let types = rng.gen_range(1..=6);
    let raw: Vec<RawType> = (0..types).map(|_| raw_type(&mut rng, q, k)).collect();
    let (lo, hi) = cell.length.range();
    let len = rng.gen_range(lo..=hi);
    // Type mix: uniform or lopsided (one type takes most of the plan).
    let lopsided = types > 1 && rng.gen_bool(0.5);
    let major = rng.gen_range(0..types);
    let weight_set: Vec<f64> = {
        let n = rng.gen_range(1..=4);
        (0..n)
            .map(|_| [0.5, 1.0, 1.0, 1.5, 2.0, 3.0][rng.gen_range(0..6)])
            .collect()
    };
    let plan: Vec<PlanEntry> = (0..len)
        .map(|_| PlanEntry {
            activity: if lopsided && rng.gen_bool(0.6) {
                major
            } else {
                rng.gen_range(0..types)
            },
            weight: weight_set[rng.gen_range(0..weight_set.len())],
        })
        .collect();
    let (tlo, thi) = cell.tightness.range();
    let tight = rng.gen_range(tlo..thi);
    // Per resource: a step in base units and a raw-to-grid scale such that the
    // allocation is `tight` of the demand and at most `cells_cap(k)` grid points.
    let mut unit = Vec::new();
    for r in 0..k {
        let demand: f64 = plan.iter().map(|e| raw_heavy(&raw[e.activity], r)).sum();
        let target = rng.gen_range(0.5f64..1.0) * cells_cap(k) as f64;
        // Grid units per raw unit: at least fine enough that a typical module costs a
        // few units, at most so coarse that the allocation fits the grid cap.
        let per_raw = (target / (tight * demand).max(1e-9)).min(6.0);
        unit.push(per_raw);
    }
    let steps: Vec<u64> = (0..k).map(|_| rng.gen_range(1..=10)).collect();
    let to_use = |raw: &[f64], rng: &mut ChaCha12Rng| -> Use {
        raw.iter()
            .enumerate()
            .map(|(r, &x)| {
                if x <= 0.0 {
                    return 0;
                }
                let units = (x * unit[r]).round().max(1.0) as u64;
                // A consumption in base units that rounds up to `units` grid steps.
                let s = steps[r];
                units * s - rng.gen_range(0..s)
            })
            .collect()
    };
    let mut activities = Vec::new();
    for (a, t) in raw.iter().enumerate() {
        let levels = t
            .levels
            .iter()
            .enumerate()
            .map(|(l, mods)| Level {
                name: format!("level{l}"),
                modules: mods
                    .iter()
                    .enumerate()
                    .map(|(j, m)| Module {
                        name: format!("m{j}"),
                        outcomes: m
                            .rows
                            .iter()
                            .flat_map(|(range, os)| {
                                os.iter()
                                    .map(|(qo, p, u)| (*range, *qo, *p, u.clone()))
                                    .collect::<Vec<_>>()
                            })
                            .map(|(from, qo, p, u)| Outcome {
                                from,
                                q: qo,
                                p,
                                use_: to_use(&u, &mut rng),
                            })
                            .collect(),
                    })
                    .collect(),
            })
            .collect();
        activities.push(ActivityType {
            name: format!("type{a}"),
            reward: t.reward.clone(),
            levels,
        });
    }
    // The allocation: `tight` of the discretised demand of the dearest paths.
    let resources = (0..k)
        .map(|r| {
            let demand_units: u64 = plan
                .iter()
                .map(|e| {
                    activities[e.activity]
                        .levels
                        .iter()
                        .map(|l| {
                            l.modules
                                .iter()
                                .flat_map(|m| {
                                    m.outcomes.iter().map(|o| o.use_[r].div_ceil(steps[r]))
                                })
                                .max()
                                .unwrap_or(0)
                        })
                        .sum::<u64>()
                })
                .sum();
            let cells =
                ((demand_units as f64 * tight).round() as u64).clamp(2, cells_cap(k) as u64);
            let s = steps[r];
            Resource {
                name: format!("res{r}"),
                unit: "u".into(),
                // Not always a multiple of the step: the grid floors it.
                initial: cells * s + rng.gen_range(0..s),
                step: s,
            }
        })
        .collect();
    Mission {
        name: format!("family-{}-{seed}", cell.name().replace(' ', "-")),
        quality_levels: q,
        resources,
        activities,
        plan,
    }
}

/// What one family mission measured: the exact value of each controller as a fraction
/// of the optimum (the exact solution is used only here, to measure).
#[derive(Debug, Clone)]
pub struct Measured {
    pub cell: Cell,
    pub seed: u64,
    pub len: usize,
    pub types: usize,
    pub qualities: usize,
    pub states: usize,
    pub optimal: f64,
    /// Myopic control's fraction of the optimum (how tight the mission is in effect).
    pub myopic: f64,
    /// `(controller name, fraction of the optimum)`, in the order asked.
    pub fractions: Vec<(String, f64)>,
}

/// Exact evaluation of `regions:n:E` for each of `kinds` on family mission
/// `(seed, cell)`; with `exact_choice`, also `regions:n:E` choosing with the exact
/// value-to-go of the rest of the plan in place of the estimate (`exact:E`), which
/// separates estimate error from what the regions and the choice rule lose.
pub fn measure(
    seed: u64,
    cell: Cell,
    n: usize,
    kinds: &[crate::estimator::EstimatorKind],
    exact_choice: bool,
) -> Measured {
    use crate::controllers::Myopic;
    use crate::evaluate::evaluate_plan;
    use crate::region::store::{Training, TrainingConfig};
    use crate::solve::solve_plan;

    let m = family_mission(seed, cell);
    let grid = rover_model::Grid::new(&m);
    let plan = solve_plan(&m, &grid);
    let optimal = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
    let frac = |v: f64| if optimal > 0.0 { v / optimal } else { 1.0 };
    let myopic = frac(evaluate_plan(&m, &grid, &Myopic::new(&m, &grid)));
    let training = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
    let mut fractions = Vec::new();
    for &kind in kinds {
        let store = training.store(&m, n, kind);
        if exact_choice {
            let c =
                super::RegionController::with_continuation(store.clone(), &m, &plan.v_star[1..]);
            fractions.push((
                format!("exact:{}", kind.name()),
                frac(evaluate_plan(&m, &grid, &c)),
            ));
        }
        let c = super::RegionController::new(store, &m);
        fractions.push((
            format!("regions:{n}:{}", kind.name()),
            frac(evaluate_plan(&m, &grid, &c)),
        ));
    }
    Measured {
        cell,
        seed,
        len: m.plan.len(),
        types: m.activities.len(),
        qualities: m.quality_levels,
        states: grid.len(),
        optimal,
        myopic,
        fractions,
    }
}

/// Where the estimate loses value on family mission `(seed, cell)`: for each plan
/// position `i`, the value gained (as a fraction of the optimum) by choosing the region
/// at `i` alone with the exact value-to-go of the rest, every other position keeping
/// the estimate. Returns `(baseline fraction, [(position, activity, remaining, gain)])`.
pub fn position_gains(
    seed: u64,
    cell: Cell,
    n: usize,
    kind: crate::estimator::EstimatorKind,
) -> (f64, Vec<(usize, usize, usize, f64)>) {
    use crate::estimator::PlanSummary;
    use crate::evaluate::{evaluate_plan, GridEstimates};
    use crate::region::store::{Training, TrainingConfig};
    use crate::solve::solve_plan;

    let m = family_mission(seed, cell);
    let grid = rover_model::Grid::new(&m);
    let plan = solve_plan(&m, &grid);
    let optimal = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
    let training = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut |_| {});
    let store = training.store(&m, n, kind);
    let est = GridEstimates::new(&store.estimator, &grid);
    let estimates: Vec<Vec<f64>> = (0..m.plan.len())
        .map(|i| est.values(&PlanSummary::new(&m.plan[i + 1..])).to_vec())
        .collect();
    let base = evaluate_plan(
        &m,
        &grid,
        &super::RegionController::with_continuation(store.clone(), &m, &estimates),
    ) / optimal;
    let mut out = Vec::new();
    for i in 0..m.plan.len() {
        let mut v = estimates.clone();
        v[i] = plan.v_star[i + 1].clone();
        let c = super::RegionController::with_continuation(store.clone(), &m, &v);
        let f = evaluate_plan(&m, &grid, &c) / optimal;
        out.push((i, m.plan[i].activity, m.plan.len() - i - 1, f - base));
    }
    (base, out)
}
