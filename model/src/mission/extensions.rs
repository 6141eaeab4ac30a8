//! The extensions of the base model: optional parts of a [`Mission`]
//! ([`Mission::extensions`], `None` for a file that uses none).
//!
//! The keys, all optional, are read from the mission file by the one loader
//! ([`crate::mission::load`]). A file without extension keys means exactly what
//! docs/mission-format.md says; [`Extensions::none`] is its neutral extension. A tool
//! that runs only the base model refuses a mission with extensions
//! ([`Mission::is_extended`]) rather than ignore them.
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
//!   resources (the worst-case admission of docs/mission-format.md is waived for this level
//!   only). When the drawn row's `use` does not fit (some resource would go negative)
//!   the module is **aborted**: every resource loses `min(use, what is left)` (so the
//!   exhausted ones go to 0 and the others are consumed as the row says), its `renew`
//!   does not happen, and the level's output quality is 0. On the grid "fits" means
//!   `ceil(use/step) <= r` (exact with `step = 1`, pessimistic on coarser grids).
//! - level `retries = K` (0..=[`MAX_RETRIES`], default 0): when a declared module's
//!   output quality is 0 (failure, aborts included) the controller may attempt the level
//!   again, with any module, from the same input quality, up to `K` more times; the MDP
//!   state carries the attempt number. Choosing skip always ends the level.
//! - level `retries = "unbounded"`: the same without a bound ([`LevelExt::unbounded`]):
//!   an infinite-horizon problem per level, solved as a fixed point (the attempt number
//!   is not part of the state). An attempt that would come back to the very same state
//!   with probability 1 (every applicable row fails and costs nothing on the grid) can
//!   never make progress and is not admissible there. See `rover_solver::extended` for the
//!   method and its tolerance.
//! - level `after = ["name", ..]` / `after_any = ["name", ..]` (**task graph**): an
//!   activity in which any level has one of these keys is a task graph (a DAG) instead
//!   of a sequence ([`TaskGraph`]). A level is *ready* once every level it names is
//!   finished (run or skipped); the controller chooses which ready level runs next, and
//!   its module. The input quality of a level is the *minimum* of the output qualities
//!   of its `after` levels (all are needed), or the *maximum* over its `after_any`
//!   levels (alternatives: any one suffices, a skipped one outputs 0 and so does not
//!   count); a level naming none is a root (input quality 0, ready at the start). Names
//!   must be of *earlier* levels of the same activity (so the file order is a
//!   topological order and no cycle can be written), a level has at most one of the two
//!   keys, and the last level is the only sink: every other level is named by some
//!   later level (its quality would otherwise be lost). The activity's final quality is
//!   the last level's output quality. At most [`MAX_GRAPH_LEVELS`] levels; `retries`
//!   is not allowed in a task graph. The MDP state of a graph activity is the set of
//!   finished levels plus the output qualities still needed by an unfinished level.
//!   Read by the base loader, the same levels are the sequence in file order (the
//!   "linearised" activity the figures compare against).
//! - plan entry `id = "name"` and `after = ["id", ..]` (**partially ordered plan**):
//!   when any `[[plan]]` entry has `after`, the plan is a partial order
//!   ([`PlanOrder`]): an entry may run once every entry it names has run, and the
//!   controller also chooses which ready entry runs next. Entries without `after` have
//!   no predecessor. `after` names `id`s of *earlier* entries (the file order is always
//!   one legal order: the base model's reading of the same file). `id`s are unique and
//!   non-empty; an `id` alone only labels the entry.

use serde::{Deserialize, Serialize};

use super::partial_order::PlanOrder;
use super::task_graph::TaskGraph;
use super::Mission;

/// Bound on `retries` per level: the state space grows with `K + 1`.
pub const MAX_RETRIES: u32 = 16;

