//! A progressive processing unit (PRU) discretised on the compiler's grid.
//!
//! The mission file gives descriptors in base units with quality-range rows; the solver
//! wants, for every (level, module, input quality), the list of outcomes in grid units.
//! [`discretise`] does that translation once per activity type so that solving,
//! evaluating and the region compiler all read the same numbers:
//!
//! - module index 0 is the implicit skip (docs/mission-format.md): one outcome, quality 0,
//!   probability 1, no cost; it is stored explicitly so code needs no special case;
//! - each row's cost is `ceil(use/step)` per resource ([`Grid::cost`]);
//! - rows with the same (output quality, grid cost) are merged (probabilities added):
//!   on a coarse grid many rows collapse, which is where coarse units save work;
//! - rows with `p == 0` are dropped from the outcome list but still count for the
//!   worst case, because admission is "every applicable row fits" (docs/mission-format.md).

use std::cell::RefCell;

use rayon::prelude::*;
use rover_model::mission::MAX_QUALITY_LEVELS;
use rover_model::mission::{Module, Outcome};
use rover_model::{Grid, Mission, MAX_RESOURCES};

use crate::solve::{factored, Factors};

/// One outcome of a module for one input quality, in grid units.
#[derive(Debug, Clone, PartialEq)]
pub struct PruOutcome {
    /// Output quality index.
    pub q_out: usize,
    pub p: f64,
    /// Grid cost per resource (`ceil(use/step)`); reads as a `[usize]`.
    pub cost: Cost,
    /// The same cost as a flat offset on the grid the PRU was discretised for
    /// (`grid.flat(cost)`); valid wherever the move stays inside the grid, which
    /// admission guarantees.
    pub offset: usize,
}

/// A grid cost per resource, held inline rather than in a `Vec`: a big generated
/// mission has tens of thousands of outcomes, and one heap allocation each was a
/// measurable part of a fresh `rover solve` (allocator work and fresh pages).
/// It dereferences to the `[usize]` of its resources, so it reads like the `Vec` it
/// replaces (`&o.cost`, `o.cost[k]`, `o.cost.iter()`).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Cost {
    /// The costs, then zeros (so the derived equality is the slices' equality).
    all: [usize; MAX_RESOURCES],
    len: usize,
}

impl Cost {
    /// The cost `c`; `None` for more than [`MAX_RESOURCES`] resources (no mission has).
    pub fn new(c: &[usize]) -> Option<Cost> {
        let mut all = [0; MAX_RESOURCES];
        all.get_mut(..c.len())?.copy_from_slice(c);
        Some(Cost { all, len: c.len() })
    }

    /// The cost `all[..len]`, where `all` is zero past `len` (`None` if `len >
    /// MAX_RESOURCES`), taken as a whole array: [`Cost::new`] copies (or a fill past
    /// `len` zeroes) a run-time length with a call to memcpy (memset), and reading the
    /// cost right after it stalled on store forwarding (a quarter of discretisation).
    fn of_array(all: [usize; MAX_RESOURCES], len: usize) -> Option<Cost> {
        debug_assert!(all
            .get(len..)
            .is_none_or(|rest| rest.iter().all(|&x| x == 0)));
        (len <= MAX_RESOURCES).then_some(Cost { all, len })
    }
}

impl std::ops::Deref for Cost {
    type Target = [usize];
    fn deref(&self) -> &[usize] {
        &self.all[..self.len]
    }
}

impl std::ops::DerefMut for Cost {
    /// The resources' entries only, so the zeros past them stay zero.
    fn deref_mut(&mut self) -> &mut [usize] {
        &mut self.all[..self.len]
    }
}

impl<'a> IntoIterator for &'a Cost {
    type Item = &'a usize;
    type IntoIter = std::slice::Iter<'a, usize>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl std::fmt::Debug for Cost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl PartialEq<[usize]> for Cost {
    fn eq(&self, other: &[usize]) -> bool {
        **self == *other
    }
}

