//! The paper's estimator: a function approximation of the value-to-go learned offline
//! from exact samples (random plans drawn from the mission's activity types, solved
//! exactly by the compiler).
//!
//! Model: `V(remaining, r) ~ Z * F_n(r_1 / D_1, ..., r_K / D_K)` where `D_k` is the
//! remaining plan's demand for resource `k` (sum of each entry's reach), `Z` the value
//! it could earn with unlimited resources (sum of `w_j max v_{a_j}`), and `F_n` a
//! table over the supply/demand ratios, one per plan-length class `n`, fitted by
//! multilinear splatting of the samples, filled where empty and made monotone.
//! Evaluation is one multilinear interpolation: well under a microsecond.

use serde::{Deserialize, Serialize};

use super::{PlanSummary, TypeModel};

/// Upper end of the supply/demand ratio axis (beyond it, more supply changes little).
const RATIO_MAX: f64 = 2.0;
/// Upper bounds of the plan-length classes (the last class is open-ended).
const LEN_CLASSES: [usize; 7] = [1, 2, 4, 8, 16, 32, usize::MAX];

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LearnedOc {
    k: usize,
    bins: usize,
    /// Per type: reach per resource (demand of one entry).
    demand: Vec<Vec<f64>>,
    /// Per type: best value alone (unit weight).
    top: Vec<f64>,
    /// `table[class][cell]`, cells row-major over resources, `bins` points per axis.
    table: Vec<Vec<f64>>,
    /// How many samples the fit used (reported).
    pub samples: usize,
}

fn class_of(len: usize) -> usize {
    LEN_CLASSES
        .iter()
        .position(|&c| len <= c)
        .unwrap_or(LEN_CLASSES.len() - 1)
}

impl LearnedOc {
    fn empty(model: &TypeModel) -> LearnedOc {
        let k = model.grid.dims.len();
        let bins = [0usize, 65, 25, 13, 9][k.min(4)];
        LearnedOc {
            k,
            bins,
            demand: model
                .reach
                .iter()
                .map(|b| b.iter().map(|&x| x as f64).collect())
                .collect(),
            top: model
                .alone
                .iter()
                .map(|v| v.iter().copied().fold(0.0, f64::max))
                .collect(),
            table: vec![vec![0.0; bins.pow(k as u32)]; LEN_CLASSES.len()],
            samples: 0,
        }
    }

    /// `(Z, position on the table axes)`.
    fn features(&self, s: &PlanSummary, r: &[usize], pos: &mut [f64]) -> f64 {
        let mut z = 0.0;
        pos.fill(0.0);
        let mut dem = [0.0f64; 4];
        for &(a, w, c) in &s.groups {
            z += w * c as f64 * self.top[a];
            for (d, x) in dem.iter_mut().zip(&self.demand[a]) {
                *d += c as f64 * x;
            }
        }
        let scale = (self.bins - 1) as f64 / RATIO_MAX;
        for ((p, &rk), d) in pos.iter_mut().zip(r).zip(dem) {
            let ratio = if d > 0.0 { rk as f64 / d } else { RATIO_MAX };
            *p = (ratio.min(RATIO_MAX) * scale).min((self.bins - 1) as f64);
        }
        z
    }

    /// Visit the 2^K corners of the cell around `pos` with their multilinear weights.
    fn corners(&self, pos: &[f64], mut f: impl FnMut(usize, f64)) {
        let k = self.k;
        for mask in 0..(1usize << k) {
            let mut idx = 0usize;
            let mut w = 1.0;
            for (d, &p) in pos.iter().enumerate().take(k) {
                let lo = (p.floor() as usize).min(self.bins - 2);
                let t = p - lo as f64;
                let (c, wd) = if mask >> d & 1 == 1 {
                    (lo + 1, t)
                } else {
                    (lo, 1.0 - t)
                };
                idx = idx * self.bins + c;
                w *= wd;
            }
            f(idx, w);
        }
    }

