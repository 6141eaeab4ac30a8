//! Cross-entry rules of docs/mission-format.md that need more than one value at a time:
//! descriptor coverage and probability sums per input quality, and duplicate names.
//! Also [`warnings`]: things that are legal but probably not what the author meant.

use super::{Mission, QualityRange};

/// Tolerance on the sum of probabilities of the rows applying to one input quality.
pub const PROBABILITY_TOLERANCE: f64 = 1e-9;

/// A descriptor problem for a run of input qualities `lo..=hi`.
#[derive(Debug, Clone, PartialEq)]
pub struct CoverageProblem {
    pub lo: usize,
    pub hi: usize,
    pub message: String,
}

impl CoverageProblem {
    /// `input quality 3` or `input quality 2..=5`.
    pub fn entry(&self) -> String {
        if self.lo == self.hi {
            format!("input quality {}", self.lo)
        } else {
            format!("input quality {}..={}", self.lo, self.hi)
        }
    }
}

/// Check that for every input quality in `0..quality_levels` the applicable rows
/// (`(from, p)`) sum to 1 within [`PROBABILITY_TOLERANCE`]. Consecutive input
/// qualities with the same problem are reported once, as a range.
pub fn coverage(
    rows: impl IntoIterator<Item = (QualityRange, f64)>,
    quality_levels: usize,
) -> Vec<CoverageProblem> {
    coverage_of(rows, quality_levels, "outcome")
}

/// [`coverage`] of one of a module's row lists, `row` naming its rows in the messages
/// (`outcome`, or `quality` and `consumption` for the factored form: each list's
/// applicable rows sum to 1 on its own).
pub fn coverage_of(
    rows: impl IntoIterator<Item = (QualityRange, f64)>,
    quality_levels: usize,
    row: &str,
) -> Vec<CoverageProblem> {
    let mut sums = Sums::new(quality_levels);
    for (from, p) in rows {
        sums.add(from, p);
    }
    problems(&sums.per_q, row)
}

/// The per-input-quality sums behind [`coverage`].
struct Sums {
    /// (number of applicable rows, sum of their `p`) per input quality.
    per_q: Vec<(usize, f64)>,
}

impl Sums {
    fn new(quality_levels: usize) -> Sums {
        Sums {
            per_q: vec![(0, 0.0); quality_levels],
        }
    }

    /// Add a row to the qualities it covers. Rows added in row order give every sum
    /// the same sequence of f64 additions as filtering the rows per quality, at the
    /// cost of the rows' range lengths rather than rows x quality levels.
    fn add(&mut self, from: QualityRange, p: f64) {
        let hi = from.hi.min(self.per_q.len().saturating_sub(1));
        // `lo..=hi` is empty (or not a range: `None`) when `lo > hi`.
        for slot in self.per_q.get_mut(from.lo..=hi).unwrap_or_default() {
            slot.0 += 1;
            slot.1 += p;
        }
    }
}

/// A quality no row applies to, or whose rows' probabilities do not sum to 1.
fn bad_sum(&(n, s): &(usize, f64)) -> bool {
    n == 0 || (s - 1.0).abs() > PROBABILITY_TOLERANCE
}

fn problems(per_q: &[(usize, f64)], row: &str) -> Vec<CoverageProblem> {
    let mut out: Vec<CoverageProblem> = Vec::new();
    let mut q = 0;
    while q < per_q.len() {
        if !bad_sum(&per_q[q]) {
            q += 1;
            continue;
        }
        let (n, s) = per_q[q];
        let mut hi = q;
        while hi + 1 < per_q.len() {
            let (n2, s2) = per_q[hi + 1];
            if (n == 0 && n2 == 0) || (n > 0 && n2 > 0 && s2.to_bits() == s.to_bits()) {
                hi += 1;
            } else {
                break;
            }
        }
        let message = if n == 0 {
            format!(
                "no {row} row applies (every input quality needs rows whose `from` covers it; \
                 add rows or widen a `from` range)"
            )
        } else {
            format!(
                "the probabilities `p` of the {n} applicable {row} row(s) sum to {s}, not 1 \
                 (tolerance {PROBABILITY_TOLERANCE:e})"
            )
        };
        out.push(CoverageProblem { lo: q, hi, message });
        q = hi + 1;
    }
    out
}

/// For each name that repeats an earlier one: `(index, index of the first)`.
pub fn duplicates(names: &[&str]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, n) in names.iter().enumerate() {
        if let Some(first) = names[..i].iter().position(|m| m == n) {
            out.push((i, first));
        }
    }
    out
}

/// Number of points of the resource grid (`Π floor(initial/step)+1`), or `None` if it
/// does not fit in a `usize`.
pub fn grid_points(initial_and_step: impl IntoIterator<Item = (u64, u64)>) -> Option<usize> {
    initial_and_step
        .into_iter()
        .try_fold(1usize, |acc, (initial, step)| {
            let dim = usize::try_from(initial.checked_div(step)?)
                .ok()?
                .checked_add(1)?;
            acc.checked_mul(dim)
        })
}

/// Legal but suspicious features of a valid mission, one readable line each
/// (printed by `rover check`; they do not make the file invalid).
pub fn warnings(mission: &Mission) -> Vec<String> {
    let mut out = Vec::new();
    for (a, act) in mission.activities.iter().enumerate() {
        if !mission.plan.iter().any(|p| p.activity == a) {
            out.push(format!("activity {:?}: not used by the plan", act.name));
        }
        for lvl in &act.levels {
            if lvl.modules.is_empty() {
                out.push(format!(
                    "activity {:?} / level {:?}: no modules, only the implicit skip (its output quality is always 0)",
                    act.name, lvl.name
                ));
            }
            for m in &lvl.modules {
                if m.name == "skip" {
                    out.push(format!(
                        "activity {:?} / level {:?}: a declared module is called \"skip\", like the implicit skip module (index 0); rename it to avoid confusion",
                        act.name, lvl.name
                    ));
                }
                let never_fits = m.outcomes.iter().any(|o| {
                    o.use_
                        .iter()
                        .zip(&mission.resources)
                        .any(|(&u, r)| u > r.initial)
                });
                if never_fits {
                    out.push(format!(
                        "activity {:?} / level {:?} / module {:?}: some outcome row uses more than the whole allocation, so the module is never admissible for the input qualities it applies to",
                        act.name, lvl.name, m.name
                    ));
                }
            }
        }
    }
    for (i, p) in mission.plan.iter().enumerate() {
        if p.weight == 0.0 {
            out.push(format!("plan entry {}: weight 0 earns nothing", i + 1));
        }
    }
    out
}
