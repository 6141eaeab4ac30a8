//! The Lagrangian estimator against exact values and its own bounds.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The plain coordinate search the fast one must reproduce bit for bit (the code
/// before the speed-up, with `exp` at every point and no skipping).
mod reference {
    use super::super::*;

    type G = (usize, f64, i64);

    fn shifts(e: &LagrangeOc, s: &PlanSummary) -> Vec<G> {
        s.groups
            .iter()
            .map(|&(a, w, c)| {
                let shift = (w.max(1e-12).ln() / e.ln_rho).round() as i64;
                (a, w * c as f64, shift)
            })
            .collect()
    }

    fn dual(e: &LagrangeOc, groups: &[G], j: &[i64], r: &[usize]) -> f64 {
        let m = e.m as i64;
        let mut d = 0.0;
        for (jk, &rk) in j.iter().zip(r) {
            d += e.mu_min * (e.ln_rho * *jk as f64).exp() * rk as f64;
        }
        for &(a, wc, s) in groups {
            let mut idx = 0usize;
            for (jk, st) in j.iter().zip(&e.strides) {
                idx += (jk - s).clamp(0, m - 1) as usize * st;
            }
            d += wc * e.h[a][idx];
        }
        d
    }

    fn bounds(e: &LagrangeOc, groups: &[G]) -> (i64, i64) {
        let lo = groups.iter().map(|g| g.2).min().unwrap_or(0);
        let hi = groups.iter().map(|g| g.2).max().unwrap_or(0) + e.m as i64 - 1;
        (lo, hi)
    }

