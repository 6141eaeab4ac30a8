//! Value rows held as runs of equal values along r, and backward induction on them
//! (one resource).
//!
//! A row `V_l(q, ·)` is piecewise constant in r wherever the rows it is summed from
//! are: a module's value changes only where one of its shifted sources changes, and
//! the best module only where one becomes admissible or better. At the end of a plan
//! `V*(n, ·)` is 0, so the last level of the last PRU is a handful of runs per row
//! (one per admission threshold), the level above a few hundred, and only near the
//! top do rows fill up. Summed run by run, such a row costs its runs times its taps
//! instead of its states times its taps, and never touches a dense array (Figure 2 at
//! unit 1: 10,001 states, rows of 6 to about 800 runs).
//!
//! Every run's value is the dense kernel's sum for each state of the run: the same
//! terms in the same order, fused the same way ([`super::kernel::fused`]), compared
//! with the same tie rule. So a level solved here has the dense path's values and
//! decisions bit for bit (`tests/solver_steps.rs` checks it), and a row that grows
//! past [`max_runs`] is abandoned for the dense path.

use super::runs::RowRuns;

/// A row of values over `start..ends.last()`: `vals[k]` on `ends[k - 1]..ends[k]`
/// (`start..ends[0]` for `k = 0`); adjacent runs have different values (bitwise).
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Steps {
    start: u32,
    ends: Vec<u32>,
    vals: Vec<f64>,
}

/// Most runs a row of `states` may have to be held as runs: past it the runs cost
/// about as much as the dense sum and the row is summed densely instead.
/// (A run costs a few cursor steps per term, tens of times a state's share of a
/// vector FMA: at `states / 16` Figure 2's unit-10 rows were slower as runs than
/// dense, at `/ 64` none of the sweep's units is.)
pub(super) fn max_runs(states: usize) -> usize {
    states / 64
}

/// Fewest states for which rows are tried as runs at all: below it the cap is under
/// 8 runs, fewer than the admission thresholds of a typical row, and the failed
/// attempts cost more than they save (Figure 2 at units 40 and 80, 251 and 126
/// states: 11-17 % slower with them).
pub(super) const MIN_STATES: usize = 512;

impl Steps {
    /// The runs of a dense row, `None` if there are more than `cap`.
    pub(super) fn of(row: &[f64], cap: usize) -> Option<Steps> {
        let mut s = Steps::default();
        let mut i = 0;
        while i < row.len() {
            let v = row[i].to_bits();
            let n = row[i..].iter().position(|x| x.to_bits() != v);
            i += n.unwrap_or(row.len() - i);
            s.ends.push(i as u32);
            s.vals.push(row[i - 1]);
            if s.ends.len() > cap {
                return None;
            }
        }
        Some(s)
    }

    pub(super) fn runs(&self) -> usize {
        self.ends.len()
    }

    /// Append the value `v` up to `end`, extending the last run if it has `v`.
    fn push(&mut self, end: u32, v: f64) {
        match (self.ends.last_mut(), self.vals.last()) {
            (Some(e), Some(x)) if x.to_bits() == v.to_bits() => *e = end,
            _ => {
                self.ends.push(end);
                self.vals.push(v);
            }
        }
    }

    /// Write the row densely into `out` (`out.len()` is the row's end).
    pub(super) fn write(&self, out: &mut [f64]) {
        let mut r = self.start as usize;
        for (&e, &v) in self.ends.iter().zip(&self.vals) {
            out[r..e as usize].fill(v);
            r = e as usize;
        }
    }
}

/// Reads `X(r - d)` as `r` increases.
#[derive(Clone)]
struct Cursor<'a> {
    x: &'a Steps,
    d: u32,
    k: usize,
}