/// What module `j` does from one input quality.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    pub outcomes: Vec<PruOutcome>,
    /// Largest grid cost per resource over every applicable row (including `p == 0`
    /// rows): the module is admissible in `(q, r)` iff `worst[k] <= r[k]` for all `k`.
    /// Inline, as [`Cost`]: a `Vec` was a malloc per branch under the one arena's lock.
    pub worst: Cost,
    /// The branch's outcome probabilities as a quality part times a cost part, when
    /// the solver sums it that way on the grid it was discretised for
    /// ([`crate::solve::factored`]); found once here, not at every plan position.
    pub factors: Option<Factors>,
}

impl Branch {
    /// Admissible at grid point `r` (per-resource coordinates)?
    pub fn admits(&self, r: &[usize]) -> bool {
        self.worst.iter().zip(r).all(|(w, x)| w <= x)
    }

    /// Expected output quality index (used by the greedy controller).
    pub fn expected_quality(&self) -> f64 {
        self.outcomes.iter().map(|o| o.p * o.q_out as f64).sum()
    }
}

/// A module: one [`Branch`] per input quality.
#[derive(Debug, Clone, PartialEq)]
pub struct PruModule {
    pub name: String,
    pub branches: Vec<Branch>,
}

/// A level: modules, index 0 = skip.
#[derive(Debug, Clone, PartialEq)]
pub struct PruLevel {
    pub modules: Vec<PruModule>,
}

/// One activity type on the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Pru {
    /// Index of the activity type in the mission.
    pub activity: usize,
    pub qualities: usize,
    /// `U(q)` of the activity type (unweighted).
    pub reward: Vec<f64>,
    pub levels: Vec<PruLevel>,
    /// `reachable[l][q]`: can state `[l, q, ·]` occur at all (under any controller)?
    /// Level 0 only has `q = 0`; level `l + 1` has the output qualities of level `l`'s
    /// modules from level `l`'s reachable qualities. Solving and evaluation only
    /// visit reachable rows; `reachable.len() == levels.len() + 1`.
    pub reachable: Vec<Vec<bool>>,
}

impl Pru {
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }
}

/// Discretise every activity type of `mission` on `grid` (one [`Pru`] per type, in
/// the mission's order).
pub fn discretise(mission: &Mission, grid: &Grid) -> Vec<Pru> {
    (0..mission.activities.len())
        .map(|a| discretise_activity(mission, grid, a))
        .collect()
}

/// Why a mission's grid fits a [`Cost`]: a mission has at most [`MAX_RESOURCES`]
/// resources (docs/mission-format.md) and its grid one dimension per resource.
const MISSION_GRID: &str = "a mission grid has at most MAX_RESOURCES dimensions";

/// Below this many outcome rows in an activity type its modules are discretised on
/// the calling thread: handing them to rayon costs more than it saves.
const PARALLEL_ROWS: usize = 4096;

fn discretise_activity(mission: &Mission, grid: &Grid, a: usize) -> Pru {
    discretise_activity_rows(mission, grid, a, false)
}

/// Like [`discretise`], but only the branches of reachable input qualities are built:
/// the others are left empty (no outcomes, `worst` all zero). What a backward solve
/// needs, since it visits reachable rows only, at a fraction of the work (Figure 2:
/// 105 of 303 `(level, quality)` rows are reachable). Not for controllers or
/// evaluation, which may look a branch up by any quality.
pub fn discretise_reachable(mission: &Mission, grid: &Grid) -> Vec<Pru> {
    (0..mission.activities.len())
        .map(|a| discretise_activity_rows(mission, grid, a, true))
        .collect()
}

