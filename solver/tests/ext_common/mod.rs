//! Shared by the `ext_*` tests: random small missions with random extensions, and an
//! independent brute-force recursion over the extended model written as plainly as
//! possible from the semantics in `rover_model::mission::extensions` (nothing here uses
//! `rover_solver::extended`).
#![allow(dead_code)]

use std::collections::HashMap;

pub mod structured;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rover_model::mission::{Extensions, LevelExt};
use rover_model::{
    ActivityType, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource,
};

pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1.0)
}

/// Which extensions a random pair may use.
#[derive(Clone, Copy, Debug)]
pub struct Features {
    pub renew: bool,
    pub abort: bool,
    pub retries: bool,
}

pub const ALL: Features = Features {
    renew: true,
    abort: true,
    retries: true,
};

/// A random small valid mission (1-2 resources, steps 1-3, quality-dependent rows);
/// with `big_uses`, uses are sometimes above the allocation (so that abort matters;
/// without abort such modules are rarely admissible, which hides the other extensions).
pub fn random_mission(rng: &mut ChaCha8Rng, big_uses: bool) -> Mission {
    let nres = rng.gen_range(1..=2);
    let resources: Vec<Resource> = (0..nres)
        .map(|k| Resource {
            name: format!("res{k}"),
            unit: "u".into(),
            initial: rng.gen_range(0..=[12u64, 7][nres - 1]),
            step: if rng.gen_bool(0.7) {
                1
            } else {
                rng.gen_range(2..=3)
            },
        })
        .collect();
    let nq = rng.gen_range(2..=3);
    let ntypes = rng.gen_range(1..=2);
    let activities = (0..ntypes)
        .map(|a| ActivityType {
            name: format!("act{a}"),
            reward: random_reward(rng, nq),
            levels: (0..rng.gen_range(1..=2))
                .map(|l| Level {
                    name: format!("level{l}"),
                    modules: (0..rng.gen_range(0..=2))
                        .map(|j| random_module(rng, j, nq, nres, big_uses))
                        .collect(),
                })
                .collect(),
        })
        .collect();
    let plan = (0..rng.gen_range(1..=3))
        .map(|_| PlanEntry {
            activity: rng.gen_range(0..ntypes),
            weight: [1.0, 0.5, 2.0][rng.gen_range(0..3)],
        })
        .collect();
    Mission {
        name: "random".into(),
        quality_levels: nq,
        resources,
        activities,
        plan,
        extensions: None,
    }
}

/// Rewards mostly increasing in quality (as in real missions, so modules are worth
/// running), sometimes arbitrary.
pub fn random_reward(rng: &mut ChaCha8Rng, nq: usize) -> Vec<f64> {
    let mut u: Vec<f64> = (0..nq).map(|_| rng.gen_range(0.0..10.0)).collect();
    if rng.gen_bool(0.9) {
        u.sort_by(f64::total_cmp);
        u[0] = 0.0;
    }
    u
}

pub fn random_module(
    rng: &mut ChaCha8Rng,
    j: usize,
    nq: usize,
    nres: usize,
    big_uses: bool,
) -> Module {
    // Split the input qualities into 1-2 ranges, each with its own rows.
    let cut = if nq > 1 && rng.gen_bool(0.5) {
        rng.gen_range(1..nq)
    } else {
        nq
    };
    let ranges: Vec<QualityRange> = if cut == nq {
        vec![QualityRange { lo: 0, hi: nq - 1 }]
    } else {
        vec![
            QualityRange { lo: 0, hi: cut - 1 },
            QualityRange {
                lo: cut,
                hi: nq - 1,
            },
        ]
    };
    let mut outcomes = Vec::new();
    for from in ranges {
        let rows = rng.gen_range(1..=3);
        let mut ps: Vec<f64> = (0..rows).map(|_| rng.gen_range(0.0..1.0f64)).collect();
        if rows > 1 && rng.gen_bool(0.2) {
            ps[0] = 0.0;
        }
        let sum: f64 = ps.iter().sum();
        let ps: Vec<f64> = if sum > 0.0 {
            ps.iter().map(|p| p / sum).collect()
        } else {
            vec![1.0 / rows as f64; rows]
        };
        for p in ps {
            outcomes.push(Outcome {
                from,
                q: rng.gen_range(0..nq),
                p,
                // Mostly small uses; sometimes one above most allocations (abort).
                use_: (0..nres)
                    .map(|_| {
                        if big_uses && rng.gen_bool(0.15) {
                            rng.gen_range(5..=12)
                        } else {
                            rng.gen_range(0..=4)
                        }
                    })
                    .collect(),
            });
        }
    }
    Module {
        name: format!("m{j}"),
        outcomes,
    }
}

/// Random extensions for `m` using only the allowed features.
pub fn random_ext(rng: &mut ChaCha8Rng, m: &Mission, f: Features) -> Extensions {
    let mut ext = Extensions::none(m);
    if f.renew {
        for (k, r) in m.resources.iter().enumerate() {
            if rng.gen_bool(0.6) {
                ext.capacity[k] = r.initial + rng.gen_range(0..=6);
                ext.renewable[k] = true;
            }
        }
    }
    for (a, act) in m.activities.iter().enumerate() {
        for (l, level) in act.levels.iter().enumerate() {
            let le: &mut LevelExt = &mut ext.activities[a][l];
            le.abort = f.abort && rng.gen_bool(0.5);
            le.retries = if f.retries && rng.gen_bool(0.5) {
                rng.gen_range(1..=2)
            } else {
                0
            };
            for (j, module) in level.modules.iter().enumerate() {
                for row in 0..module.outcomes.len() {
                    for k in 0..m.resources.len() {
                        if ext.renewable[k] && rng.gen_bool(0.4) {
                            le.renew[j][row][k] = rng.gen_range(0..=8);
                        }
                    }
                }
            }
        }
    }
    assert!(ext.fits(m));
    ext
}

