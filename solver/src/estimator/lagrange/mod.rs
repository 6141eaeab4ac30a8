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

use std::cell::RefCell;
use std::sync::OnceLock;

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
    /// `mu(j)` tabulated, built on first use from the fields above (not serialised, so
    /// stores keep their format and fingerprint).
    #[serde(skip)]
    mu_table: OnceLock<MuTable>,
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
            mu_table: OnceLock::new(),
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

    /// `mu(j) = mu_min rho^j`, read from the table built on first use (not stored: it
    /// follows from `mu_min`, `ln_rho` and `m`). Outside the table (weights beyond
    /// `rho^(+-4m)`) the same expression is computed, so the value is the same either way.
    fn mu_table(&self) -> &MuTable {
        self.mu_table.get_or_init(|| {
            let span = 4 * self.m as i64;
            let lo = -span;
            let vals = (lo..=span + self.m as i64)
                .map(|j| self.mu_exact(j))
                .collect();
            MuTable { lo, vals }
        })
    }

    fn mu_exact(&self, j: i64) -> f64 {
        self.mu_min * (self.ln_rho * j as f64).exp()
    }

    /// The remaining plan as (type, weight x count, index shift) groups, into `out`.
    fn shifts(&self, s: &PlanSummary, out: &mut Vec<Group>) {
        out.clear();
        out.extend(s.groups.iter().map(|&(a, w, c)| Group {
            a,
            wc: w * c as f64,
            s: (w.max(1e-12).ln() / self.ln_rho).round() as i64,
        }));
    }

    fn search<'a>(&'a self, groups: &'a [Group], base: &'a mut Vec<usize>) -> Search<'a> {
        let lo0 = groups.iter().map(|g| g.s).min().unwrap_or(0);
        let hi0 = groups.iter().map(|g| g.s).max().unwrap_or(0) + self.m as i64 - 1;
        base.clear();
        base.resize(groups.len(), 0);
        Search {
            est: self,
            mu: self.mu_table(),
            groups,
            base,
            lo0,
            hi0,
        }
    }

    pub fn value_to_go(&self, s: &PlanSummary, r: &[usize]) -> f64 {
        if s.len == 0 {
            return 0.0;
        }
        SCRATCH.with(|cell| {
            let mut sc = cell.borrow_mut();
            let Scratch {
                groups,
                base,
                seen,
                j,
            } = &mut *sc;
            self.shifts(s, groups);
            let mut q = self.search(groups, base);
            q.start(j, self.k);
            q.minimise(j, r, true, seen)
        })
    }

    /// The shadow price of each resource at `r` (per grid unit).
    pub fn shadow_prices(&self, s: &PlanSummary, r: &[usize]) -> Vec<f64> {
        if s.len == 0 {
            return vec![0.0; self.k];
        }
        SCRATCH.with(|cell| {
            let mut sc = cell.borrow_mut();
            let Scratch {
                groups,
                base,
                seen,
                j,
            } = &mut *sc;
            self.shifts(s, groups);
            let mut q = self.search(groups, base);
            q.start(j, self.k);
            q.minimise(j, r, true, seen);
            j.iter().map(|&x| q.mu(x)).collect()
        })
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
        SCRATCH.with(|cell| {
            let mut sc = cell.borrow_mut();
            let Scratch {
                groups,
                base,
                seen,
                j: j0,
            } = &mut *sc;
            self.shifts(s, groups);
            let mut q = self.search(groups, base);
            q.start(j0, self.k);
            let v0 = q.minimise(j0, r_now, true, seen);
            let mut pt = [0usize; 4];
            let pt = &mut pt[..r_now.len()];
            let mut j = [0i64; 4];
            let j = &mut j[..self.k];
            for (o, d) in out.iter_mut().zip(probes) {
                for ((p, &x), &y) in pt.iter_mut().zip(r_now).zip(d) {
                    *p = x.saturating_sub(y);
                }
                j.copy_from_slice(j0);
                *o = q.minimise(j, pt, false, seen);
            }
            v0
        })
    }
}

/// `mu(j)` for `j` in `lo..lo + vals.len()`.
#[derive(Debug, Clone)]
struct MuTable {
    lo: i64,
    vals: Vec<f64>,
}

/// One (type, weight) group of the remaining plan: the dual's term `wc h_a(mu / w)`,
/// with `mu / w` read `s` grid steps lower.
#[derive(Debug, Clone, Copy)]
struct Group {
    a: usize,
    wc: f64,
    s: i64,
}

/// Per-thread buffers, so an estimate allocates nothing once warm.
#[derive(Default)]
struct Scratch {
    groups: Vec<Group>,
    base: Vec<usize>,
    seen: Vec<u64>,
    j: Vec<i64>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// The dual's minimisation for one remaining plan.
///
/// It evaluates the dual at exactly the points, in exactly the order, and with exactly
/// the floating-point operations of the plain coordinate search (kept in the tests as
/// `reference`), so its values are bit-identical; it is faster because (1) `mu(j)` is a
/// table read, not an `exp`; (2) along coordinate `d` the other coordinates' part of
/// every group's table index is computed once per line (`base`), not at every point;
/// (3) a coordinate search whose inputs have not changed since it last ran is skipped,
/// since it would repeat itself exactly (see [`Search::minimise`]); (4) the last two
/// points of a ternary bracket are not evaluated twice.
struct Search<'a> {
    est: &'a LagrangeOc,
    mu: &'a MuTable,
    groups: &'a [Group],
    /// `base[g]`: group `g`'s table index without coordinate `d`'s term.
    base: &'a mut Vec<usize>,
    lo0: i64,
    hi0: i64,
}

