//! Shared by the solver tests: a generator of random valid missions and an independent
//! brute-force recursion written as plainly as possible. Nothing here uses the
//! solver's code; only the `Mission` type is shared.
#![allow(dead_code)]

use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_model::{
    ActivityType, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource,
};

/// A random small valid mission: 1-3 resources with steps above 1, quality-dependent
/// rows, 1-4 plan entries.
pub fn random_mission(seed: u64) -> Mission {
    random_mission_shaped(seed, false)
}

/// With `long`, the innermost resource has 100-1200 grid points, so the solver's wide
/// vector blocks (32 or 64 states), their partial-block paths and the module-by-module
/// sweep of lines of 512 points and more are exercised.
pub fn random_mission_shaped(seed: u64, long: bool) -> Mission {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nres = if long {
        rng.gen_range(1..=2)
    } else {
        rng.gen_range(1..=3)
    };
    let max_initial = [14u64, 9, 5][nres - 1];
    let mut resources: Vec<Resource> = (0..nres)
        .map(|k| Resource {
            name: format!("res{k}"),
            unit: "u".into(),
            initial: rng.gen_range(0..=max_initial),
            step: rng.gen_range(1..=3),
        })
        .collect();
    let scale = if long {
        let last = resources.last_mut().expect("a resource");
        last.step = rng.gen_range(1..=2);
        last.initial = last.step * rng.gen_range(100..=1200);
        30
    } else {
        1
    };
    let nq = rng.gen_range(2..=4);
    let ntypes = rng.gen_range(1..=3);
    let activities: Vec<ActivityType> = (0..ntypes)
        .map(|a| ActivityType {
            name: format!("act{a}"),
            reward: (0..nq).map(|_| rng.gen_range(0.0..10.0)).collect(),
            levels: (0..rng.gen_range(1..=3))
                .map(|l| Level {
                    name: format!("level{l}"),
                    modules: (0..rng.gen_range(0..=3))
                        .map(|j| random_module(&mut rng, j, nq, nres, scale))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    let plan = (0..rng.gen_range(1..=4))
        .map(|_| PlanEntry {
            activity: rng.gen_range(0..ntypes),
            weight: [1.0, 0.5, 2.0][rng.gen_range(0..3)],
        })
        .collect();
    Mission {
        name: format!("random-{seed}"),
        quality_levels: nq,
        resources,
        activities,
        plan,
    }
}

fn random_module(rng: &mut ChaCha8Rng, j: usize, nq: usize, nres: usize, scale: u64) -> Module {
    // Split the input qualities into ranges; each range gets its own rows (quality
    // dependence). Sometimes one row set without `from` covers every input.
    let mut ranges = Vec::new();
    if rng.gen_bool(0.3) {
        ranges.push(QualityRange { lo: 0, hi: nq - 1 });
    } else {
        let mut lo = 0;
        while lo < nq {
            let hi = rng.gen_range(lo..nq);
            ranges.push(QualityRange { lo, hi });
            lo = hi + 1;
        }
    }
    let mut outcomes = Vec::new();
    for from in ranges {
        let rows = rng.gen_range(1..=3);
        let weights: Vec<f64> = (0..rows).map(|_| rng.gen_range(0.1..1.0)).collect();
        let total: f64 = weights.iter().sum();
        for w in weights {
            outcomes.push(Outcome {
                from,
                q: rng.gen_range(0..nq),
                p: w / total,
                use_: (0..nres)
                    .map(|k| {
                        rng.gen_range(0..=6) * if k == nres - 1 { scale } else { 1 }
                            + rng.gen_range(0..scale)
                    })
                    .collect(),
            });
        }
        // occasionally a zero-probability row: it still counts for admission
        if rng.gen_bool(0.1) {
            outcomes.push(Outcome {
                from,
                q: rng.gen_range(0..nq),
                p: 0.0,
                use_: (0..nres).map(|_| rng.gen_range(0..=8)).collect(),
            });
        }
    }
    Module {
        name: format!("m{j}"),
        outcomes,
    }
}

/// The brute force's own view of the grid.
pub struct Plain<'a> {
    pub m: &'a Mission,
    pub dims: Vec<usize>,
}

impl<'a> Plain<'a> {
    pub fn new(m: &'a Mission) -> Plain<'a> {
        let dims = m
            .resources
            .iter()
            .map(|r| (r.initial / r.step) as usize + 1)
            .collect();
        Plain { m, dims }
    }

    pub fn states(&self) -> usize {
        self.dims.iter().product()
    }

    /// Row-major, last resource innermost.
    pub fn flat(&self, r: &[usize]) -> usize {
        let mut f = 0;
        for (x, d) in r.iter().zip(&self.dims) {
            f = f * d + x;
        }
        f
    }

    pub fn all_points(&self) -> Vec<Vec<usize>> {
        let mut pts = vec![vec![]];
        for &d in &self.dims {
            let mut next = Vec::new();
            for p in &pts {
                for x in 0..d {
                    let mut q = p.clone();
                    q.push(x);
                    next.push(q);
                }
            }
            pts = next;
        }
        pts
    }

    pub fn initial(&self) -> Vec<usize> {
        self.dims.iter().map(|d| d - 1).collect()
    }

    /// Rows of module `j` (1-based; 0 = skip) of level `l` of activity type `a` from `q`,
    /// as (q_out, p, grid cost).
    pub fn rows(&self, a: usize, l: usize, j: usize, q: usize) -> Vec<(usize, f64, Vec<usize>)> {
        if j == 0 {
            return vec![(0, 1.0, vec![0; self.dims.len()])];
        }
        let module = &self.m.activities[a].levels[l].modules[j - 1];
        let mut out = Vec::new();
        for row in &module.outcomes {
            if row.from.lo <= q && q <= row.from.hi {
                let cost = row
                    .use_
                    .iter()
                    .zip(&self.m.resources)
                    .map(|(u, res)| u.div_ceil(res.step) as usize)
                    .collect();
                out.push((row.q, row.p, cost));
            }
        }
        out
    }

    pub fn admissible(&self, a: usize, l: usize, j: usize, q: usize, r: &[usize]) -> bool {
        self.rows(a, l, j, q)
            .iter()
            .all(|(_, _, c)| c.iter().zip(r).all(|(c, x)| c <= x))
    }
}

/// Optimal values by plain memoised recursion.
pub struct Brute<'a> {
    pub g: Plain<'a>,
    memo: HashMap<(usize, usize, usize, Vec<usize>), f64>,
}

impl<'a> Brute<'a> {
    pub fn new(m: &'a Mission) -> Brute<'a> {
        Brute {
            g: Plain::new(m),
            memo: HashMap::new(),
        }
    }

    /// V*(i, r): the best expected reward of plan entries i.. from resources r.
    pub fn plan_value(&mut self, i: usize, r: &[usize]) -> f64 {
        if i == self.g.m.plan.len() {
            return 0.0;
        }
        self.value(i, 0, 0, r)
    }

    /// Value of state [l, q, r] of plan entry i (levels done: l).
    pub fn value(&mut self, i: usize, l: usize, q: usize, r: &[usize]) -> f64 {
        let key = (i, l, q, r.to_vec());
        if let Some(v) = self.memo.get(&key) {
            return *v;
        }
        let entry = self.g.m.plan[i].clone();
        let act = &self.g.m.activities[entry.activity];
        let v = if l == act.levels.len() {
            entry.weight * act.reward[q] + self.plan_value(i + 1, r)
        } else {
            let mut best = f64::NEG_INFINITY;
            for j in 0..=act.levels[l].modules.len() {
                if let Some(v) = self.module_value(i, l, q, r, j) {
                    if v > best {
                        best = v;
                    }
                }
            }
            best
        };
        self.memo.insert(key, v);
        v
    }

    /// Expected value of running module j in [l, q, r] then acting optimally; None if
    /// the module is not admissible.
    pub fn module_value(
        &mut self,
        i: usize,
        l: usize,
        q: usize,
        r: &[usize],
        j: usize,
    ) -> Option<f64> {
        let a = self.g.m.plan[i].activity;
        if !self.g.admissible(a, l, j, q, r) {
            return None;
        }
        let mut sum = 0.0;
        for (q2, p, cost) in self.g.rows(a, l, j, q) {
            let r2: Vec<usize> = r.iter().zip(&cost).map(|(x, c)| x - c).collect();
            sum += p * self.value(i, l + 1, q2, &r2);
        }
        Some(sum)
    }
}

/// The brute force's evaluation of a controller given as plain lookups.
pub struct BruteEval<'a, F, K>
where
    F: Fn(usize, usize, usize, usize, usize) -> u8,
    K: Fn(usize, usize) -> usize,
{
    pub g: Plain<'a>,
    /// decide(i, key, l, q, flat r)
    pub decide: F,
    /// key(i, flat r_start)
    pub key: K,
    memo: HashMap<(usize, usize, usize, usize, Vec<usize>), f64>,
}

impl<'a, F, K> BruteEval<'a, F, K>
where
    F: Fn(usize, usize, usize, usize, usize) -> u8,
    K: Fn(usize, usize) -> usize,
{
    pub fn new(m: &'a Mission, decide: F, key: K) -> Self {
        BruteEval {
            g: Plain::new(m),
            decide,
            key,
            memo: HashMap::new(),
        }
    }

    pub fn plan_value(&mut self, i: usize, r: &[usize]) -> f64 {
        if i == self.g.m.plan.len() {
            return 0.0;
        }
        let k = (self.key)(i, self.g.flat(r));
        self.value(i, k, 0, 0, r)
    }

    fn value(&mut self, i: usize, k: usize, l: usize, q: usize, r: &[usize]) -> f64 {
        let memo_key = (i, k, l, q, r.to_vec());
        if let Some(v) = self.memo.get(&memo_key) {
            return *v;
        }
        let entry = self.g.m.plan[i].clone();
        let act = &self.g.m.activities[entry.activity];
        let v = if l == act.levels.len() {
            entry.weight * act.reward[q] + self.plan_value(i + 1, r)
        } else {
            let mut j = (self.decide)(i, k, l, q, self.g.flat(r)) as usize;
            // the documented guard: an out-of-range or inadmissible decision runs skip
            if j > act.levels[l].modules.len() || !self.g.admissible(entry.activity, l, j, q, r) {
                j = 0;
            }
            let mut sum = 0.0;
            for (q2, p, cost) in self.g.rows(entry.activity, l, j, q) {
                let r2: Vec<usize> = r.iter().zip(&cost).map(|(x, c)| x - c).collect();
                sum += p * self.value(i, k, l + 1, q2, &r2);
            }
            sum
        };
        self.memo.insert(memo_key, v);
        v
    }
}

/// |a - b| within `rel` relative (absolute near 0).
/// `v0[r]` (a solver's `V*(0, ·)`) is the brute force's `V*(0, r)` to 1e-9 at every
/// grid point `r` that `at` keeps.
pub fn assert_v0_is_brute_force(seed: u64, m: &Mission, v0: &[f64], at: impl Fn(&[usize]) -> bool) {
    let mut bf = Brute::new(m);
    for r in bf.g.all_points().into_iter().filter(|r| at(r)) {
        let want = bf.plan_value(0, &r);
        let got = v0[bf.g.flat(&r)];
        assert!(
            close(got, want, 1e-9),
            "seed {seed}: V*(0, {r:?}) = {got}, brute force {want}"
        );
    }
}

pub fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1.0)
}
