//! Random missions with task graphs and partially ordered plans, and a brute-force
//! recursion over them written plainly from `rover_model::mission::extensions` (no canonical states,
//! no ideals: the full vector of level outputs and the set of done entries are the
//! memo key). Nothing here uses `rover_solver::extended`.

use std::collections::HashMap;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rover_model::mission::{Extensions, Join, PlanOrder, TaskGraph};
use rover_model::{ActivityType, Level, Mission, PlanEntry};

use super::{random_ext, random_module, random_reward, Features};

/// A random small mission where some activity types are task graphs (2-4 levels) and,
/// with `partial`, the plan (2-5 entries) is partially ordered.
pub fn random_structured(
    rng: &mut ChaCha8Rng,
    partial: bool,
    graphs: bool,
) -> (Mission, Extensions) {
    let big = rng.gen_bool(0.3);
    let mut m = super::random_mission(rng, big);
    let nq = m.quality_levels;
    let nres = m.resources.len();
    if graphs {
        for a in 0..m.activities.len() {
            if rng.gen_bool(0.7) {
                let levels = rng.gen_range(2..=4);
                m.activities[a] = ActivityType {
                    name: format!("g{a}"),
                    reward: random_reward(rng, nq),
                    levels: (0..levels)
                        .map(|l| Level {
                            name: format!("l{l}"),
                            modules: (0..rng.gen_range(0..=2))
                                .map(|j| random_module(rng, j, nq, nres, false))
                                .collect(),
                        })
                        .collect(),
                };
            }
        }
    }
    if partial {
        let n = rng.gen_range(2..=5);
        m.plan = (0..n)
            .map(|_| PlanEntry {
                activity: rng.gen_range(0..m.activities.len()),
                weight: [1.0, 0.5, 2.0][rng.gen_range(0..3)],
            })
            .collect();
    }
    // Renewals and abort only (task graphs do not take retries).
    let f = Features {
        renew: true,
        abort: true,
        retries: !graphs,
    };
    let mut ext = random_ext(rng, &m, f);
    ext.graphs = vec![None; m.activities.len()];
    if graphs {
        for (a, act) in m.activities.iter().enumerate() {
            if !act.name.starts_with('g') {
                continue;
            }
            let n = act.levels.len();
            let mut preds: Vec<Vec<usize>> = vec![Vec::new(); n];
            let mut join = vec![Join::All; n];
            for l in 1..n {
                preds[l] = (0..l).filter(|_| rng.gen_bool(0.5)).collect();
                join[l] = if rng.gen_bool(0.5) {
                    Join::Any
                } else {
                    Join::All
                };
            }
            let mut used = vec![false; n];
            for p in &preds {
                for &k in p {
                    used[k] = true;
                }
            }
            for (k, &u) in used[..n - 1].iter().enumerate() {
                if !u {
                    preds[n - 1].push(k);
                }
            }
            preds[n - 1].sort_unstable();
            ext.graphs[a] = Some(TaskGraph { preds, join });
        }
    }
    if partial {
        let n = m.plan.len();
        ext.order = Some(PlanOrder {
            ids: (0..n).map(|i| Some(format!("e{i}"))).collect(),
            after: (0..n)
                .map(|i| (0..i).filter(|_| rng.gen_bool(0.3)).collect())
                .collect(),
        });
    }
    assert!(ext.fits(&m), "generator produced an unfit extension");
    (m, ext)
}

/// The brute force: `plan(done, r)` maximises over the ready entries (in a totally
/// ordered plan: the next one); a running linear activity is `(l, a, q)`, a running
/// graph activity the set of finished levels with every level's output.
pub struct BruteS<'a> {
    pub m: &'a Mission,
    pub ext: &'a Extensions,
    pub dims: Vec<usize>,
    /// Restrict the plan to this order (a fixed linear extension) when set.
    pub fixed: Option<Vec<usize>>,
    memo_plan: HashMap<(u64, Vec<usize>), f64>,
    memo_act: HashMap<ActKey, f64>,
}

/// The arguments of [`BruteS::act`]: `(done, i, fin, outs, att, r)`.
type ActKey = (u64, usize, u32, Vec<u8>, usize, Vec<usize>);