impl Search<'_> {
    fn mu(&self, j: i64) -> f64 {
        usize::try_from(j - self.mu.lo)
            .ok()
            .and_then(|i| self.mu.vals.get(i))
            .copied()
            .unwrap_or_else(|| self.est.mu_exact(j))
    }

    fn start(&self, j: &mut Vec<i64>, k: usize) {
        j.clear();
        j.resize(k, (self.lo0 + self.hi0) / 2);
    }

    /// The dual at `j` (summed in the order of the reference: prices, then groups).
    fn full(&self, j: &[i64], r: &[usize]) -> f64 {
        let e = self.est;
        let m = e.m as i64;
        let mut d = 0.0;
        for (&jk, &rk) in j.iter().zip(r) {
            d += self.mu(jk) * rk as f64;
        }
        for g in self.groups {
            let mut idx = 0usize;
            for (jk, st) in j.iter().zip(&e.strides) {
                idx += (jk - g.s).clamp(0, m - 1) as usize * st;
            }
            d += g.wc * e.h[g.a][idx];
        }
        d
    }

    /// Fix every coordinate but `d` (for [`line`](Self::line)).
    fn set_line(&mut self, j: &[i64], d: usize) {
        let e = self.est;
        let m = e.m as i64;
        for (b, g) in self.base.iter_mut().zip(self.groups) {
            *b = j
                .iter()
                .zip(&e.strides)
                .enumerate()
                .filter(|&(k, _)| k != d)
                .map(|(_, (jk, st))| (jk - g.s).clamp(0, m - 1) as usize * st)
                .sum();
        }
    }

    /// The dual at `j` with `j[d] = c`, after [`set_line`](Self::set_line)`(j, d)`.
    fn line(&self, j: &[i64], d: usize, c: i64, r: &[usize]) -> f64 {
        let e = self.est;
        let m = e.m as i64;
        let mut acc = 0.0;
        for (k, (&jk, &rk)) in j.iter().zip(r).enumerate() {
            let jk = if k == d { c } else { jk };
            acc += self.mu(jk) * rk as f64;
        }
        let st = e.strides[d];
        for (g, &b) in self.groups.iter().zip(self.base.iter()) {
            acc += g.wc * e.h[g.a][b + (c - g.s).clamp(0, m - 1) as usize * st];
        }
        acc
    }

    /// Minimise the dual over the index grid from `j`: coordinate-wise ternary search
    /// (`wide`) or local moves from a warm start.
    ///
    /// Skipping: `changes` counts moves of any coordinate, and `seen[d]` its value when
    /// coordinate `d`'s search ended. If no coordinate has moved since, the search of
    /// `d` would be repeated with the same inputs: a ternary search depends only on the
    /// other coordinates (same argmin, same value, already folded into `best`); local
    /// moves ended at a point no better than both neighbours along `d` and `best` has
    /// not changed (it changes only with a move), so they would make no move. Either way
    /// the skipped search leaves `j` and `best` as they are.
    fn minimise(&mut self, j: &mut [i64], r: &[usize], wide: bool, seen: &mut Vec<u64>) -> f64 {
        let (lo0, hi0) = (self.lo0, self.hi0);
        let k = j.len();
        seen.clear();
        seen.resize(k, u64::MAX);
        let mut changes = 0u64;
        let mut best = self.full(j, r);
        for sweep in 0..8 {
            let before = best;
            for d in 0..k {
                if seen[d] == changes {
                    continue;
                }
                self.set_line(j, d);
                let was = j[d];
                if wide {
                    // Ternary search on the (quasi-convex) restriction to coordinate d.
                    let (mut lo, mut hi) = (lo0, hi0);
                    let mut memo = [(i64::MIN, 0.0f64); 2];
                    while hi - lo > 2 {
                        let m1 = lo + (hi - lo) / 3;
                        let m2 = hi - (hi - lo) / 3;
                        let f1 = self.line(j, d, m1, r);
                        let f2 = self.line(j, d, m2, r);
                        memo = [(m1, f1), (m2, f2)];
                        if f1 <= f2 {
                            hi = m2;
                        } else {
                            lo = m1;
                        }
                    }
                    let mut arg = lo;
                    let mut val = f64::INFINITY;
                    for c in lo..=hi {
                        let f = match memo.iter().find(|p| p.0 == c) {
                            Some(p) => p.1,
                            None => self.line(j, d, c, r),
                        };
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
                            let f = self.line(j, d, c, r);
                            if f < best {
                                best = f;
                                j[d] = c;
                            } else {
                                break;
                            }
                        }
                    }
                }
                if j[d] != was {
                    changes += 1;
                }
                seen[d] = changes;
            }
            if best >= before - 1e-12 * before.abs().max(1.0) && sweep > 0 {
                break;
            }
        }
        best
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

#[cfg(test)]
mod tests;