fn discretise_activity_rows(mission: &Mission, grid: &Grid, a: usize, reachable_only: bool) -> Pru {
    let act = &mission.activities[a];
    let nq = mission.quality_levels;
    let nres = grid.dims.len();
    let zero = Cost::new(&[0; MAX_RESOURCES][..nres]).expect(MISSION_GRID);
    let skip = PruModule {
        name: "skip".into(),
        branches: (0..nq)
            .map(|_| Branch {
                outcomes: vec![PruOutcome {
                    q_out: 0,
                    p: 1.0,
                    cost: zero,
                    offset: 0,
                }],
                worst: zero,
                factors: None,
            })
            .collect(),
    };
    let rows: usize = act
        .levels
        .iter()
        .flat_map(|l| &l.modules)
        .map(|m| m.outcomes.len())
        .sum();
    let parallel = rows >= PARALLEL_ROWS;
    let batch = |modules: &[&Module], wanted: &[bool]| -> Vec<(PruModule, Qualities)> {
        let one = |m: &&Module| discretise_module(m, grid, nq, wanted);
        if parallel {
            modules.par_iter().map(one).collect()
        } else {
            modules.iter().map(one).collect()
        }
    };
    let with_skip = |done: Vec<PruModule>| {
        let mut modules = Vec::with_capacity(done.len() + 1);
        modules.push(skip.clone());
        modules.extend(done);
        PruLevel { modules }
    };
    let (levels, reachable) = if reachable_only {
        // Level by level: the reachable qualities of a level are the outputs of the
        // level before from its own reachable ones, which its modules collect while
        // they are built (what `reached` gives on the built level, without walking
        // every outcome again), plus quality 0: the skip module's.
        let mut wanted = vec![false; nq];
        wanted[0] = true;
        let mut levels = Vec::with_capacity(act.levels.len());
        let mut reachable = Vec::with_capacity(act.levels.len() + 1);
        for level in &act.levels {
            let modules: Vec<&Module> = level.modules.iter().collect();
            let (built, outputs): (Vec<PruModule>, Vec<Qualities>) =
                batch(&modules, &wanted).into_iter().unzip();
            let mut next = vec![false; nq];
            next[0] = true;
            for (q, r) in next.iter_mut().enumerate() {
                *r |= outputs.iter().any(|o| o[q / 64] >> (q % 64) & 1 == 1);
            }
            levels.push(with_skip(built));
            reachable.push(std::mem::replace(&mut wanted, next));
        }
        reachable.push(wanted);
        (levels, reachable)
    } else {
        // Modules are independent: discretise them all (over every level) in one
        // batch, on both cores for the big generated files, then deal them
        // back out.
        let all: Vec<&Module> = act.levels.iter().flat_map(|l| &l.modules).collect();
        let mut done = batch(&all, &vec![true; nq]).into_iter().map(|(m, _)| m);
        let levels: Vec<PruLevel> = act
            .levels
            .iter()
            .map(|level| with_skip(done.by_ref().take(level.modules.len()).collect()))
            .collect();
        let reachable = reachability(&levels, nq);
        (levels, reachable)
    };
    Pru {
        activity: a,
        qualities: nq,
        reward: act.reward.clone(),
        levels,
        reachable,
    }
}

/// A set of quality indices, a bit each (`MAX_QUALITY_LEVELS` is a multiple of 64).
type Qualities = [u64; MAX_QUALITY_LEVELS / 64];

thread_local! {
    /// Per thread, one outcome list per input quality, reused from module to module
    /// by [`discretise_module`].
    static SCRATCH: RefCell<Vec<Vec<PruOutcome>>> = const { RefCell::new(Vec::new()) };
}

