//! The Lagrangian estimator: split the resources `r` between the remaining activities,
//! each valued by its type's value-when-alone curve `v_a(x)`, and price the split with
//! per-resource shadow prices `lambda`:
//!
//! `V(r) ~ min over lambda >= 0 of  lambda . r + sum_j w_j h_{a_j}(lambda / w_j)`,
//! `h_a(mu) = max over x of v_a(x) - mu . x` (the convex conjugate of `v_a`).
//!
//! This is the dual of the fluid allocation problem `max sum w_j v_{a_j}(x_j)` s.t.
//! `sum x_j <= r`: an upper bound on every static split that becomes tight as the plan
//! grows. `lambda*` is the vector of shadow prices; unlike a single linear OC, the
//! estimate is re-optimised at every probe point, so it keeps the curve's shape.
//!
//! Speed: `h_a` is tabulated offline on a geometric grid of `mu` per resource; a weight
//! `w` shifts the index by `log_rho(w)`, so one evaluation of the dual costs one table
//! read per (type, weight) group. The minimum over the index grid is found by
//! coordinate-wise ternary search, then the probes start from its solution.

use serde::{Deserialize, Serialize};

use super::{PlanSummary, TypeModel};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LagrangeOc {
    /// Resources K.
    k: usize,
    /// Grid points of `mu` per resource.
    m: usize,
    mu_min: f64,
    ln_rho: f64,
    /// `h[a][flat mu index]`, row-major over resources.
    h: Vec<Vec<f64>>,
    strides: Vec<usize>,
}

/// Range of prices covered: below `mu_max / RANGE` a resource counts as free.
const RANGE: f64 = 1e5;

impl LagrangeOc {
    pub fn build(model: &TypeModel) -> LagrangeOc {
        let grid = &model.grid;
        let k = grid.dims.len();
        let m = [0usize, 160, 64, 36, 18][k.min(4)];
        let vmax = model
            .alone
            .iter()
            .flat_map(|v| v.iter().copied())
            .fold(0.0f64, f64::max)
            .max(1e-9);
        // A price of 2 vmax per grid unit makes any use unprofitable.
        let mu_max = 2.0 * vmax;
        let mu_min = mu_max / RANGE;
        let ln_rho = (RANGE.ln()) / (m as f64 - 1.0);
        let mut strides = vec![1usize; k];
        for i in (0..k.saturating_sub(1)).rev() {
            strides[i] = strides[i + 1] * m;
        }
        let cells = m.pow(k as u32);
        let h = (0..model.types())
            .map(|a| {
                let pts = corner_points(model, a);
                (0..cells)
                    .map(|c| {
                        let mu: Vec<f64> = (0..k)
                            .map(|d| mu_min * (ln_rho * ((c / strides[d]) % m) as f64).exp())
                            .collect();
                        pts.iter()
                            .map(|(x, v)| {
                                v - x
                                    .iter()
                                    .zip(&mu)
                                    .map(|(&xi, mi)| xi as f64 * mi)
                                    .sum::<f64>()
                            })
                            .fold(f64::NEG_INFINITY, f64::max)
                    })
                    .collect()
            })
            .collect();
        LagrangeOc {
            k,
            m,
            mu_min,
            ln_rho,
            h,
            strides,
        }
    }

    /// Shape check for a deserialised estimator (so a bad store cannot index out of range).
    pub fn check(&self, types: usize, k: usize) -> Result<(), String> {
        let cells = self.m.checked_pow(self.k as u32).unwrap_or(usize::MAX);
        if self.k != k
            || self.m < 2
            || self.strides.len() != k
            || self.h.len() != types
            || self.h.iter().any(|h| h.len() != cells)
        {
            return Err("lagrange estimator does not match the mission".into());
        }
        Ok(())
    }

    fn shifts(&self, s: &PlanSummary) -> Vec<(usize, f64, i64)> {
        s.groups
            .iter()
            .map(|&(a, w, c)| {
                let shift = (w.max(1e-12).ln() / self.ln_rho).round() as i64;
                (a, w * c as f64, shift)
            })
            .collect()
    }

    fn dual(&self, groups: &[(usize, f64, i64)], j: &[i64], r: &[usize]) -> f64 {
        let m = self.m as i64;
        let mut d = 0.0;
        for (jk, &rk) in j.iter().zip(r) {
            d += self.mu_min * (self.ln_rho * *jk as f64).exp() * rk as f64;
        }
        for &(a, wc, s) in groups {
            let mut idx = 0usize;
            for (jk, st) in j.iter().zip(&self.strides) {
                idx += (jk - s).clamp(0, m - 1) as usize * st;
            }
            d += wc * self.h[a][idx];
        }
        d
    }

    fn bounds(&self, groups: &[(usize, f64, i64)]) -> (i64, i64) {
        let lo = groups.iter().map(|g| g.2).min().unwrap_or(0);
        let hi = groups.iter().map(|g| g.2).max().unwrap_or(0) + self.m as i64 - 1;
        (lo, hi)
    }

