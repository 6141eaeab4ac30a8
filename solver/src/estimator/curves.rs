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

/// Curves averaged per estimate (the default of [`CurvesSettings`]). 8 rather than 4:
/// regions:16 keeps 97.75 % instead of 97.43 % on tight-long and 97.92 % instead of
/// 97.74 % on sol-100 (sol-default, risky and the held-out missions unchanged); 16 was
/// worse (97.01 % on tight-long).
const NEIGHBOURS: usize = 8;
/// Most neighbours a query can keep (the fixed size of its search buffer).
pub const MAX_NEIGHBOURS: usize = 16;

/// The knobs of the neighbour search, kept in the store so a store answers the same way
/// after a reload.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvesSettings {
    /// Curves averaged per estimate, 1..=[`MAX_NEIGHBOURS`].
    pub neighbours: usize,
    /// Weight of the relative length difference in the neighbour distance.
    pub length_weight: f64,
    /// 0: neighbours weighted by inverse distance. Above 0: local-linear weights (the
    /// inverse-distance weights corrected so the weighted mean of the neighbours'
    /// compositions and lengths is the query's, removing the first-order bias of
    /// averaging plans that all differ the same way), with this ridge on the
    /// composition constraint.
    #[serde(default)]
    pub ridge: f64,
}

impl Default for CurvesSettings {
    fn default() -> Self {
        CurvesSettings {
            neighbours: NEIGHBOURS,
            length_weight: 0.25,
            ridge: 0.0,
        }
    }
}
/// Most curve points kept in a store (f32), whatever the grid: 48 MB.
const BUDGET_POINTS: usize = 12_000_000;
/// Most curves kept per remaining length. Was 64: on small grids the point budget
/// allows far more, and more curves near each short remaining plan is what the
/// validation family's worst cases lacked (`region::family`; regions:16 on its 36
/// very tight missions, seeds 0..4: mean 99.04 -> 99.38 % with up to 1024 training
/// plans). The search prunes by length and value scale, so a choice reads few of them.
const MAX_PER_LENGTH: usize = 1024;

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
    /// Sorted by length (then by build order), so the search can start at the query's
    /// length and stop once the length term alone is past the worst kept neighbour.
    curves: Vec<Curve>,
    settings: CurvesSettings,
    /// The search features of every curve, contiguous (derived, not stored).
    #[serde(skip)]
    index: std::sync::OnceLock<SearchIndex>,
}