impl<'a> Cursor<'a> {
    /// At `r` (`r - d` inside `x`).
    fn at(x: &'a Steps, d: u32, r: u32) -> Cursor<'a> {
        debug_assert!(r >= d && r - d >= x.start);
        let k = x.ends.partition_point(|&e| e + d <= r);
        Cursor { x, d, k }
    }

    fn value(&self) -> f64 {
        self.x.vals[self.k]
    }

    /// First `r` past the current run.
    fn change(&self) -> u32 {
        self.x.ends[self.k] + self.d
    }

    fn advance(&mut self, r: u32) {
        while self.k + 1 < self.x.ends.len() && self.x.ends[self.k] + self.d <= r {
            self.k += 1;
        }
    }
}

/// `p * v + a` as the dense kernel computes it.
#[inline(always)]
fn madd(fused: bool, p: f64, v: f64, a: f64) -> f64 {
    if fused {
        p.mul_add(v, a)
    } else {
        p * v + a
    }
}

/// `Y(r) = c + sum_k p_k X_k(r - d_k)` for `r in lo..end`, the terms added in order
/// (the kernel's sum); `None` past `cap` runs. Every `r - d_k` must lie inside `X_k`.
pub(super) fn sum(
    terms: &[(&Steps, u32, f64)],
    c: f64,
    lo: u32,
    end: u32,
    fused: bool,
    cap: usize,
) -> Option<Steps> {
    #[cfg(target_arch = "x86_64")]
    if fused && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has FMA (checked just above).
        return unsafe { sum_fma(terms, c, lo, end, cap) };
    }
    sum_generic(terms, c, lo, end, fused, cap)
}

/// [`sum`] compiled with FMA: `mul_add` is one instruction instead of a call to libm.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn sum_fma(
    terms: &[(&Steps, u32, f64)],
    c: f64,
    lo: u32,
    end: u32,
    cap: usize,
) -> Option<Steps> {
    sum_generic(terms, c, lo, end, true, cap)
}

#[inline(always)]
fn sum_generic(
    terms: &[(&Steps, u32, f64)],
    c: f64,
    lo: u32,
    end: u32,
    fused: bool,
    cap: usize,
) -> Option<Steps> {
    let mut cur: Vec<Cursor<'_>> = terms
        .iter()
        .map(|&(x, d, _)| Cursor::at(x, d, lo))
        .collect();
    // The row's runs, at most the terms' runs together (and the cap): room for them
    // at once, as growing by doubling means several reallocs per row, each a trip
    // through malloc's one arena lock while the other core does the same.
    let room = terms
        .iter()
        .map(|t| t.0.runs())
        .fold(1usize, usize::saturating_add)
        .min(cap.saturating_add(1))
        .min((end - lo) as usize);
    let mut y = Steps {
        start: lo,
        ends: Vec::with_capacity(room),
        vals: Vec::with_capacity(room),
    };
    let mut r = lo;
    while r < end {
        let mut acc = c;
        let mut next = end;
        for (cu, &(_, _, p)) in cur.iter().zip(terms) {
            acc = madd(fused, p, cu.value(), acc);
            next = next.min(cu.change());
        }
        y.push(next, acc);
        if y.runs() > cap {
            return None;
        }
        r = next;
        cur.iter_mut().for_each(|cu| cu.advance(r));
    }
    Some(y)
}

/// `out[r] = sum_k a_k X_k(r)` over the whole row (the kernel's mixed row of a
/// factored module, `solve::factor`): [`sum`] from 0 with no shift and no cap,
/// written out densely.
pub(super) fn mix_into(terms: &[(&Steps, f64)], fused: bool, out: &mut [f64]) {
    let terms: Vec<(&Steps, u32, f64)> = terms.iter().map(|&(x, a)| (x, 0, a)).collect();
    sum(&terms, 0.0, 0, out.len() as u32, fused, usize::MAX)
        .expect("no cap")
        .write(out);
}