    /// Minimise the dual over the index grid from `j` (coordinate-wise search).
    fn minimise(
        &self,
        groups: &[(usize, f64, i64)],
        j: &mut [i64],
        r: &[usize],
        wide: bool,
    ) -> f64 {
        let (lo0, hi0) = self.bounds(groups);
        let mut best = self.dual(groups, j, r);
        for _sweep in 0..8 {
            let before = best;
            for d in 0..self.k {
                if wide {
                    // Ternary search on the (quasi-convex) restriction to coordinate d.
                    let (mut lo, mut hi) = (lo0, hi0);
                    while hi - lo > 2 {
                        let m1 = lo + (hi - lo) / 3;
                        let m2 = hi - (hi - lo) / 3;
                        j[d] = m1;
                        let f1 = self.dual(groups, j, r);
                        j[d] = m2;
                        let f2 = self.dual(groups, j, r);
                        if f1 <= f2 {
                            hi = m2;
                        } else {
                            lo = m1;
                        }
                    }
                    let mut arg = lo;
                    let mut val = f64::INFINITY;
                    for c in lo..=hi {
                        j[d] = c;
                        let f = self.dual(groups, j, r);
                        if f < val {
                            val = f;
                            arg = c;
                        }
                    }
                    j[d] = arg;
                    best = best.min(val);
                } else {
                    // Local moves from a warm start.
                    for dir in [-1i64, 1] {
                        loop {
                            let c = j[d] + dir;
                            if c < lo0 || c > hi0 {
                                break;
                            }
                            j[d] = c;
                            let f = self.dual(groups, j, r);
                            if f < best {
                                best = f;
                            } else {
                                j[d] = c - dir;
                                break;
                            }
                        }
                    }
                }
            }
            if best >= before - 1e-12 * before.abs().max(1.0) && _sweep > 0 {
                break;
            }
        }
        best
    }

    fn start(&self, groups: &[(usize, f64, i64)]) -> Vec<i64> {
        let (lo, hi) = self.bounds(groups);
        vec![(lo + hi) / 2; self.k]
    }

    pub fn value_to_go(&self, s: &PlanSummary, r: &[usize]) -> f64 {
        if s.len == 0 {
            return 0.0;
        }
        let groups = self.shifts(s);
        let mut j = self.start(&groups);
        self.minimise(&groups, &mut j, r, true)
    }

    /// The shadow price of each resource at `r` (per grid unit).
    pub fn shadow_prices(&self, s: &PlanSummary, r: &[usize]) -> Vec<f64> {
        if s.len == 0 {
            return vec![0.0; self.k];
        }
        let groups = self.shifts(s);
        let mut j = self.start(&groups);
        self.minimise(&groups, &mut j, r, true);
        j.iter()
            .map(|&x| self.mu_min * (self.ln_rho * x as f64).exp())
            .collect()
    }

    pub fn probe_values(
        &self,
        s: &PlanSummary,
        r_now: &[usize],
        probes: &[Vec<usize>],
        out: &mut [f64],
    ) -> f64 {
        if s.len == 0 {
            out.fill(0.0);
            return 0.0;
        }
        let groups = self.shifts(s);
        let mut j0 = self.start(&groups);
        let v0 = self.minimise(&groups, &mut j0, r_now, true);
        let mut pt = [0usize; 4];
        let pt = &mut pt[..r_now.len()];
        let mut j = [0i64; 4];
        let j = &mut j[..self.k];
        for (o, d) in out.iter_mut().zip(probes) {
            for ((p, &x), &y) in pt.iter_mut().zip(r_now).zip(d) {
                *p = x.saturating_sub(y);
            }
            j.copy_from_slice(&j0);
            *o = self.minimise(&groups, j, pt, false);
        }
        v0
    }
}

/// The points of `v_a` that can be an argmax of `v_a(x) - mu . x` for some `mu >= 0`:
/// inside the type's reach (beyond it more budget buys nothing) and strictly better
/// than every one-unit decrement (otherwise the decrement dominates).
fn corner_points(model: &TypeModel, a: usize) -> Vec<(Vec<usize>, f64)> {
    let grid = &model.grid;
    let v = &model.alone[a];
    let reach = &model.reach[a];
    let mut out = Vec::new();
    for flat in 0..grid.len() {
        let x = grid.unflat(flat);
        if x.iter().zip(reach).any(|(xi, bi)| xi > bi) {
            continue;
        }
        let dominated = (0..x.len()).any(|d| x[d] > 0 && v[flat - grid.strides[d]] >= v[flat]);
        if !dominated {
            out.push((x, v[flat]));
        }
    }
    if out.is_empty() {
        out.push((vec![0; grid.dims.len()], v[0]));
    }
    out
}