/// What the neighbour search reads of each curve, in flat arrays: one pass over them
/// touches a few cache lines per curve instead of chasing each curve's `wsum` vector.
#[derive(Debug, Clone, Default)]
struct SearchIndex {
    lens: Vec<usize>,
    sources: Vec<usize>,
    /// `wsum[i * types + a]`.
    wsum: Vec<f64>,
    z: Vec<f64>,
    /// `(length, first curve, end)`: the curves of one length, by increasing `z`.
    buckets: Vec<(usize, usize, usize)>,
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
    /// `(curve, neighbour weight, value factor, resource factor per axis)`; the
    /// neighbour weights sum to 1.
    terms: Vec<(usize, f64, f64, [f64; 4])>,
    /// Each term's curve values (what `term_value` reads, one indirection fewer).
    values: Vec<&'a [f32]>,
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
            settings: CurvesSettings::default(),
            index: Default::default(),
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
        let per_len = (BUDGET_POINTS / (grid.len().max(1) * lengths)).clamp(2, MAX_PER_LENGTH);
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
        // By length, then by value scale z (the search prunes on both); stable, so the
        // order (which breaks distance ties) does not depend on the sort algorithm.
        e.curves
            .sort_by(|a, b| a.len.cmp(&b.len).then(a.z.total_cmp(&b.z)));
        e
    }

    pub fn settings(&self) -> CurvesSettings {
        self.settings
    }

    /// The same curves with other search settings (`neighbours` clamped to
    /// 1..=[`MAX_NEIGHBOURS`]).
    pub fn with_settings(mut self, settings: CurvesSettings) -> CurvesOc {
        self.settings = CurvesSettings {
            neighbours: settings.neighbours.clamp(1, MAX_NEIGHBOURS),
            ..settings
        };
        self
    }

    fn search_index(&self) -> &SearchIndex {
        self.index.get_or_init(|| SearchIndex {
            lens: self.curves.iter().map(|c| c.len).collect(),
            sources: self.curves.iter().map(|c| c.source).collect(),
            wsum: self
                .curves
                .iter()
                .flat_map(|c| c.wsum.iter().copied())
                .collect(),
            z: self.curves.iter().map(|c| c.z).collect(),
            buckets: {
                let mut b: Vec<(usize, usize, usize)> = Vec::new();
                for (i, c) in self.curves.iter().enumerate() {
                    match b.last_mut() {
                        Some(last) if last.0 == c.len => last.2 = i + 1,
                        _ => b.push((c.len, i, i + 1)),
                    }
                }
                b
            },
        })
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
            && (1..=MAX_NEIGHBOURS).contains(&self.settings.neighbours)
            && self.settings.length_weight.is_finite()
            && self.settings.length_weight >= 0.0
            && self.settings.ridge.is_finite()
            && self.settings.ridge >= 0.0
            && self
                .curves
                .windows(2)
                .all(|w| w[0].len < w[1].len || (w[0].len == w[1].len && w[0].z <= w[1].z))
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
            terms: Vec::with_capacity(MAX_NEIGHBOURS),
            values: Vec::with_capacity(MAX_NEIGHBOURS),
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
        let kn = self.settings.neighbours.clamp(1, MAX_NEIGHBOURS);
        let lw = self.settings.length_weight;
        let mut best = [(f64::INFINITY, usize::MAX); MAX_NEIGHBOURS];
        let best = &mut best[..kn];
        let ix = self.search_index();
        let types = self.top.len();
        let consider = |best: &mut [(f64, usize)], i: usize| {
            if Some(ix.sources[i]) == exclude {
                return;
            }
            let mut d = 0.0;
            for ((a, b), t) in f
                .wsum
                .iter()
                .zip(&ix.wsum[i * types..(i + 1) * types])
                .zip(&self.top)
            {
                d += t * (a - b).abs();
            }
            d = d / z + lw * (f.len as f64 - ix.lens[i] as f64).abs() / f.len as f64;
            // Lexicographic on (distance, index): the same neighbours whatever order the
            // curves are visited in.
            let worse = |x: (f64, usize)| x.0 > d || (x.0 == d && x.1 > i);
            if worse(best[kn - 1]) {
                let mut j = kn - 1;
                while j > 0 && worse(best[j - 1]) {
                    best[j] = best[j - 1];
                    j -= 1;
                }
                best[j] = (d, i);
            }
        };
        // Visit lengths outward from the query's, and within a length only the curves
        // whose value scale can be close enough: the composition term is at least
        // |z - z_c| / z (triangle inequality, z = sum of top * wsum), so once the length
        // term alone exceeds the worst kept distance nothing further can enter, and
        // inside a length the curves outside a window of z cannot either. Exact: the
        // neighbours of a scan of every curve (`ordered_search_finds_...` test).
        let b = &ix.buckets;
        let mid = b.partition_point(|x| x.0 < f.len);
        let len_term = |len: usize| lw * (f.len as f64 - len as f64).abs() / f.len as f64;
        let (mut lo, mut hi) = (mid, mid);
        loop {
            let next_lo = lo.checked_sub(1).map(|i| (len_term(b[i].0), i));
            let next_hi = (hi < b.len()).then(|| (len_term(b[hi].0), hi));
            let (t, bi) = match (next_lo, next_hi) {
                (Some(x), Some(y)) => {
                    if x.0 <= y.0 {
                        x
                    } else {
                        y
                    }
                }
                (Some(x), None) => x,
                (None, Some(y)) => y,
                (None, None) => break,
            };
            let worst = best[kn - 1].0;
            if t > worst {
                break;
            }
            if bi < mid {
                lo = bi;
            } else {
                hi = bi + 1;
            }
            let (_, start, end) = b[bi];
            let zs = &ix.z[start..end];
            let (a, e) = if worst.is_finite() {
                // Slack for rounding in z against the per-type sum.
                let half = (worst - t) * z * (1.0 + 1e-9) + 1e-12 * z;
                (
                    zs.partition_point(|&x| x < f.z - half),
                    zs.partition_point(|&x| x <= f.z + half),
                )
            } else {
                (0, zs.len())
            };
            for i in start + a..start + e {
                consider(best, i);
            }
        }
        let total: f64 = best
            .iter()
            .filter(|b| b.1 != usize::MAX)
            .map(|b| 1.0 / (b.0 + 0.02))
            .sum();
        let kept: Vec<(f64, usize)> = best.iter().copied().filter(|b| b.1 != usize::MAX).collect();
        let mut weights: Vec<f64> = kept.iter().map(|b| (1.0 / (b.0 + 0.02)) / total).collect();
        if self.settings.ridge > 0.0 {
            if let Some(w) = self.local_linear(&f, &kept, &weights) {
                weights = w;
            }
        }
        for (&(_, i), &w) in kept.iter().zip(&weights) {
            let c = &self.curves[i];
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
            q.terms.push((i, w, z / c.z.max(1e-12), scale));
            q.values.push(&c.values);
        }
        q
    }

    pub fn value_to_go(&self, s: &PlanSummary, r: &[usize]) -> f64 {
        self.query(s).value(r)
    }

    /// Weights `l` closest to the kernel weights `kappa` (in `sum l_j^2 / kappa_j`) with
    /// `sum l_j = 1` and `sum l_j u_j ~ 0` (ridge `settings.ridge`), `u_j` the
    /// neighbour's composition and length minus the query's, in the units of the
    /// distance: `l = K B' (B K B' + R)^-1 e_1`. `None` if the system is singular.
    fn local_linear(&self, f: &Features, kept: &[(f64, usize)], kappa: &[f64]) -> Option<Vec<f64>> {
        let z = f.z.max(1e-12);
        let lw = self.settings.length_weight;
        let types = self.top.len();
        let d = types + 2;
        let rows: Vec<Vec<f64>> = kept
            .iter()
            .map(|&(_, i)| {
                let c = &self.curves[i];
                let mut u = Vec::with_capacity(d);
                u.push(1.0);
                for a in 0..types {
                    u.push(self.top[a] * (c.wsum[a] - f.wsum[a]) / z);
                }
                u.push(lw * (c.len as f64 - f.len as f64) / f.len.max(1) as f64);
                u
            })
            .collect();
        // M = B K B' + R, augmented with e_1.
        let mut m = vec![vec![0.0f64; d + 1]; d];
        for (u, &k) in rows.iter().zip(kappa) {
            for a in 0..d {
                for b in 0..d {
                    m[a][b] += k * u[a] * u[b];
                }
            }
        }
        for (a, row) in m.iter_mut().enumerate().skip(1) {
            row[a] += self.settings.ridge;
        }
        m[0][d] = 1.0;
        for col in 0..d {
            let piv = (col..d).max_by(|&x, &y| m[x][col].abs().total_cmp(&m[y][col].abs()))?;
            if m[piv][col].abs() < 1e-14 {
                return None;
            }
            m.swap(col, piv);
            let (above, rest) = m.split_at_mut(col);
            let (pivot, below) = rest.split_first_mut().expect("col < d");
            for row in above.iter_mut().chain(below) {
                let t = row[col] / pivot[col];
                for (x, &p) in row[col..].iter_mut().zip(&pivot[col..]) {
                    *x -= t * p;
                }
            }
        }
        let y: Vec<f64> = (0..d).map(|a| m[a][d] / m[a][a]).collect();
        let l: Vec<f64> = rows
            .iter()
            .zip(kappa)
            .map(|(u, &k)| k * u.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>())
            .collect();
        let sum: f64 = l.iter().sum();
        (sum.is_finite() && (sum - 1.0).abs() < 1e-6).then_some(l)
    }
}