/// The best module at every `r` of a row: skip is `skip(r) + skip_c` and always
/// admissible; `mods[j - 1]` is module `j`'s value from its start on (`None`: never
/// admissible). A module replaces the incumbent only if better by more than `tol`,
/// in index order, as in the dense kernel. `None` past `cap` runs.
pub(super) fn best(
    skip: &Steps,
    skip_c: Option<f64>,
    mods: &[Option<Steps>],
    tol: f64,
    cap: usize,
) -> Option<(Steps, RowRuns)> {
    let end = *skip.ends.last().expect("a row has a run");
    let mut sk = Cursor::at(skip, 0, 0);
    let mut cur: Vec<Option<Cursor<'_>>> = vec![None; mods.len()];
    let mut values = Steps::default();
    let mut decisions = RowRuns::default();
    let mut r = 0;
    while r < end {
        let mut next = sk.change().min(end);
        let mut best = match skip_c {
            Some(k) => sk.value() + k,
            None => sk.value(),
        };
        let mut arg = 0u8;
        for (j, (m, cu)) in mods.iter().zip(cur.iter_mut()).enumerate() {
            let Some(m) = m else { continue };
            if m.start > r {
                next = next.min(m.start);
                continue;
            }
            let cu = cu.get_or_insert_with(|| Cursor::at(m, 0, r));
            next = next.min(cu.change());
            let v = cu.value();
            if v > best + tol {
                best = v;
                // Module indices are below 256.
                arg = (j + 1) as u8;
            }
        }
        values.push(next, best);
        decisions.push(next, arg);
        if values.runs() > cap {
            return None;
        }
        r = next;
        sk.advance(r);
        cur.iter_mut().flatten().for_each(|cu| cu.advance(r));
    }
    Some((values, decisions))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dense(s: &Steps, n: usize) -> Vec<f64> {
        let mut out = vec![f64::NAN; n];
        s.write(&mut out);
        out
    }

    #[test]
    fn runs_round_trip_and_cap() {
        let row = [1.0, 1.0, 2.0, 2.0, 2.0, 0.5, 1.0];
        let s = Steps::of(&row, 10).expect("4 runs");
        assert_eq!(s.runs(), 4);
        assert_eq!(dense(&s, row.len()), row);
        assert!(Steps::of(&row, 3).is_none());
    }

    #[test]
    fn sum_matches_the_plain_sum_state_by_state() {
        let a: Vec<f64> = (0..40).map(|r| (r / 7) as f64 * 0.3).collect();
        let b: Vec<f64> = (0..40).map(|r| (r / 5 % 3) as f64 * 1.7).collect();
        let (sa, sb) = (Steps::of(&a, 40).unwrap(), Steps::of(&b, 40).unwrap());
        let terms = [(&sa, 3, 0.25), (&sb, 0, 0.5), (&sa, 9, 0.125)];
        for fused in [true, false] {
            let y = sum(&terms, 0.1, 9, 40, fused, 40).expect("under the cap");
            let got = dense(&y, 40);
            for r in 9..40 {
                let mut acc = 0.1;
                for &(x, d, p) in &[(&a, 3, 0.25), (&b, 0, 0.5), (&a, 9, 0.125)] {
                    acc = madd(fused, p, x[r - d], acc);
                }
                assert_eq!(got[r].to_bits(), acc.to_bits(), "r = {r}");
            }
        }
    }

    #[test]
    fn best_takes_the_lowest_index_on_ties() {
        let skip = Steps::of(&[1.0; 10], 10).unwrap();
        let m1 = sum(&[(&skip, 0, 2.0)], 0.0, 4, 10, true, 10);
        let m2 = sum(&[(&skip, 0, 2.0)], 0.0, 2, 10, true, 10);
        let (v, d) = best(&skip, None, &[m1, m2, None], 0.0, 10).unwrap();
        assert_eq!(
            dense(&v, 10),
            [1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]
        );
        let mut pol = [9u8; 10];
        d.write(&mut pol);
        // Module 2 alone from 2 on; from 4 on module 1 ties with it and, compared
        // first, keeps its place.
        assert_eq!(pol, [0, 0, 2, 2, 1, 1, 1, 1, 1, 1]);
    }
}