impl<'a> BruteS<'a> {
    pub fn new(m: &'a Mission, ext: &'a Extensions) -> BruteS<'a> {
        let dims = m
            .resources
            .iter()
            .zip(&ext.capacity)
            .map(|(r, c)| (c / r.step) as usize + 1)
            .collect();
        BruteS {
            m,
            ext,
            dims,
            fixed: None,
            memo_plan: HashMap::new(),
            memo_act: HashMap::new(),
        }
    }

    pub fn start(&self) -> Vec<usize> {
        self.m
            .resources
            .iter()
            .map(|r| (r.initial / r.step) as usize)
            .collect()
    }

    fn ready(&self, done: u64) -> Vec<usize> {
        let n = self.m.plan.len();
        if let Some(f) = &self.fixed {
            return f
                .get(done.count_ones() as usize)
                .copied()
                .into_iter()
                .collect();
        }
        match &self.ext.order {
            None => (0..n).find(|&i| done & (1 << i) == 0).into_iter().collect(),
            Some(o) => (0..n)
                .filter(|&i| {
                    done & (1 << i) == 0 && o.after[i].iter().all(|&k| done & (1 << k) != 0)
                })
                .collect(),
        }
    }

    pub fn plan(&mut self, done: u64, r: &[usize]) -> f64 {
        let key = (done, r.to_vec());
        if let Some(&v) = self.memo_plan.get(&key) {
            return v;
        }
        let ready = self.ready(done);
        let v = if ready.is_empty() {
            0.0
        } else {
            let mut best = f64::NEG_INFINITY;
            for i in ready {
                let levels = self.m.activities[self.m.plan[i].activity].levels.len();
                let v = self.act(done, i, 0, vec![0; levels], 0, r.to_vec());
                best = best.max(v);
            }
            best
        };
        self.memo_plan.insert(key, v);
        v
    }

    /// Running entry `i`. Linear: `fin` = levels done (as a count in `fin`), `outs[0]`
    /// = current quality, `att` = attempt. Graph: `fin` = finished-level mask, `outs` =
    /// every level's output.
    fn act(
        &mut self,
        done: u64,
        i: usize,
        fin: u32,
        outs: Vec<u8>,
        att: usize,
        r: Vec<usize>,
    ) -> f64 {
        let key = (done, i, fin, outs.clone(), att, r.clone());
        if let Some(&v) = self.memo_act.get(&key) {
            return v;
        }
        let e = &self.m.plan[i];
        let at = e.activity;
        let act = &self.m.activities[at];
        let n = act.levels.len();
        let graph = self.ext.graphs[at].clone();
        let v = match &graph {
            None => {
                let l = fin as usize;
                let q = outs[0] as usize;
                if l == n {
                    e.weight * act.reward[q] + self.plan(done | (1 << i), &r)
                } else {
                    let mut best = f64::NEG_INFINITY;
                    for j in 0..=act.levels[l].modules.len() {
                        if let Some(v) =
                            self.module(done, i, l, j, q, &r, |s, q_out, dest, failed| {
                                let retries = s.ext.activities[at][l].retries as usize;
                                if failed && att < retries {
                                    let mut o = vec![0; n];
                                    o[0] = q as u8;
                                    s.act(done, i, l as u32, o, att + 1, dest)
                                } else {
                                    let mut o = vec![0; n];
                                    o[0] = q_out as u8;
                                    s.act(done, i, l as u32 + 1, o, 0, dest)
                                }
                            })
                        {
                            best = best.max(v);
                        }
                    }
                    best
                }
            }
            Some(g) => {
                if fin.count_ones() as usize == n {
                    e.weight * act.reward[outs[n - 1] as usize] + self.plan(done | (1 << i), &r)
                } else {
                    let mut best = f64::NEG_INFINITY;
                    for l in 0..n {
                        if fin & (1 << l) != 0 || !g.preds[l].iter().all(|&k| fin & (1 << k) != 0) {
                            continue;
                        }
                        let qs = g.preds[l].iter().map(|&k| outs[k] as usize);
                        let q = match g.join[l] {
                            Join::All => qs.min(),
                            Join::Any => qs.max(),
                        }
                        .unwrap_or(0);
                        for j in 0..=act.levels[l].modules.len() {
                            let outs2 = outs.clone();
                            if let Some(v) =
                                self.module(done, i, l, j, q, &r, |s, q_out, dest, _| {
                                    let mut o = outs2.clone();
                                    o[l] = q_out as u8;
                                    s.act(done, i, fin | (1 << l), o, 0, dest)
                                })
                            {
                                best = best.max(v);
                            }
                        }
                    }
                    best
                }
            }
        };
        self.memo_act.insert(key, v);
        v
    }

    /// Module `j` of level `l` of entry `i` from input `q` at `r`, if admissible:
    /// `Σ p · then(q_out, r', failed)`.
    #[allow(clippy::too_many_arguments)]
    fn module(
        &mut self,
        _done: u64,
        i: usize,
        l: usize,
        j: usize,
        q: usize,
        r: &[usize],
        mut then: impl FnMut(&mut Self, usize, Vec<usize>, bool) -> f64,
    ) -> Option<f64> {
        let at = self.m.plan[i].activity;
        if j == 0 {
            return Some(then(self, 0, r.to_vec(), false));
        }
        let lx = self.ext.activities[at][l].clone();
        let module = self.m.activities[at].levels[l].modules[j - 1].clone();
        let steps: Vec<u64> = self.m.resources.iter().map(|x| x.step).collect();
        let rows: Vec<_> = module
            .outcomes
            .iter()
            .enumerate()
            .filter(|(_, o)| o.from.contains(q))
            .collect();
        let fits_worst = rows.iter().all(|(_, o)| {
            o.use_
                .iter()
                .zip(&steps)
                .zip(r)
                .all(|((u, s), x)| (u.div_ceil(*s) as usize) <= *x)
        });
        if !lx.abort && !fits_worst {
            return None;
        }
        let mut total = 0.0;
        for (k, o) in rows {
            if o.p == 0.0 {
                continue;
            }
            let cost: Vec<usize> = o
                .use_
                .iter()
                .zip(&steps)
                .map(|(u, s)| u.div_ceil(*s) as usize)
                .collect();
            let fits = cost.iter().zip(r).all(|(c, x)| c <= x);
            let dest: Vec<usize> = (0..r.len())
                .map(|x| {
                    if fits {
                        (r[x] - cost[x] + (lx.renew[j - 1][k][x] / steps[x]) as usize)
                            .min(self.dims[x] - 1)
                    } else {
                        r[x] - cost[x].min(r[x])
                    }
                })
                .collect();
            let q_out = if fits { o.q } else { 0 };
            total += o.p * then(self, q_out, dest, q_out == 0);
        }
        Some(total)
    }
}
