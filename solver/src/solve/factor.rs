//! Branches whose outcome probabilities factor into a quality part and a cost part,
//! `P(q', d) = a(q') b(d)`: the output quality and the resources used are
//! independent, as in the paper's model of a module (a quality distribution and a
//! duration distribution). A module's sum over its outcomes then splits in two:
//!
//! `sum_(q', d) P(q', d) V(q', r - d) = sum_d b(d) M(r - d)`, `M = sum_q' a(q') V(q', ·)`
//!
//! that is `|Q'|` multiply-adds per state to mix the rows once, plus `|D|` per
//! admissible state, instead of `|Q'| x |D|` (Figure 2: 6 + 5 instead of 30). The
//! factors are the row and column sums of the probability table; a branch is factored
//! only if they reproduce every probability to within [`ULPS`] units in the last
//! place, so the sums agree with the plain ones to rounding (~1e-15 relative; the
//! brute-force and Monte-Carlo tests check values to 1e-9).

use rover_model::Grid;

use crate::pru::Branch;

/// How far (relative, in units of `f64::EPSILON`) `a(q') b(d)` may be from a given
/// probability: three sums of up to a few dozen terms each round by a few units.
const ULPS: f64 = 16.0;

/// Probability tables up to this many entries are factored on the stack.
const SMALL_TABLE: usize = 64;

/// The two factors of a branch: `(q_out, a)` and `(flat cost offset, b)`, each in the
/// order of first appearance among the outcomes.
#[derive(Debug, Clone, PartialEq)]
pub struct Factors {
    pub qualities: Vec<(usize, f64)>,
    pub costs: Vec<(usize, f64)>,
}

impl Factors {
    /// Multiply-adds of the factored sum on `grid`: the rows are mixed over every
    /// state, the mixed row is shifted over the admissible ones.
    pub fn fmas(&self, states: u64, admissible: u64) -> u64 {
        self.qualities.len() as u64 * states + self.costs.len() as u64 * admissible
    }
}

/// The factors of `branch` if the factored sum does fewer multiply-adds on `grid` than
/// the plain one (`outcomes x admissible states`): what discretisation keeps in
/// [`Branch::factors`] for the solver.
pub fn factored(branch: &Branch, grid: &Grid) -> Option<Factors> {
    let f = factor(branch)?;
    let adm = admissible(branch, grid);
    let plain = branch.outcomes.len() as u64 * adm;
    (f.fmas(grid.len() as u64, adm) < plain).then_some(f)
}

/// States of `grid` where `branch` is admissible (a box: `worst[k] <= r[k]`).
pub fn admissible(branch: &Branch, grid: &Grid) -> u64 {
    grid.dims
        .iter()
        .zip(&branch.worst)
        .map(|(&d, &w)| d.saturating_sub(w) as u64)
        .product()
}

