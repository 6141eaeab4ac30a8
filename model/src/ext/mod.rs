//! Extensions of the base model (issue 8), kept beside [`Mission`] rather than inside
//! it so that the base types (built as struct literals all over the tree) do not change
//! and a base-model tool can never silently ignore an extension.
//!
//! The keys, all optional, are read from the same mission file by
//! [`crate::mission::load_extended`]; the plain [`crate::mission::load`] refuses a file
//! that uses any of them (one problem per key). A file without extension keys means
//! exactly what DESIGN section 2 says; [`Extensions::none`] is its neutral extension.
//!
//! - `[[resource]] capacity = N` (base units, `N >= initial`): the resource is
//!   **renewable** up to `N`. Without `capacity` the resource is non-renewable and its
//!   capacity is its `initial`. The compiler's grid spans `0..=floor(capacity/step)`;
//!   the start is still `floor(initial/step)`.
//! - outcome row `renew = [n_1, .., n_k]` (base units, one per resource): when the row
//!   happens, the resources become `min(r - use + renew, capacity)` (use first — it must
//!   fit, renew afterwards). Renewing a resource that has no `capacity` is an error.
//!   On the grid a renewal is worth `floor(renew/step)` (a use costs `ceil(use/step)`),
//!   so a coarse policy never counts on more than it gets and never overdraws.
//! - level `abort = true`: every declared module of the level may start whatever the
//!   resources (the worst-case admission of DESIGN section 2 is waived for this level
//!   only). When the drawn row's `use` does not fit (some resource would go negative)
//!   the module is **aborted**: every resource loses `min(use, what is left)` (so the
//!   exhausted ones go to 0 and the others are consumed as the row says), its `renew`
//!   does not happen, and the level's output quality is 0. On the grid "fits" means
//!   `ceil(use/step) <= r` (exact with `step = 1`, pessimistic on coarser grids).
//! - level `retries = K` (0..=[`MAX_RETRIES`], default 0): when a declared module's
//!   output quality is 0 (failure, aborts included) the controller may attempt the level
//!   again, with any module, from the same input quality, up to `K` more times; the MDP
//!   state carries the attempt number. Choosing skip always ends the level.

pub mod parse;

use crate::mission::Mission;

/// Bound on `retries` per level: the state space grows with `K + 1`.
pub const MAX_RETRIES: u32 = 16;

/// Extension data of one mission, indexed like the [`Mission`] it was parsed with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Extensions {
    /// Capacity per resource in base units (`== initial` when not renewable).
    pub capacity: Vec<u64>,
    /// Whether the file gave the resource a `capacity` (only those may be renewed).
    pub renewable: Vec<bool>,
    /// Per activity type, per level.
    pub activities: Vec<Vec<LevelExt>>,
}

/// Extension keys of one level.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct LevelExt {
    pub abort: bool,
    pub retries: u32,
    /// Per declared module (index `j - 1`), per outcome row (in file order), the
    /// renewal per resource in base units; all zeros when the row has no `renew`.
    pub renew: Vec<Vec<Vec<u64>>>,
}

impl Extensions {
    /// The neutral extension of `mission`: nothing renewable, no abort, no retries.
    pub fn none(mission: &Mission) -> Extensions {
        let nres = mission.resources.len();
        Extensions {
            capacity: mission.initial(),
            renewable: vec![false; nres],
            activities: mission
                .activities
                .iter()
                .map(|a| {
                    a.levels
                        .iter()
                        .map(|l| LevelExt {
                            abort: false,
                            retries: 0,
                            renew: l
                                .modules
                                .iter()
                                .map(|m| vec![vec![0; nres]; m.outcomes.len()])
                                .collect(),
                        })
                        .collect()
                })
                .collect(),
        }
    }

    /// True when nothing is extended: the mission means exactly its base model.
    pub fn is_none(&self) -> bool {
        self.keys_used().is_empty()
    }

    /// Names of the extensions in use (for reports): `renewable`, `abort`, `retries`.
    pub fn keys_used(&self) -> Vec<&'static str> {
        let levels = || self.activities.iter().flatten();
        let mut out = Vec::new();
        let renews = levels()
            .flat_map(|l| l.renew.iter().flatten())
            .any(|row| row.iter().any(|&n| n > 0));
        if self.renewable.iter().any(|&r| r) || renews {
            out.push("renewable");
        }
        if levels().any(|l| l.abort) {
            out.push("abort");
        }
        if levels().any(|l| l.retries > 0) {
            out.push("retries");
        }
        out
    }

    /// Renewal of row `row` of declared module `j` (1-based; 0 = skip renews nothing).
    /// Out-of-range indices give `None`.
    pub fn renew(&self, activity: usize, level: usize, j: usize, row: usize) -> Option<&[u64]> {
        let l = self.activities.get(activity)?.get(level)?;
        l.renew
            .get(j.checked_sub(1)?)?
            .get(row)
            .map(|v| v.as_slice())
    }

    /// The extension keys of one level (neutral when out of range).
    pub fn level(&self, activity: usize, level: usize) -> LevelExt {
        self.activities
            .get(activity)
            .and_then(|a| a.get(level))
            .cloned()
            .unwrap_or_default()
    }

    /// Does this extension fit `mission` (same resource count and descriptor shape)?
    /// True for everything [`crate::mission::load_extended`] returns.
    pub fn fits(&self, mission: &Mission) -> bool {
        let nres = mission.resources.len();
        self.capacity.len() == nres
            && self.renewable.len() == nres
            && self
                .capacity
                .iter()
                .zip(&mission.resources)
                .all(|(&c, r)| c >= r.initial)
            && self.activities.len() == mission.activities.len()
            && self
                .activities
                .iter()
                .zip(&mission.activities)
                .all(|(la, a)| {
                    la.len() == a.levels.len()
                        && la.iter().zip(&a.levels).all(|(le, l)| {
                            le.retries <= MAX_RETRIES
                                && le.renew.len() == l.modules.len()
                                && le.renew.iter().zip(&l.modules).all(|(rows, m)| {
                                    rows.len() == m.outcomes.len()
                                        && rows.iter().all(|v| v.len() == nres)
                                })
                        })
                })
    }
}