    fn minimise(e: &LagrangeOc, groups: &[G], j: &mut [i64], r: &[usize], wide: bool) -> f64 {
        let (lo0, hi0) = bounds(e, groups);
        let mut best = dual(e, groups, j, r);
        for sweep in 0..8 {
            let before = best;
            for d in 0..e.k {
                if wide {
                    let (mut lo, mut hi) = (lo0, hi0);
                    while hi - lo > 2 {
                        let m1 = lo + (hi - lo) / 3;
                        let m2 = hi - (hi - lo) / 3;
                        j[d] = m1;
                        let f1 = dual(e, groups, j, r);
                        j[d] = m2;
                        let f2 = dual(e, groups, j, r);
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
                        let f = dual(e, groups, j, r);
                        if f < val {
                            val = f;
                            arg = c;
                        }
                    }
                    j[d] = arg;
                    best = best.min(val);
                } else {
                    for dir in [-1i64, 1] {
                        loop {
                            let c = j[d] + dir;
                            if c < lo0 || c > hi0 {
                                break;
                            }
                            j[d] = c;
                            let f = dual(e, groups, j, r);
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
            if best >= before - 1e-12 * before.abs().max(1.0) && sweep > 0 {
                break;
            }
        }
        best
    }

    fn start(e: &LagrangeOc, groups: &[G]) -> Vec<i64> {
        let (lo, hi) = bounds(e, groups);
        vec![(lo + hi) / 2; e.k]
    }

    pub fn value_to_go(e: &LagrangeOc, s: &PlanSummary, r: &[usize]) -> f64 {
        if s.len == 0 {
            return 0.0;
        }
        let groups = shifts(e, s);
        let mut j = start(e, &groups);
        minimise(e, &groups, &mut j, r, true)
    }

    pub fn shadow_prices(e: &LagrangeOc, s: &PlanSummary, r: &[usize]) -> Vec<f64> {
        let groups = shifts(e, s);
        let mut j = start(e, &groups);
        minimise(e, &groups, &mut j, r, true);
        j.iter()
            .map(|&x| e.mu_min * (e.ln_rho * x as f64).exp())
            .collect()
    }

    pub fn probe_values(
        e: &LagrangeOc,
        s: &PlanSummary,
        r_now: &[usize],
        probes: &[Vec<usize>],
        out: &mut [f64],
    ) -> f64 {
        let groups = shifts(e, s);
        let mut j0 = start(e, &groups);
        let v0 = minimise(e, &groups, &mut j0, r_now, true);
        for (o, d) in out.iter_mut().zip(probes) {
            let pt: Vec<usize> = r_now
                .iter()
                .zip(d)
                .map(|(&x, &y)| x.saturating_sub(y))
                .collect();
            let mut j = j0.clone();
            *o = minimise(e, &groups, &mut j, &pt, false);
        }
        v0
    }
}

/// An estimator over `k` resources of `dims` grid points each, for `types` types
/// whose value curves are random but increasing, tabulated exactly as `build` does
/// (the conjugate over the curve's points), so the dual has its real shape.
fn random_estimator(rng: &mut ChaCha8Rng, k: usize, dims: usize, types: usize) -> LagrangeOc {
    let m = [0usize, 160, 64, 36, 18][k];
    let points: Vec<Vec<(Vec<usize>, f64)>> = (0..types)
        .map(|_| {
            (0..rng.gen_range(1..12))
                .map(|_| {
                    let x: Vec<usize> = (0..k).map(|_| rng.gen_range(0..dims)).collect();
                    let v = x.iter().sum::<usize>() as f64 * rng.gen_range(0.1..2.0)
                        + rng.gen_range(0.0..1.0);
                    (x, v)
                })
                .collect()
        })
        .collect();
    let vmax = points.iter().flatten().map(|p| p.1).fold(0.0f64, f64::max);
    let mu_min = 2.0 * vmax / RANGE;
    let ln_rho = RANGE.ln() / (m as f64 - 1.0);
    let mut strides = vec![1usize; k];
    for i in (0..k - 1).rev() {
        strides[i] = strides[i + 1] * m;
    }
    let h = points
        .iter()
        .map(|pts| {
            (0..m.pow(k as u32))
                .map(|c| {
                    pts.iter()
                        .map(|(x, v)| {
                            v - (0..k)
                                .map(|d| {
                                    let jd = ((c / strides[d]) % m) as f64;
                                    x[d] as f64 * mu_min * (ln_rho * jd).exp()
                                })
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

fn random_plan(rng: &mut ChaCha8Rng, types: usize) -> PlanSummary {
    let weights = [0.5, 1.0, 1.5, 2.0, 3.0, 1e-9, 1e9, 1e30];
    let groups: Vec<(usize, f64, usize)> = (0..rng.gen_range(1..20))
        .map(|_| {
            // Mostly ordinary weights; now and then one far outside the `mu` table.
            let n = if rng.gen_bool(0.1) { 8 } else { 5 };
            let w = weights[rng.gen_range(0..n)];
            (rng.gen_range(0..types), w, rng.gen_range(1..6))
        })
        .collect();
    let len = groups.iter().map(|g| g.2).sum();
    PlanSummary { groups, len }
}

/// The fast search returns exactly (bit for bit) the values, probe values and
/// shadow prices of the plain search, on 1 to 3 resources and weights inside and
/// outside the tabulated range of prices.
#[test]
fn fast_search_is_bit_identical_to_the_plain_one() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for k in 1..=3 {
        for _ in 0..4 {
            let dims = rng.gen_range(3..30);
            let types = rng.gen_range(1..5);
            let e = random_estimator(&mut rng, k, dims, types);
            let e2 = e.clone();
            for _ in 0..40 {
                let s = random_plan(&mut rng, types);
                let r: Vec<usize> = (0..k).map(|_| rng.gen_range(0..dims)).collect();
                let probes: Vec<Vec<usize>> = (0..4)
                    .map(|_| (0..k).map(|_| rng.gen_range(0..dims)).collect())
                    .collect();
                let want = reference::value_to_go(&e, &s, &r);
                assert_eq!(e.value_to_go(&s, &r).to_bits(), want.to_bits());
                assert_eq!(e2.value_to_go(&s, &r).to_bits(), want.to_bits());
                let got_p = e.shadow_prices(&s, &r);
                let want_p = reference::shadow_prices(&e, &s, &r);
                assert_eq!(
                    got_p.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    want_p.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
                );
                let (mut got, mut want_o) = (vec![0.0; 4], vec![0.0; 4]);
                let v = e.probe_values(&s, &r, &probes, &mut got);
                let wv = reference::probe_values(&e, &s, &r, &probes, &mut want_o);
                assert_eq!(v.to_bits(), wv.to_bits());
                assert_eq!(
                    got.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                    want_o.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
                );
            }
        }
    }
}

/// A store round trip keeps the values (the price table is rebuilt, not stored).
#[test]
fn deserialised_estimator_gives_the_same_values() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let e = random_estimator(&mut rng, 2, 12, 3);
    let s = random_plan(&mut rng, 3);
    let want = e.value_to_go(&s, &[7, 3]);
    let bytes = postcard::to_allocvec(&e).unwrap();
    let back: LagrangeOc = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(back.value_to_go(&s, &[7, 3]).to_bits(), want.to_bits());
    assert_eq!(postcard::to_allocvec(&back).unwrap(), bytes);
}