/// The factors of `branch`, if its outcomes are a full `Q' x D` table (each output
/// quality with each cost exactly once) of rank one to rounding.
pub fn factor(branch: &Branch) -> Option<Factors> {
    // Two allocations, the two factors (and the table if it is big): discretisation
    // factors every branch on both cores, and every malloc beyond the thread cache
    // takes the one arena's lock (see `rover_model::heap`).
    let n = branch.outcomes.len();
    // A module's distributions have a few entries each (Figure 2: 6 and 5).
    let mut qualities: Vec<(usize, f64)> = Vec::with_capacity(8);
    let mut costs: Vec<(usize, f64)> = Vec::with_capacity(8);
    for o in &branch.outcomes {
        push_new(&mut qualities, o.q_out);
        push_new(&mut costs, o.offset);
    }
    let (nq, nd) = (qualities.len(), costs.len());
    if nq < 2 || nd < 2 || nq * nd != n {
        return None;
    }
    // The table on the stack when it is small (Figure 2: 30 entries): no malloc and
    // free per branch on the one arena's lock.
    let (mut small, mut big);
    let p: &mut [f64] = if n <= SMALL_TABLE {
        small = [f64::NAN; SMALL_TABLE];
        &mut small[..n]
    } else {
        big = vec![f64::NAN; n];
        &mut big
    };
    let at = |v: &[(usize, f64)], x: usize| v.iter().position(|&(y, _)| y == x);
    for o in &branch.outcomes {
        // Both were pushed in the first pass.
        let (i, j) = (at(&qualities, o.q_out)?, at(&costs, o.offset)?);
        let slot = &mut p[i * nd + j];
        if !slot.is_nan() || o.p.is_nan() || o.p < 0.0 {
            return None; // a pair given twice (or a NaN)
        }
        *slot = o.p;
    }
    let total: f64 = p.iter().sum();
    if total.is_nan() || total <= 0.0 {
        return None;
    }
    for (row, (_, a)) in p.chunks_exact(nd).zip(&mut qualities) {
        *a = row.iter().sum();
    }
    for (j, (_, b)) in costs.iter_mut().enumerate() {
        *b = (0..nq).map(|i| p[i * nd + j]).sum::<f64>() / total;
    }
    for (i, &(_, a)) in qualities.iter().enumerate() {
        for (j, &(_, b)) in costs.iter().enumerate() {
            let pij = p[i * nd + j];
            if (a * b - pij).abs() > ULPS * f64::EPSILON * pij {
                return None;
            }
        }
    }
    Some(Factors { qualities, costs })
}

/// Push an entry for `x` (with a zero factor) unless `v` has one.
fn push_new(v: &mut Vec<(usize, f64)>, x: usize) {
    if !v.iter().any(|&(y, _)| y == x) {
        v.push((x, 0.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pru::{Cost, PruOutcome};

    fn branch(rows: &[(usize, usize, f64)]) -> Branch {
        Branch {
            outcomes: rows
                .iter()
                .map(|&(q_out, offset, p)| PruOutcome {
                    q_out,
                    p,
                    cost: Cost::new(&[offset]).expect("one resource"),
                    offset,
                })
                .collect(),
            worst: Cost::new(&[rows.iter().map(|r| r.1).max().unwrap_or(0)]).unwrap(),
            factors: None,
        }
    }

    #[test]
    fn independent_quality_and_cost_factor() {
        let (qa, db) = ([(3, 0.2), (5, 0.5), (9, 0.3)], [(10, 0.25), (20, 0.75)]);
        let rows: Vec<_> = qa
            .iter()
            .flat_map(|&(q, a)| db.iter().map(move |&(d, b)| (q, d, a * b)))
            .collect();
        let f = factor(&branch(&rows)).expect("rank one");
        for ((q, a), (q0, a0)) in f.qualities.iter().zip(&qa) {
            assert_eq!(q, q0);
            assert!((a - a0).abs() < 1e-15);
        }
        for ((d, b), (d0, b0)) in f.costs.iter().zip(&db) {
            assert_eq!(d, d0);
            assert!((b - b0).abs() < 1e-15);
        }
        assert_eq!(f.fmas(100, 50), 3 * 100 + 2 * 50);
    }

    #[test]
    fn dependent_or_incomplete_tables_do_not() {
        // Quality 1 comes with cost 10 more often than with cost 20.
        assert!(factor(&branch(&[
            (1, 10, 0.4),
            (1, 20, 0.1),
            (2, 10, 0.1),
            (2, 20, 0.4)
        ]))
        .is_none());
        // A missing pair.
        assert!(factor(&branch(&[(1, 10, 0.3), (1, 20, 0.3), (2, 10, 0.4)])).is_none());
        // A pair given twice.
        assert!(factor(&branch(&[
            (1, 10, 0.25),
            (1, 10, 0.25),
            (2, 20, 0.25),
            (2, 20, 0.25)
        ]))
        .is_none());
        // One quality or one cost: nothing to split.
        assert!(factor(&branch(&[(1, 10, 0.5), (1, 20, 0.5)])).is_none());
    }
}