/// Memoised recursion over `(position, level, attempt, quality, grid point)`.
/// With `decide = None` it maximises; otherwise it follows the controller (an
/// inadmissible decision runs skip).
pub struct Brute<'a> {
    pub m: &'a Mission,
    pub ext: &'a Extensions,
    pub dims: Vec<usize>,
    decide: Option<&'a dyn Fn(usize, usize, usize, usize, usize) -> u8>,
    memo: HashMap<(usize, usize, usize, usize, Vec<usize>), f64>,
}

impl<'a> Brute<'a> {
    pub fn new(m: &'a Mission, ext: &'a Extensions) -> Brute<'a> {
        let dims = m
            .resources
            .iter()
            .zip(&ext.capacity)
            .map(|(r, c)| (c / r.step) as usize + 1)
            .collect();
        Brute {
            m,
            ext,
            dims,
            decide: None,
            memo: HashMap::new(),
        }
    }

    pub fn following(
        m: &'a Mission,
        ext: &'a Extensions,
        decide: &'a dyn Fn(usize, usize, usize, usize, usize) -> u8,
    ) -> Brute<'a> {
        let mut b = Brute::new(m, ext);
        b.decide = Some(decide);
        b
    }

    /// Row-major flat index, last resource innermost.
    pub fn flat(&self, r: &[usize]) -> usize {
        r.iter().zip(&self.dims).fold(0, |acc, (x, d)| acc * d + x)
    }

    pub fn all_points(&self) -> Vec<Vec<usize>> {
        let mut out = vec![vec![]];
        for &d in &self.dims {
            out = out
                .into_iter()
                .flat_map(|p| {
                    (0..d).map(move |x| {
                        let mut q = p.clone();
                        q.push(x);
                        q
                    })
                })
                .collect();
        }
        out
    }

    pub fn start(&self) -> Vec<usize> {
        self.m
            .resources
            .iter()
            .map(|r| (r.initial / r.step) as usize)
            .collect()
    }

    pub fn plan_value(&mut self, i: usize, r: &[usize]) -> f64 {
        if i == self.m.plan.len() {
            return 0.0;
        }
        self.value(i, 0, 0, 0, r.to_vec())
    }

    fn value(&mut self, i: usize, l: usize, a: usize, q: usize, r: Vec<usize>) -> f64 {
        let key = (i, l, a, q, r.clone());
        if let Some(&v) = self.memo.get(&key) {
            return v;
        }
        let entry = &self.m.plan[i];
        let act = &self.m.activities[entry.activity];
        let v = if l == act.levels.len() {
            entry.weight * act.reward[q] + self.plan_value(i + 1, &r)
        } else {
            let level = &act.levels[l];
            let lx = &self.ext.activities[entry.activity][l];
            let admissible = |j: usize| -> bool {
                j == 0
                    || lx.abort
                    || level.modules[j - 1]
                        .outcomes
                        .iter()
                        .filter(|o| o.from.contains(q))
                        .all(|o| {
                            o.use_
                                .iter()
                                .zip(&self.m.resources)
                                .zip(&r)
                                .all(|((u, res), x)| (u.div_ceil(res.step) as usize) <= *x)
                        })
            };
            let choices: Vec<usize> = match self.decide {
                None => (0..=level.modules.len())
                    .filter(|&j| admissible(j))
                    .collect(),
                Some(d) => {
                    let j = d(i, l, a, q, self.flat(&r)) as usize;
                    vec![if j <= level.modules.len() && admissible(j) {
                        j
                    } else {
                        0
                    }]
                }
            };
            let mut best = f64::NEG_INFINITY;
            for j in choices {
                let v = self.module(i, l, a, q, &r, j);
                if v > best {
                    best = v;
                }
            }
            best
        };
        self.memo.insert(key, v);
        v
    }

    fn module(&mut self, i: usize, l: usize, a: usize, q: usize, r: &[usize], j: usize) -> f64 {
        let entry = &self.m.plan[i];
        let at = entry.activity;
        let lx = self.ext.activities[at][l].clone();
        if j == 0 {
            return self.value(i, l + 1, 0, 0, r.to_vec());
        }
        let rows: Vec<(usize, Outcome)> = self.m.activities[at].levels[l].modules[j - 1]
            .outcomes
            .iter()
            .cloned()
            .enumerate()
            .filter(|(_, o)| o.from.contains(q) && o.p > 0.0)
            .collect();
        let mut total = 0.0;
        for (k, o) in rows {
            let mut fits = true;
            let mut after = Vec::new();
            for (x, res) in self.m.resources.iter().enumerate() {
                let cost = o.use_[x].div_ceil(res.step) as usize;
                if cost > r[x] {
                    fits = false;
                }
                after.push((cost, (lx.renew[j - 1][k][x] / res.step) as usize));
            }
            let dest: Vec<usize> = after
                .iter()
                .enumerate()
                .map(|(x, &(cost, renew))| {
                    if fits {
                        (r[x] - cost + renew).min(self.dims[x] - 1)
                    } else {
                        r[x] - cost.min(r[x])
                    }
                })
                .collect();
            let q_out = if fits { o.q } else { 0 };
            let v = if q_out == 0 && a < lx.retries as usize {
                self.value(i, l, a + 1, q, dest)
            } else {
                self.value(i, l + 1, 0, q_out, dest)
            };
            total += o.p * v;
        }
        total
    }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
