//! Partially ordered plans: `[[plan]]` entries with `id` and `after`
//! (docs/mission-format.md, extensions). An entry may run once every entry it names
//! has run; the file order is always one legal order.

use serde::{Deserialize, Serialize};

/// Entries of a partially ordered plan (a bitmask of done entries). The exact solver
/// has its own, smaller, limit on the number of reachable sets of done entries.
pub const MAX_PARTIAL_PLAN: usize = 64;

/// The precedence constraints of a partially ordered plan (indexed like
/// [`super::Mission::plan`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanOrder {
    /// Per entry, the `id` the file gave it.
    pub ids: Vec<Option<String>>,
    /// Per entry, the earlier entries it must follow (sorted, no duplicates).
    pub after: Vec<Vec<usize>>,
}

impl PlanOrder {
    /// Bitmask of the predecessors of entry `i` (plans of at most 64 entries).
    pub fn pred_mask(&self, i: usize) -> u64 {
        self.after
            .get(i)
            .map_or(0, |p| p.iter().fold(0, |m, &k| m | (1u64 << k)))
    }

    /// Number of precedence edges.
    pub fn edges(&self) -> usize {
        self.after.iter().map(Vec::len).sum()
    }
}