impl CurvesQuery<'_> {
    /// Estimated `V*(remaining, r)` at grid point `r`: the weighted mean of the
    /// neighbours' own estimates.
    pub fn value(&self, r: &[usize]) -> f64 {
        match self.est.dims.len() {
            0 => self.value_k::<0>(r),
            1 => self.value_k::<1>(r),
            2 => self.value_k::<2>(r),
            3 => self.value_k::<3>(r),
            _ => self.value_k::<4>(r),
        }
    }

    fn value_k<const K: usize>(&self, r: &[usize]) -> f64 {
        // `r` as reals once for all terms (exact conversions: the same numbers the
        // per-term reads used).
        let mut rf = [0.0f64; K];
        for (x, &v) in rf.iter_mut().zip(&r[..K]) {
            *x = v as f64;
        }
        let mut out = 0.0;
        for j in 0..self.terms.len() {
            out += self.terms[j].1 * self.term_value_at::<K>(j, &rf);
        }
        out
    }

    /// [`value`](Self::value) at each of `points` (grid coordinates; the first K of
    /// each are read) into `out`, the same numbers bit for bit. The look-ahead choice
    /// knows every state it reads the estimate at before it reads any, so they are
    /// read together: 8 points per vector on a processor with AVX-512, each lane
    /// running the scalar read's operations in the scalar read's order.
    pub fn values_into(&self, points: &[[usize; 4]], out: &mut Vec<f64>) {
        out.clear();
        #[cfg(target_arch = "x86_64")]
        if simd::available() && self.indices_in_bounds() {
            // SAFETY: the processor has avx512f and avx512dq (checked at run time), and
            // every corner index the reads form is inside its curve's values
            // (`indices_in_bounds`).
            unsafe {
                match self.est.dims.len() {
                    1 => return simd::values::<1>(self, points, out),
                    2 => return simd::values::<2>(self, points, out),
                    3 => return simd::values::<3>(self, points, out),
                    4 => return simd::values::<4>(self, points, out),
                    _ => {}
                }
            }
        }
        let k = self.est.dims.len().min(4);
        out.extend(points.iter().map(|p| self.value(&p[..k])));
    }

    /// Whether the farthest corner any read can form, `sum_d (dims_d - 1) * strides_d`,
    /// is inside every neighbour's values (what the scalar read's bounds checks
    /// enforce one read at a time).
    #[cfg(target_arch = "x86_64")]
    fn indices_in_bounds(&self) -> bool {
        let e = self.est;
        let mut last = 0usize;
        for (&d, &s) in e.dims.iter().zip(&e.strides) {
            let Some(x) = d.checked_sub(1).and_then(|d| d.checked_mul(s)) else {
                return false;
            };
            let Some(l) = last.checked_add(x) else {
                return false;
            };
            last = l;
        }
        last < i64::MAX as usize && self.values.iter().all(|v| last < v.len())
    }

    /// Neighbours this query averages.
    pub fn term_count(&self) -> usize {
        self.terms.len()
    }

    /// Weight of neighbour `j` in [`value`](Self::value) (the weights sum to 1).
    pub fn term_weight(&self, j: usize) -> f64 {
        self.terms[j].1
    }

    /// Neighbour `j`'s own estimate of `V*(remaining, r)`: its curve rescaled by value
    /// and read at `r` scaled by demand (multilinear, clamped to the grid).
    pub fn term_value(&self, j: usize, r: &[usize]) -> f64 {
        // One copy per number of resources (1..=4, `check`), so the 2^K corners unroll:
        // the region choice reads thousands of these per decision.
        match self.est.dims.len() {
            0 => self.term_value_k::<0>(j, r),
            1 => self.term_value_k::<1>(j, r),
            2 => self.term_value_k::<2>(j, r),
            3 => self.term_value_k::<3>(j, r),
            _ => self.term_value_k::<4>(j, r),
        }
    }

    #[inline(always)]
    fn term_value_k<const K: usize>(&self, j: usize, r: &[usize]) -> f64 {
        let mut rf = [0.0f64; K];
        for (x, &v) in rf.iter_mut().zip(&r[..K]) {
            *x = v as f64;
        }
        self.term_value_at::<K>(j, &rf)
    }

    /// [`term_value`](Self::term_value) at `r` already as reals. Each axis's two
    /// corner offsets and weights are worked out once (not once per corner), and a
    /// corner of weight 0 adds an exact 0 instead of being branched around; the
    /// products and the sum run in the same order as corner by corner, so the value is
    /// the same bit for bit (test `term_value_is_the_corner_by_corner_sum`).
    #[inline(always)]
    fn term_value_at<const K: usize>(&self, j: usize, rf: &[f64; K]) -> f64 {
        let e = self.est;
        let (_, _, factor, scale) = &self.terms[j];
        let values = self.values[j];
        let (dims, strides) = (&e.dims[..K], &e.strides[..K]);
        // `[down, up]` per axis.
        let mut off = [[0usize; 2]; K];
        let mut wt = [[0.0f64; 2]; K];
        for d in 0..K {
            let top = (dims[d] - 1) as f64;
            // Never below 0 (resources and demand ratios are not negative; 0 x inf is
            // NaN, which `min` turns into `top`), so truncation is the floor.
            let x = (rf[d] * scale[d]).min(top);
            let l = (x as usize).min(dims[d].saturating_sub(2));
            let t = (x - l as f64).clamp(0.0, 1.0);
            let hi = if dims[d] > 1 { l + 1 } else { l };
            off[d] = [l * strides[d], hi * strides[d]];
            wt[d] = [1.0 - t, t];
        }
        let mut v = 0.0;
        for mask in 0..(1usize << K) {
            let mut idx = 0usize;
            let mut w = 1.0;
            for d in 0..K {
                let up = mask >> d & 1;
                idx += off[d][up];
                w *= wt[d][up];
            }
            // `v` starts at +0 and never becomes -0, so adding +0 for a corner of
            // weight 0 leaves it unchanged (and an infinite curve value there is never
            // multiplied by 0).
            let x = w * values[idx] as f64;
            v += if w != 0.0 { x } else { 0.0 };
        }
        factor * v
    }

    /// The corner-by-corner form [`term_value_at`](Self::term_value_at) must match.
    #[cfg(test)]
    fn term_value_reference<const K: usize>(&self, j: usize, r: &[usize]) -> f64 {
        let e = self.est;
        let (_, _, factor, scale) = &self.terms[j];
        let values = self.values[j];
        let (dims, strides) = (&e.dims[..K], &e.strides[..K]);
        let mut lo = [0usize; K];
        let mut t = [0.0f64; K];
        for d in 0..K {
            let top = (dims[d] - 1) as f64;
            let x = (r[d] as f64 * scale[d]).min(top);
            let l = (x as usize).min(dims[d].saturating_sub(2));
            lo[d] = l;
            t[d] = (x - l as f64).clamp(0.0, 1.0);
        }
        let mut v = 0.0;
        for mask in 0..(1usize << K) {
            let mut idx = 0usize;
            let mut w = 1.0;
            for d in 0..K {
                let up = mask >> d & 1 == 1;
                let c = if up && dims[d] > 1 { lo[d] + 1 } else { lo[d] };
                idx += c * strides[d];
                w *= if up { t[d] } else { 1.0 - t[d] };
            }
            if w != 0.0 {
                v += w * values[idx] as f64;
            }
        }
        factor * v
    }
}