    /// Fit from `(remaining plan, r, exact V*)` samples.
    pub fn fit<'a>(
        model: &TypeModel,
        samples: impl IntoIterator<Item = (&'a PlanSummary, &'a [usize], f64)>,
    ) -> LearnedOc {
        let mut e = LearnedOc::empty(model);
        let cells = e.table[0].len();
        let mut num = vec![vec![0.0; cells]; LEN_CLASSES.len()];
        let mut den = vec![vec![0.0; cells]; LEN_CLASSES.len()];
        let mut pos = vec![0.0; e.k];
        for (s, r, v) in samples {
            if s.len == 0 {
                continue;
            }
            let z = e.features(s, r, &mut pos);
            if z <= 0.0 {
                continue;
            }
            let c = class_of(s.len);
            let y = v / z;
            e.corners(&pos, |idx, w| {
                num[c][idx] += w * y;
                den[c][idx] += w;
            });
            e.samples += 1;
        }
        for c in 0..LEN_CLASSES.len() {
            let known: Vec<Option<f64>> = (0..cells)
                .map(|i| (den[c][i] > 1e-9).then(|| num[c][i] / den[c][i]))
                .collect();
            e.table[c] = e.fill(known);
        }
        // A class with no samples borrows its nearest neighbour's table.
        let filled: Vec<bool> = den.iter().map(|d| d.iter().any(|&x| x > 1e-9)).collect();
        for c in 0..LEN_CLASSES.len() {
            if !filled[c] {
                if let Some(src) = (0..LEN_CLASSES.len())
                    .filter(|&o| filled[o])
                    .min_by_key(|&o| (o as isize - c as isize).abs())
                {
                    e.table[c] = e.table[src].clone();
                }
            }
        }
        e
    }

    /// Fill empty cells from their neighbours, then make the table non-decreasing
    /// along every axis (more of any resource never lowers the value-to-go).
    fn fill(&self, known: Vec<Option<f64>>) -> Vec<f64> {
        let cells = known.len();
        let mut cur = known;
        for _ in 0..(self.bins * self.k + 1) {
            if cur.iter().all(|c| c.is_some()) {
                break;
            }
            let prev = cur.clone();
            for i in 0..cells {
                if prev[i].is_some() {
                    continue;
                }
                let (mut s, mut n) = (0.0, 0);
                let mut stride = 1;
                for _ in 0..self.k {
                    let coord = (i / stride) % self.bins;
                    if coord > 0 {
                        if let Some(v) = prev[i - stride] {
                            s += v;
                            n += 1;
                        }
                    }
                    if coord + 1 < self.bins {
                        if let Some(v) = prev[i + stride] {
                            s += v;
                            n += 1;
                        }
                    }
                    stride *= self.bins;
                }
                if n > 0 {
                    cur[i] = Some(s / n as f64);
                }
            }
        }
        let mut t: Vec<f64> = cur.into_iter().map(|c| c.unwrap_or(0.0)).collect();
        let mut stride = 1;
        for _ in 0..self.k {
            for i in 0..cells {
                if (i / stride) % self.bins > 0 {
                    t[i] = t[i].max(t[i - stride]);
                }
            }
            stride *= self.bins;
        }
        t
    }

    /// Shape check for a deserialised estimator (so a bad store cannot index out of range).
    pub fn check(&self, types: usize, k: usize) -> Result<(), String> {
        let cells = self.bins.checked_pow(self.k as u32).unwrap_or(usize::MAX);
        let ok = self.k == k
            && self.bins >= 2
            && self.demand.len() == types
            && self.demand.iter().all(|d| d.len() == k)
            && self.top.len() == types
            && self.table.len() == LEN_CLASSES.len()
            && self.table.iter().all(|t| t.len() == cells);
        if !ok {
            return Err("learned estimator does not match the mission".into());
        }
        Ok(())
    }

    pub fn value_to_go(&self, s: &PlanSummary, r: &[usize]) -> f64 {
        if s.len == 0 {
            return 0.0;
        }
        let mut pos = [0.0f64; 4];
        let pos = &mut pos[..self.k];
        let z = self.features(s, r, pos);
        let t = &self.table[class_of(s.len)];
        let mut y = 0.0;
        self.corners(pos, |idx, w| y += w * t[idx]);
        z * y
    }
}
