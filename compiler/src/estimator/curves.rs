//! The nearest-curves estimator: the exact value-to-go curves of a few training plan
//! suffixes (random plans drawn from the mission's activity types, solved offline),
//! and for a remaining plan the few whose composition is closest, each rescaled to it.
//!
//! `V(remaining, r) ~ sum_i w_i (Z / Z_i) V*_i(r * D_i / D)`: `Z` is what the plan could
//! earn with unlimited resources, `D` its demand per resource (sum of each entry's
//! reach); a suffix with twice the demand is read at twice the resources. Unlike a
//! smooth fit (the `learned` table) or a fluid relaxation (`lagrange`), the curves keep
//! the steps and kinks of exact value functions (a bimodal module's two cases, a
//! resource that runs out), which is what the region choice compares.
//!
//! Speed: the neighbours are found once per remaining plan ([`CurvesOc::query`]); each
//! value is then one multilinear read per neighbour (2^K table reads).

use serde::{Deserialize, Serialize};

use super::{PlanSummary, TypeModel};

/// Curves averaged per estimate. 8 rather than 4: regions:16 keeps 97.75 % instead of
/// 97.43 % on tight-long and 97.92 % instead of 97.74 % on sol-100 (sol-default, risky
/// and the held-out missions unchanged); 16 was worse (97.01 % on tight-long).
const NEIGHBOURS: usize = 8;
/// Most curve points kept in a store (f32), whatever the grid: 48 MB.
const BUDGET_POINTS: usize = 12_000_000;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Curve {
    /// Which training plan it is a suffix of (for leave-one-plan-out scoring).
    source: usize,
    len: usize,
    /// Sum of weights per activity type.
    wsum: Vec<f64>,
    /// Demand per resource (grid units).
    demand: Vec<f64>,
    z: f64,
    /// `V*` over the flat grid.
    values: Vec<f32>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurvesOc {
    dims: Vec<usize>,
    strides: Vec<usize>,
    /// Per type: reach per resource (demand of one entry).
    reach: Vec<Vec<f64>>,
    /// Per type: best value alone (unit weight).
    top: Vec<f64>,
    curves: Vec<Curve>,
}

/// Features of a remaining plan.
struct Features {
    len: usize,
    wsum: Vec<f64>,
    demand: [f64; 4],
    z: f64,
}

/// A remaining plan resolved to its neighbour curves.
pub struct CurvesQuery<'a> {
    est: &'a CurvesOc,
    /// `(curve, value factor, resource factor per axis)`.
    terms: Vec<(usize, f64, [f64; 4])>,
}