/// The estimate's read, 8 points at a time (AVX-512).
#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;
    use std::sync::OnceLock;

    use super::CurvesQuery;

    pub(super) fn available() -> bool {
        static HAS: OnceLock<bool> = OnceLock::new();
        *HAS.get_or_init(|| {
            is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512dq")
        })
    }

    /// [`CurvesQuery::value`] at every point, lane by lane the scalar read's
    /// arithmetic: `x = min(r * scale, top)` (a NaN from `0 * inf` gives `top`, as
    /// `f64::min` does), the floor cell and its fraction, the corners' weights as
    /// products in axis order, a corner of weight 0 adding nothing, then
    /// `factor * v` and the weighted sum over neighbours in their order. No fused
    /// multiply-adds, so every rounding is the scalar one.
    ///
    /// # Safety
    /// The processor must have avx512f and avx512dq, and every index up to
    /// `sum_d (dims_d - 1) * strides_d` must be inside each neighbour's values.
    #[target_feature(enable = "avx512f,avx512dq")]
    pub(super) unsafe fn values<const K: usize>(
        q: &CurvesQuery<'_>,
        points: &[[usize; 4]],
        out: &mut Vec<f64>,
    ) {
        let e = q.est;
        let zero = _mm512_setzero_pd();
        let one = _mm512_set1_pd(1.0);
        let mut dims_top = [zero; K];
        let mut dims_lo_max = [_mm512_setzero_si512(); K];
        let mut strides = [_mm512_setzero_si512(); K];
        let mut step_up = [_mm512_setzero_si512(); K];
        for d in 0..K {
            dims_top[d] = _mm512_set1_pd((e.dims[d] - 1) as f64);
            dims_lo_max[d] = _mm512_set1_epi64(e.dims[d].saturating_sub(2) as i64);
            strides[d] = _mm512_set1_epi64(e.strides[d] as i64);
            step_up[d] = _mm512_set1_epi64((e.dims[d] > 1) as i64);
        }
        // An axis of stride 1 with more than one cell, whose two corners are read
        // together.
        let pair = (0..K).find(|&d| e.strides[d] == 1 && e.dims[d] > 1);
        for chunk in points.chunks(8) {
            // Lanes past the end read point 0 of the chunk (inside the grid) and are
            // dropped.
            let mut rf = [zero; K];
            for (d, r) in rf.iter_mut().enumerate() {
                let mut lanes = [chunk[0][d] as f64; 8];
                for (x, p) in lanes.iter_mut().zip(chunk) {
                    *x = p[d] as f64;
                }
                *r = _mm512_loadu_pd(lanes.as_ptr());
            }
            let mut acc = zero;
            for (term, values) in q.terms.iter().zip(&q.values) {
                let (_, weight, factor, scale) = *term;
                let mut off = [[_mm512_setzero_si512(); 2]; K];
                let mut wt = [[zero; 2]; K];
                for d in 0..K {
                    let x =
                        _mm512_min_pd(_mm512_mul_pd(rf[d], _mm512_set1_pd(scale[d])), dims_top[d]);
                    // Resources and demand ratios are not negative, so `x >= 0` and
                    // truncation is the floor; the max only keeps a corrupt store's
                    // negative ratio at cell 0, as the scalar cast saturates it.
                    let x = _mm512_max_pd(x, zero);
                    let l = _mm512_min_epu64(_mm512_cvttpd_epu64(x), dims_lo_max[d]);
                    let t = _mm512_min_pd(
                        _mm512_max_pd(_mm512_sub_pd(x, _mm512_cvtepu64_pd(l)), zero),
                        one,
                    );
                    let hi = _mm512_add_epi64(l, step_up[d]);
                    off[d] = [
                        _mm512_mullo_epi64(l, strides[d]),
                        _mm512_mullo_epi64(hi, strides[d]),
                    ];
                    wt[d] = [_mm512_sub_pd(one, t), t];
                }
                // The corners' values: along the axis of stride 1 the two corners are
                // neighbours in memory, read as one 8-byte pair.
                let mut g = [zero; 16];
                for mask in 0..(1usize << K) {
                    if pair.is_some_and(|a| mask >> a & 1 == 1) {
                        continue;
                    }
                    let mut idx = _mm512_setzero_si512();
                    for (d, off) in off.iter().enumerate() {
                        idx = _mm512_add_epi64(idx, off[mask >> d & 1]);
                    }
                    match pair {
                        Some(a) => {
                            // SAFETY: the lower corner along `a` is at most
                            // `dims_a - 2` (`dims_a > 1`), so both values of the pair,
                            // at `idx` and `idx + 1`, are at most sum_d (dims_d - 1) *
                            // strides_d: inside `values` (the caller's contract).
                            let raw = unsafe {
                                _mm512_i64gather_epi64::<4>(idx, values.as_ptr() as *const i64)
                            };
                            let low = _mm512_cvtepi64_epi32(raw);
                            let high = _mm512_cvtepi64_epi32(_mm512_srli_epi64::<32>(raw));
                            g[mask] = _mm512_cvtps_pd(_mm256_castsi256_ps(low));
                            g[mask | 1 << a] = _mm512_cvtps_pd(_mm256_castsi256_ps(high));
                        }
                        None => {
                            // SAFETY: every lane's index is at most sum_d (dims_d - 1) *
                            // strides_d, inside `values` (the caller's contract).
                            g[mask] = _mm512_cvtps_pd(unsafe {
                                _mm512_i64gather_ps::<4>(idx, values.as_ptr())
                            });
                        }
                    }
                }
                let mut v = zero;
                for (mask, &g) in g.iter().enumerate().take(1 << K) {
                    let mut w = one;
                    for (d, wt) in wt.iter().enumerate() {
                        w = _mm512_mul_pd(w, wt[mask >> d & 1]);
                    }
                    let x = _mm512_mul_pd(w, g);
                    let nonzero = _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(w, zero);
                    v = _mm512_mask_add_pd(v, nonzero, v, x);
                }
                let t = _mm512_mul_pd(_mm512_set1_pd(factor), v);
                acc = _mm512_add_pd(acc, _mm512_mul_pd(_mm512_set1_pd(weight), t));
            }
            let mut lanes = [0.0f64; 8];
            // SAFETY: `lanes` holds 8 f64.
            unsafe { _mm512_storeu_pd(lanes.as_mut_ptr(), acc) };
            out.extend_from_slice(&lanes[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_estimator(seed: u64, curves: usize) -> CurvesOc {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut e = CurvesOc {
            dims: vec![5],
            strides: vec![1],
            reach: vec![vec![1.0], vec![2.0], vec![3.0]],
            top: vec![1.0, 2.5, 4.0],
            curves: (0..curves)
                .map(|i| {
                    let wsum: Vec<f64> =
                        (0..3).map(|_| rng.gen_range(0..10) as f64 * 0.5).collect();
                    // As `features` computes it: the search prunes on it.
                    let z = wsum.iter().zip([1.0, 2.5, 4.0]).map(|(w, t)| w * t).sum();
                    Curve {
                        source: i % 7,
                        len: rng.gen_range(1..30),
                        wsum,
                        demand: vec![1.0],
                        z,
                        values: vec![0.0; 5],
                    }
                })
                .collect(),
            settings: CurvesSettings::default(),
            index: Default::default(),
        };
        e.curves
            .sort_by(|a, b| a.len.cmp(&b.len).then(a.z.total_cmp(&b.z)));
        e
    }

    /// The length-ordered search keeps exactly the neighbours of a scan of every curve
    /// (lowest distance, then lowest index), with and without an excluded plan.
    #[test]
    fn ordered_search_finds_the_brute_force_neighbours() {
        for seed in 0..20u64 {
            let e = random_estimator(seed, 300);
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
            for _ in 0..20 {
                let len = rng.gen_range(1..35);
                let groups = (0..3)
                    .map(|a| (a, 0.5 * rng.gen_range(1..4) as f64, rng.gen_range(0..6)))
                    .filter(|g| g.2 > 0)
                    .collect::<Vec<_>>();
                let s = PlanSummary { groups, len };
                let exclude = rng.gen_bool(0.5).then(|| rng.gen_range(0..7));
                let f = e.features(&s);
                let z = f.z.max(1e-12);
                let mut all: Vec<(f64, usize)> = e
                    .curves
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| Some(c.source) != exclude)
                    .map(|(i, c)| {
                        let mut d = 0.0;
                        for ((a, b), t) in f.wsum.iter().zip(&c.wsum).zip(&e.top) {
                            d += t * (a - b).abs();
                        }
                        (
                            d / z + 0.25 * (f.len as f64 - c.len as f64).abs() / f.len as f64,
                            i,
                        )
                    })
                    .collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let want: Vec<usize> = all.iter().take(NEIGHBOURS).map(|x| x.1).collect();
                let got: Vec<usize> = e
                    .query_excluding(&s, exclude)
                    .terms
                    .iter()
                    .map(|t| t.0)
                    .collect();
                assert_eq!(got, want, "seed {seed} len {len}");
                let wsum: f64 = e
                    .query_excluding(&s, exclude)
                    .terms
                    .iter()
                    .map(|t| t.1)
                    .sum();
                assert!((wsum - 1.0).abs() < 1e-9);
            }
        }
    }

    /// Local-linear weights sum to 1 and reproduce the query's composition and length
    /// (nearly, under a small ridge) when the neighbours span it.
    #[test]
    fn local_linear_weights_match_the_query_composition() {
        let mut e = random_estimator(3, 400);
        e.settings.ridge = 1e-9;
        e.settings.neighbours = 16;
        let s = PlanSummary {
            groups: vec![(0, 1.0, 3), (1, 1.5, 2), (2, 0.5, 4)],
            len: 9,
        };
        let q = e.query(&s);
        let f = e.features(&s);
        let total: f64 = q.terms.iter().map(|t| t.1).sum();
        assert!((total - 1.0).abs() < 1e-6);
        for a in 0..3 {
            let mean: f64 = q.terms.iter().map(|t| t.1 * e.curves[t.0].wsum[a]).sum();
            assert!(
                (mean - f.wsum[a]).abs() < 1e-3,
                "type {a}: {mean} vs {}",
                f.wsum[a]
            );
        }
        let len: f64 = q.terms.iter().map(|t| t.1 * e.curves[t.0].len as f64).sum();
        assert!((len - 9.0).abs() < 1e-3, "length {len}");
    }

    /// The per-axis form of a neighbour's read is the corner-by-corner sum bit for bit,
    /// on 1 to 4 resources (axes of one point included), demand ratios of 0, fractions,
    /// past the grid and infinite, and infinite curve values on corners of weight 0.
    #[test]
    fn term_value_is_the_corner_by_corner_sum() {
        fn check<const K: usize>(dims: &[usize], seed: u64) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut strides = vec![1usize; dims.len()];
            for d in 1..dims.len() {
                strides[d] = strides[d - 1] * dims[d - 1];
            }
            let n: usize = dims.iter().product();
            let mut e = random_estimator(seed, 4);
            e.dims = dims.to_vec();
            e.strides = strides;
            for c in &mut e.curves {
                c.values = (0..n)
                    .map(|_| match rng.gen_range(0..20) {
                        0 => f32::INFINITY,
                        1 => 0.0,
                        _ => rng.gen_range(-5.0f32..50.0),
                    })
                    .collect();
            }
            let ratios = [0.0, 0.37, 1.0, 1.5, 2.25, 7.0, f64::INFINITY];
            let q = CurvesQuery {
                est: &e,
                terms: (0..e.curves.len())
                    .map(|i| {
                        let mut sc = [0.0; 4];
                        for x in sc.iter_mut() {
                            *x = ratios[rng.gen_range(0..ratios.len())];
                        }
                        (i, 0.25, rng.gen_range(0.5..2.0), sc)
                    })
                    .collect(),
                values: e.curves.iter().map(|c| c.values.as_slice()).collect(),
            };
            let mut reads = 0;
            let mut points = Vec::new();
            for flat in 0..n {
                let mut r = [0usize; 4];
                let mut rest = flat;
                for (d, &m) in dims.iter().enumerate() {
                    r[d] = rest % m;
                    rest /= m;
                }
                points.push(r);
                for j in 0..q.terms.len() {
                    let want = q.term_value_reference::<K>(j, &r[..K]);
                    let got = q.term_value(j, &r[..K]);
                    assert_eq!(got.to_bits(), want.to_bits(), "dims {dims:?} r {r:?}");
                    reads += 1;
                }
                let mut mean = 0.0;
                for j in 0..q.terms.len() {
                    mean += q.terms[j].1 * q.term_value_reference::<K>(j, &r[..K]);
                }
                assert_eq!(q.value(&r[..K]).to_bits(), mean.to_bits());
            }
            assert!(reads > 0);
            // The batched read (8 points a vector where the processor allows), in
            // batches of every length around the vector width.
            for len in [1, 3, 8, 9, 17, points.len()] {
                for batch in points.chunks(len) {
                    let mut got = Vec::new();
                    q.values_into(batch, &mut got);
                    assert_eq!(got.len(), batch.len());
                    for (g, p) in got.iter().zip(batch) {
                        assert_eq!(
                            g.to_bits(),
                            q.value(&p[..K]).to_bits(),
                            "dims {dims:?} r {p:?}"
                        );
                    }
                }
            }
        }
        for seed in 0..6 {
            check::<1>(&[7], seed);
            check::<1>(&[1], seed);
            check::<2>(&[6, 5], seed);
            check::<2>(&[1, 4], seed);
            check::<3>(&[4, 3, 5], seed);
            check::<4>(&[3, 2, 4, 3], seed);
        }
    }
}