/// Extension data of one mission, indexed like the [`Mission`] it was parsed with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Extensions {
    /// Capacity per resource in base units (`== initial` when not renewable).
    pub capacity: Vec<u64>,
    /// Whether the file gave the resource a `capacity` (only those may be renewed).
    pub renewable: Vec<bool>,
    /// Per activity type, per level.
    pub activities: Vec<Vec<LevelExt>>,
    /// Per activity type, its task graph (`None`: the levels are a sequence).
    pub graphs: Vec<Option<TaskGraph>>,
    /// The plan's precedence constraints (`None`: the plan is totally ordered).
    pub order: Option<PlanOrder>,
}

/// Extension keys of one level.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LevelExt {
    pub abort: bool,
    pub retries: u32,
    /// Per declared module (index `j - 1`), per outcome row (in file order), the
    /// renewal per resource in base units; all zeros when the row has no `renew`.
    pub renew: Vec<Vec<Vec<u64>>>,
    /// `retries = "unbounded"` (then `retries` is 0 and ignored).
    pub unbounded: bool,
}

impl LevelExt {
    /// May a failed attempt number `a` (0-based: `a` attempts already failed before
    /// this one) be followed by another attempt?
    pub fn may_retry(&self, a: u32) -> bool {
        self.unbounded || a < self.retries
    }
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
                            unbounded: false,
                        })
                        .collect()
                })
                .collect(),
            graphs: vec![None; mission.activities.len()],
            order: None,
        }
    }

    /// True when nothing is extended: the mission means exactly its base model.
    pub fn is_none(&self) -> bool {
        self.keys_used().is_empty()
    }

    /// Names of the extensions in use (for reports): `renewable`, `abort`, `retries`,
    /// `unbounded-retries`, `task-graph`, `partial-order`.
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
        if levels().any(|l| l.unbounded) {
            out.push("unbounded-retries");
        }
        if self.graphs.iter().any(Option::is_some) {
            out.push("task-graph");
        }
        if self.order.is_some() {
            out.push("partial-order");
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

    /// The extension keys of one level (neutral when out of range). Borrowed: the
    /// executive asks at every step, and a level's renewals are nested vectors.
    pub fn level(&self, activity: usize, level: usize) -> &LevelExt {
        static NEUTRAL: LevelExt = LevelExt {
            abort: false,
            retries: 0,
            renew: Vec::new(),
            unbounded: false,
        };
        self.activities
            .get(activity)
            .and_then(|a| a.get(level))
            .unwrap_or(&NEUTRAL)
    }

    /// Does any activity type use a task graph, or the plan a partial order? (Such
    /// missions need the general solver, not the per-position policies.)
    pub fn is_structured(&self) -> bool {
        self.graphs.iter().any(Option::is_some) || self.order.is_some()
    }

    /// Does this extension fit `mission` (same resource count and descriptor shape)?
    /// True for everything [`crate::mission::load`] returns.
    pub fn fits(&self, mission: &Mission) -> bool {
        let nres = mission.resources.len();
        let graphs_fit = self.graphs.len() == mission.activities.len()
            && self.graphs.iter().zip(&mission.activities).enumerate().all(
                |(a, (g, act))| match g {
                    None => true,
                    Some(g) => {
                        g.is_valid(act.levels.len())
                            && self
                                .activities
                                .get(a)
                                .is_some_and(|ls| ls.iter().all(|l| l.retries == 0 && !l.unbounded))
                    }
                },
            );
        let order_fits = self.order.as_ref().is_none_or(|o| {
            let n = mission.plan.len();
            o.after.len() == n
                && o.ids.len() == n
                && n <= 64
                && o.after
                    .iter()
                    .enumerate()
                    .all(|(i, p)| p.iter().all(|&k| k < i))
        });
        graphs_fit
            && order_fits
            && self.capacity.len() == nres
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
                                && !(le.unbounded && le.retries > 0)
                                && le.renew.len() == l.modules.len()
                                && le.renew.iter().zip(&l.modules).all(|(rows, m)| {
                                    rows.len() == m.outcomes.len()
                                        && rows.iter().all(|v| v.len() == nres)
                                })
                        })
                })
    }
}