/// One declared module: each row is walked once over its input range (not every row
/// per input quality). Only the branches of the `wanted` input qualities are built;
/// the others stay empty.
///
/// A branch is built in this thread's scratch list for its quality and leaves as a copy
/// of exactly its size: its final size is not known before the walk, and counting it
/// first (a pass over the rows) or allocating for the worst case both cost more.
/// figure2-unit2, alternating fresh processes: 5.77 ms with the counting pass, 5.36 ms
/// with lists at twice the rows per quality instead (which took an extra 2 MiB huge
/// page: peak RSS 9.3 -> 11.8 MB), and 10.0 MB with this scratch, as fast or a little
/// faster (p25 of 121 runs 5.10 -> 4.99 ms).
fn discretise_module(
    m: &Module,
    grid: &Grid,
    nq: usize,
    wanted: &[bool],
) -> (PruModule, Qualities) {
    let nres = grid.dims.len();
    let inputs = |row: &Outcome| row.from.lo..=row.from.hi.min(nq - 1);
    // Per branch, a bit per hash of the (output quality, offset) pairs it holds: a row
    // whose bit is clear is new without scanning the outcomes (Figure 2: 30 distinct
    // outcomes per branch, so a scan for each was most of the dedupe's work).
    let mut seen = vec![0u128; nq];
    let zero = Cost::new(&[0; MAX_RESOURCES][..nres]).expect(MISSION_GRID);
    let mut worst = vec![zero; nq];
    let mut outputs: Qualities = [0; MAX_QUALITY_LEVELS / 64];
    // No parallel call inside: a rayon join here could run another module's job on
    // this thread while the scratch is borrowed.
    let mut branches: Vec<Branch> = SCRATCH.with_borrow_mut(|lists| {
        if lists.len() < nq {
            lists.resize_with(nq, Vec::new);
        }
        let lists = &mut lists[..nq];
        lists.iter_mut().for_each(Vec::clear);
        for row in &m.outcomes {
            let range = inputs(row);
            let lo = *range.start();
            if !wanted[range.clone()].contains(&true) {
                continue; // no branch of this row is built
            }
            // `Grid::cost` without a Vec per row.
            let mut all = [0usize; MAX_RESOURCES];
            grid.cost_into(&row.use_, &mut all[..nres]);
            // `all` is zero past `nres`: `cost_into` wrote only `..nres`.
            let cost = Cost::of_array(all, nres).expect(MISSION_GRID);
            let offset = grid.flat(&cost);
            let key = ((row.q as u64) << 40) ^ offset as u64;
            let bit = 1u128 << (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 57);
            for (((list, worst), _), seen) in lists[range.clone()]
                .iter_mut()
                .zip(&mut worst[range.clone()])
                .zip(&wanted[lo..])
                .zip(&mut seen[range])
                .filter(|((_, &w), _)| w)
            {
                for (w, c) in worst.iter_mut().zip(cost.iter()) {
                    *w = (*w).max(*c);
                }
                // `p == 0` rows count for the worst case only (see the module comment).
                if row.p <= 0.0 {
                    continue;
                }
                let known = *seen & bit != 0;
                *seen |= bit;
                let same =
                    |o: &&mut PruOutcome| o.q_out == row.q && o.offset == offset && o.cost == cost;
                match known.then(|| list.iter_mut().find(same)).flatten() {
                    Some(o) => o.p += row.p,
                    None => {
                        outputs[row.q / 64] |= 1 << (row.q % 64);
                        list.push(PruOutcome {
                            q_out: row.q,
                            p: row.p,
                            offset,
                            cost,
                        })
                    }
                }
            }
        }
        lists
            .iter()
            .zip(worst)
            .map(|(list, worst)| Branch {
                // Unwanted branches stay empty: no block for them (a fresh process
                // faults in every page a block header lands on).
                outcomes: list.to_vec(),
                worst,
                factors: None,
            })
            .collect()
    });
    for b in branches
        .iter_mut()
        .zip(wanted)
        .filter_map(|(b, &w)| w.then_some(b))
    {
        b.factors = factored(b, grid);
    }
    let module = PruModule {
        name: m.name.clone(),
        branches,
    };
    (module, outputs)
}

/// The qualities `level`'s modules reach from the `from` ones.
fn reached(level: &PruLevel, from: &[bool], nq: usize) -> Vec<bool> {
    let mut next = vec![false; nq];
    for (q, _) in from.iter().enumerate().filter(|(_, &r)| r) {
        for m in &level.modules {
            for o in &m.branches[q].outcomes {
                next[o.q_out] = true;
            }
        }
    }
    next
}

fn reachability(levels: &[PruLevel], nq: usize) -> Vec<Vec<bool>> {
    let mut reach = vec![vec![false; nq]];
    reach[0][0] = true;
    for level in levels {
        let next = reached(level, reach.last().expect("non-empty"), nq);
        reach.push(next);
    }
    reach
}