impl CurvesOc {
    /// From `(remaining plan, exact V* over the grid)` suffixes of solved training plans.
    pub fn build<'a>(
        model: &TypeModel,
        suffixes: impl IntoIterator<Item = (usize, &'a PlanSummary, &'a [f64])>,
    ) -> CurvesOc {
        let grid = &model.grid;
        let mut e = CurvesOc {
            dims: grid.dims.clone(),
            strides: grid.strides.clone(),
            reach: model
                .reach
                .iter()
                .map(|b| b.iter().map(|&x| x as f64).collect())
                .collect(),
            top: model
                .alone
                .iter()
                .map(|v| v.iter().copied().fold(0.0, f64::max))
                .collect(),
            curves: Vec::new(),
        };
        let all: Vec<(usize, &PlanSummary, &[f64])> =
            suffixes.into_iter().filter(|(_, s, _)| s.len > 0).collect();
        let max_len = all.iter().map(|(_, s, _)| s.len).max().unwrap_or(0);
        let lengths = all
            .iter()
            .map(|(_, s, _)| s.len)
            .collect::<std::collections::BTreeSet<_>>()
            .len()
            .max(1);
        let per_len = (BUDGET_POINTS / (grid.len().max(1) * lengths)).clamp(2, 64);
        let mut taken = vec![0usize; max_len + 1];
        for (source, s, v) in all {
            if taken[s.len] >= per_len {
                continue;
            }
            taken[s.len] += 1;
            let f = e.features(s);
            e.curves.push(Curve {
                source,
                len: f.len,
                wsum: f.wsum,
                demand: f.demand[..e.dims.len()].to_vec(),
                z: f.z,
                values: v.iter().map(|&x| x as f32).collect(),
            });
        }
        e
    }

    fn features(&self, s: &PlanSummary) -> Features {
        let mut f = Features {
            len: s.len,
            wsum: vec![0.0; self.top.len()],
            demand: [0.0; 4],
            z: 0.0,
        };
        for &(a, w, c) in &s.groups {
            let Some(top) = self.top.get(a) else { continue };
            f.wsum[a] += w * c as f64;
            f.z += w * c as f64 * top;
            for (d, x) in f.demand.iter_mut().zip(&self.reach[a]) {
                *d += c as f64 * x;
            }
        }
        f
    }

    /// Shape check for a deserialised estimator (so a bad store cannot index out of range).
    pub fn check(&self, types: usize, k: usize) -> Result<(), String> {
        let states: usize = self.dims.iter().product();
        let ok = self.dims.len() == k
            && k <= 4
            && self.strides.len() == k
            && self.reach.len() == types
            && self.reach.iter().all(|r| r.len() == k)
            && self.top.len() == types
            && self
                .curves
                .iter()
                .all(|c| c.values.len() == states && c.wsum.len() == types && c.demand.len() == k);
        if !ok {
            return Err("curves estimator does not match the mission".into());
        }
        Ok(())
    }

    pub fn curve_count(&self) -> usize {
        self.curves.len()
    }

    /// The neighbour curves of a remaining plan, rescaled to it.
    pub fn query(&self, s: &PlanSummary) -> CurvesQuery<'_> {
        self.query_excluding(s, None)
    }

    /// [`query`](Self::query) ignoring the curves of training plan `exclude`: scoring
    /// the estimator on a training plan must not let it read that plan's own curve.
    pub fn query_excluding(&self, s: &PlanSummary, exclude: Option<usize>) -> CurvesQuery<'_> {
        let mut q = CurvesQuery {
            est: self,
            terms: Vec::with_capacity(NEIGHBOURS),
        };
        if s.len == 0 || self.curves.is_empty() {
            return q;
        }
        let f = self.features(s);
        let z = f.z.max(1e-12);
        // Distance: the value-weighted difference in composition, plus a length term
        // (a plan of the same make-up but another length has another curve shape).
        // Length weight 0.25 (was 0.5): regions:16 on sol-100 97.92 -> 99.57 %, tight-long
        // 97.75 -> 97.96 %, sol-default and risky unchanged, held-out mean 0.9982 -> 0.9981;
        // 1.0 lifted tight-long (98.05 %) but dropped sol-100 to 97.31 %.
        let mut best: [(f64, usize); NEIGHBOURS] = [(f64::INFINITY, usize::MAX); NEIGHBOURS];
        for (i, c) in self.curves.iter().enumerate() {
            if Some(c.source) == exclude {
                continue;
            }
            let mut d = 0.0;
            for ((a, b), t) in f.wsum.iter().zip(&c.wsum).zip(&self.top) {
                d += t * (a - b).abs();
            }
            d = d / z + 0.25 * (f.len as f64 - c.len as f64).abs() / f.len as f64;
            if d < best[NEIGHBOURS - 1].0 {
                let mut j = NEIGHBOURS - 1;
                while j > 0 && best[j - 1].0 > d {
                    best[j] = best[j - 1];
                    j -= 1;
                }
                best[j] = (d, i);
            }
        }
        let total: f64 = best
            .iter()
            .filter(|b| b.1 != usize::MAX)
            .map(|b| 1.0 / (b.0 + 0.02))
            .sum();
        for &(d, i) in best.iter().filter(|b| b.1 != usize::MAX) {
            let c = &self.curves[i];
            let w = (1.0 / (d + 0.02)) / total;
            let mut scale = [0.0f64; 4];
            for (k, sc) in scale.iter_mut().enumerate().take(self.dims.len()) {
                *sc = if f.demand[k] > 0.0 {
                    c.demand[k] / f.demand[k]
                } else {
                    // The rest of the plan does not use this resource: read the curve
                    // where it has plenty.
                    f64::INFINITY
                };
            }
            q.terms.push((i, w * z / c.z.max(1e-12), scale));
        }
        q
    }

    pub fn value_to_go(&self, s: &PlanSummary, r: &[usize]) -> f64 {
        self.query(s).value(r)
    }
}

impl CurvesQuery<'_> {
    /// Estimated `V*(remaining, r)` at grid point `r`.
    pub fn value(&self, r: &[usize]) -> f64 {
        let e = self.est;
        let k = e.dims.len();
        let mut out = 0.0;
        for (i, factor, scale) in &self.terms {
            let values = &e.curves[*i].values;
            // Multilinear read at r * scale, clamped to the grid.
            let mut lo = [0usize; 4];
            let mut t = [0.0f64; 4];
            for d in 0..k {
                let top = (e.dims[d] - 1) as f64;
                let x = (r[d] as f64 * scale[d]).min(top);
                let l = (x.floor() as usize).min(e.dims[d].saturating_sub(2));
                lo[d] = l;
                t[d] = (x - l as f64).clamp(0.0, 1.0);
            }
            let mut v = 0.0;
            for mask in 0..(1usize << k) {
                let mut idx = 0usize;
                let mut w = 1.0;
                for d in 0..k {
                    let up = mask >> d & 1 == 1;
                    let c = if up && e.dims[d] > 1 {
                        lo[d] + 1
                    } else {
                        lo[d]
                    };
                    idx += c * e.strides[d];
                    w *= if up { t[d] } else { 1.0 - t[d] };
                }
                if w != 0.0 {
                    v += w * values[idx] as f64;
                }
            }
            out += factor * v;
        }
        out
    }
}
