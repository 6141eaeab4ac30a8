//! The library store: everything needed to serve region policies for a mission
//! without solving anything on board — the N prototype value-to-go curves, one policy
//! per (region, activity type), the OC estimator, and the probe offsets. It is what
//! `rover compile` writes and what the compiler process loads to publish one region's
//! library (a `rover_model::library` blob) whenever the OC estimate moves to another
//! region.
//!
//! Built only from the mission's activity types and random plans drawn from them
//! ([`build`]); the plan being flown is an input of [`RegionStore::region_for`] only.

pub mod build;
pub mod choice;
mod lookahead;
mod packed;
pub mod store_file;

use rover_model::library::{LibraryBuilder, LibraryError, LibraryMeta, LibraryMode, TableSpec};
use rover_model::{Grid, Mission, PlanEntry};
use serde::{Deserialize, Serialize};

use crate::estimator::{Estimator, EstimatorKind, PlanSummary, Prepared};
use crate::pru::Pru;
use crate::solve::PolicyTable;
pub use build::{CurveOrder, Training, TrainingConfig};
pub use choice::{ChoiceRule, Lookahead};
use choice::{Memo, Scratch, LOOKAHEAD_MEMO, MAX_TERMS, SCRATCH};
pub use store_file::{ServingStore, StoreError};

/// Bump on any change of [`RegionStore`]'s fields.
/// 5: `Estimator::CurvesEnsemble` (the training ensemble's `curves` estimator).
/// 6: `lookahead` (the choice backs up the next activities near the end of the plan).
pub const STORE_FORMAT_VERSION: u32 = 6;
/// Largest probe set of any type (4 fractions x (K axes + diagonal), K <= 4).

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RegionStore {
    pub format_version: u32,
    pub mission_hash: u64,
    pub grid: Grid,
    pub qualities: usize,
    pub estimator: Estimator,
    /// `prototypes[k][r]`: region k's value-to-go per unit weight of the current
    /// activity, over absolute flat resources.
    pub prototypes: Vec<Vec<f64>>,
    /// `tables[k][a]`: OC-policy of activity type `a` against prototype `k`.
    #[serde(with = "packed")]
    pub tables: Vec<Vec<PolicyTable>>,
    /// `module_counts[a][l]` including skip.
    pub module_counts: Vec<Vec<usize>>,
    pub probes: Vec<Vec<Vec<usize>>>,
    /// Training value kept with the best prototype per start state (oracle region
    /// choice), as a fraction of the exact value: an upper bound of what the
    /// estimator-driven choice can keep on the training plans.
    pub training_value_kept: f64,
    /// Training value kept with the store's own region choice (its estimator), as a
    /// fraction of the exact value: what `auto` picks the estimator by.
    pub training_choice_kept: f64,
    pub build_seconds: f64,
    /// How the region is picked from the candidates' values ([`choice`]).
    pub choice: ChoiceRule,
    /// How far the choice looks past the activity about to run ([`Lookahead`]).
    pub lookahead: Lookahead,
    /// The activity types on the grid (rebuilt from the mission on load, not stored).
    #[serde(skip)]
    pub prus: Vec<Pru>,
    /// Per activity type, the regions with distinct tables (derived from `tables` on
    /// first use, not stored).
    #[serde(skip)]
    pub(crate) distinct: std::sync::OnceLock<Vec<Vec<u32>>>,
}

impl RegionStore {
    /// Build for `n_regions` regions and the given estimator (progress goes to tracing).
    pub fn build(
        mission: &Mission,
        grid: &Grid,
        n_regions: usize,
        estimator: EstimatorKind,
    ) -> anyhow::Result<RegionStore> {
        anyhow::ensure!(n_regions >= 1, "need at least one region");
        anyhow::ensure!(
            !mission.activities.is_empty(),
            "mission has no activity types"
        );
        let training = Training::build(
            mission,
            grid,
            TrainingConfig::for_mission(mission),
            &mut |m| tracing::info!("{m}"),
        );
        Ok(training.store(mission, n_regions, estimator))
    }

    pub fn region_count(&self) -> usize {
        self.prototypes.len()
    }

    pub fn estimator_kind(&self) -> EstimatorKind {
        self.estimator.kind()
    }

    /// The region for the activity about to start: `remaining_plan[0]` is that activity
    /// (its type and weight matter), the rest is what its OC is about; `resources_flat`
    /// is the flat grid index of the resources left now.
    pub fn region_for(&self, remaining_plan: &[PlanEntry], resources_flat: usize) -> u32 {
        self.region_for_with(remaining_plan, resources_flat, true)
    }

    /// [`region_for`](Self::region_for) with the look-ahead walked region by region
    /// (each candidate's outcome tree on its own): the straightforward form of the
    /// same choice, kept as the reference the grouped walk is tested against
    /// (`grouped_lookahead_choice_is_the_plain_walk` in `tests/regions_store.rs`).
    #[doc(hidden)]
    pub fn region_for_plain(&self, remaining_plan: &[PlanEntry], resources_flat: usize) -> u32 {
        self.region_for_with(remaining_plan, resources_flat, false)
    }

    fn region_for_with(
        &self,
        remaining_plan: &[PlanEntry],
        resources_flat: usize,
        grouped: bool,
    ) -> u32 {
        let Some(cur) = remaining_plan.first() else {
            return 0;
        };
        let start = resources_flat.min(self.grid.len().saturating_sub(1));
        let depth = self.lookahead_depth(remaining_plan.len() - 1);
        if depth > 0 {
            return self.region_for_lookahead(remaining_plan, depth, start, grouped);
        }
        let summary = PlanSummary::new(&remaining_plan[1..]);
        let vhat = self.estimator.prepare(&summary);
        // The mean rule without look-ahead is the look-ahead walk with no stage ahead
        // (the same values: each candidate's `E[w U(q) + V_hat(r_end)]`, summed alike;
        // an activity it cannot walk falls through to the region-by-region choice).
        if grouped && self.choice == ChoiceRule::Mean && self.prototypes.len() > 1 {
            if let Some(k) = self.region_for_grouped(remaining_plan, 0, start, &vhat) {
                return k;
            }
        }
        self.region_for_prepared(cur.activity, cur.weight, &vhat, &self.grid.unflat(start))
    }

    /// Activities after the current one that the choice backs up exactly when `rest`
    /// entries follow it (0: the estimate is read right after the current activity).
    /// Only the mean rule looks ahead: the robust rule scores the estimator's terms,
    /// which a backup through the next activities would mix.
    pub fn lookahead_depth(&self, rest: usize) -> usize {
        if self.choice != ChoiceRule::Mean || self.prototypes.len() <= 1 {
            return 0;
        }
        self.lookahead.depth_for(rest)
    }

    /// The choice with a look-ahead of `depth` activities: each candidate's policy for
    /// the activity about to run is valued against `max over regions E[w' U(q') +
    /// ...]` of the next `depth` activities (each under the best of its own region
    /// policies, as the later choices would pick them), with the estimate read only
    /// after them. Near the end of a plan the estimate of a short rest is the least
    /// reliable (few training suffixes resemble it, and one wrong skip or run of a
    /// heavy activity costs a large share of the value), and backing up the next
    /// activities through the library's own policies replaces most of it by exact
    /// expectations over the activity types' outcomes. Never the plan's solution: the
    /// policies are the library's, and what follows the look-ahead is the estimator's.
    fn region_for_lookahead(
        &self,
        remaining_plan: &[PlanEntry],
        depth: usize,
        start: usize,
        grouped: bool,
    ) -> u32 {
        let cur = &remaining_plan[0];
        if cur.activity >= self.prus.len() || cur.activity >= self.module_counts.len() {
            return 0;
        }
        let ahead = &remaining_plan[1..=depth];
        if ahead
            .iter()
            .any(|e| e.activity >= self.prus.len() || e.activity >= self.tables[0].len())
        {
            return 0;
        }
        let summary = PlanSummary::new(&remaining_plan[1 + depth..]);
        let vhat = self.estimator.prepare(&summary);
        if grouped {
            if let Some(k) = self.region_for_grouped(remaining_plan, depth, start, &vhat) {
                return k;
            }
            // A stage the grouped walk does not take (more than 256 candidates): the
            // plain walk.
        }
        LOOKAHEAD_MEMO.with(|cell| {
            let mut memo = cell.borrow_mut();
            memo.begin(depth + 1);
            let pru = &self.prus[cur.activity];
            let candidates = self.distinct_regions(cur.activity);
            let mut best = (f64::NEG_INFINITY, candidates.first().copied().unwrap_or(0));
            for &k in candidates {
                let policy = &self.tables[k as usize][cur.activity];
                let v = self.walk_value(pru, policy, cur.weight, 0, 0, start, &mut |r| {
                    self.ahead_value(ahead, &vhat, &mut memo.levels, r)
                });
                if v > best.0 {
                    best = (v, k);
                }
            }
            best.1
        })
    }

    /// Value at flat `r` of what follows, with the activities `ahead` backed up under
    /// the best of their region policies and the estimate after them (memoised per
    /// level: the outcome trees of one choice meet the same states many times).
    fn ahead_value(
        &self,
        ahead: &[PlanEntry],
        vhat: &Prepared<'_>,
        memo: &mut [Memo],
        r: usize,
    ) -> f64 {
        let (this, deeper) = memo.split_first_mut().expect("one memo level per activity");
        if let Some(v) = this.get(r) {
            return v;
        }
        let v = match ahead.split_first() {
            None => {
                let (pt, k) = unflat_small(&self.grid, r);
                vhat.value(&pt[..k])
            }
            Some((e, rest)) => {
                let pru = &self.prus[e.activity];
                let mut best = f64::NEG_INFINITY;
                for &k in self.distinct_regions(e.activity) {
                    let policy = &self.tables[k as usize][e.activity];
                    let v = self.walk_value(pru, policy, e.weight, 0, 0, r, &mut |r2| {
                        self.ahead_value(rest, vhat, deeper, r2)
                    });
                    best = best.max(v);
                }
                best
            }
        };
        this.set(r, v);
        v
    }

    /// [`walk`](Self::walk) with one term and the value after the activity given by
    /// `after` (summed in the same order).
    #[allow(clippy::too_many_arguments)]
    fn walk_value(
        &self,
        pru: &Pru,
        policy: &PolicyTable,
        weight: f64,
        l: usize,
        q: usize,
        r: usize,
        after: &mut dyn FnMut(usize) -> f64,
    ) -> f64 {
        if l == pru.level_count() {
            return weight * pru.reward[q] + after(r);
        }
        let j = policy.decide(l, q, r) as usize;
        match pru.levels[l].modules.get(j).map(|m| &m.branches[q]) {
            Some(b)
                if j != 0 && b.admits(&unflat_small(&self.grid, r).0[..self.grid.dims.len()]) =>
            {
                let mut acc = 0.0;
                for o in &b.outcomes {
                    acc += o.p
                        * self.walk_value(pru, policy, weight, l + 1, o.q_out, r - o.offset, after);
                }
                acc
            }
            _ => self.walk_value(pru, policy, weight, l + 1, 0, r, after),
        }
    }

    /// [`region_for`](Self::region_for) with the rest of the plan already summarised.
    ///
    /// The rule: the region whose policy for this activity has the highest expected
    /// value from `r` when what follows is valued by the estimator,
    /// `E[w U(q) + V_hat(r_end)]`. With the exact value-to-go this is the best region
    /// for that start state (what the prototypes were chosen for); with an estimate,
    /// an error in the OC costs only second order, because every candidate policy is
    /// already optimal for some nearby OC.
    pub fn region_for_summary(
        &self,
        activity: usize,
        weight: f64,
        rest: &PlanSummary,
        r: &[usize],
    ) -> u32 {
        self.region_for_prepared(activity, weight, &self.estimator.prepare(rest), r)
    }

    /// [`region_for_summary`](Self::region_for_summary) with the estimator already bound
    /// to the rest of the plan.
    pub fn region_for_prepared(
        &self,
        activity: usize,
        weight: f64,
        vhat: &Prepared<'_>,
        r: &[usize],
    ) -> u32 {
        if self.prototypes.len() <= 1
            || activity >= self.module_counts.len()
            || activity >= self.prus.len()
        {
            return 0;
        }
        let pru = &self.prus[activity];
        let start = self.grid.flat(r);
        let candidates = self.distinct_regions(activity);
        let terms = self.choice.terms(vhat);
        SCRATCH.with(|cell| {
            let mut sc = cell.borrow_mut();
            sc.begin(terms);
            let mut vals = std::mem::take(&mut sc.vals);
            vals.clear();
            vals.resize(candidates.len() * terms, 0.0);
            for (row, &k) in vals.chunks_exact_mut(terms).zip(candidates) {
                let policy = &self.tables[k as usize][activity];
                self.lookahead(pru, policy, weight, vhat, 0, 0, start, &mut sc, row);
            }
            let weights: Vec<f64> = (0..terms)
                .map(|j| self.choice.term_weight(vhat, j))
                .collect();
            let pick = self.choice.pick(&weights, &vals, candidates);
            sc.vals = vals;
            pick
        })
    }

    /// The regions whose policy for `activity` is distinct, lowest region first: two
    /// regions with the same table have the same value everywhere, so the lowest of
    /// them wins every tie, and the rest need not be evaluated.
    pub fn distinct_regions(&self, activity: usize) -> &[u32] {
        let all = self.distinct.get_or_init(|| {
            (0..self.module_counts.len())
                .map(|a| {
                    let tables: Vec<&PolicyTable> =
                        self.tables.iter().filter_map(|t| t.get(a)).collect();
                    let hashes: Vec<u64> = tables
                        .iter()
                        .map(|t| xxhash_rust::xxh3::xxh3_64(&t.table))
                        .collect();
                    let mut keep: Vec<u32> = Vec::new();
                    for k in 0..tables.len() {
                        let dup = keep.iter().any(|&j| {
                            hashes[j as usize] == hashes[k]
                                && tables[j as usize].table == tables[k].table
                        });
                        if !dup {
                            keep.push(k as u32);
                        }
                    }
                    keep
                })
                .collect()
        });
        all.get(activity).map_or(&[], |v| v.as_slice())
    }

    /// Expected terminal value from state `[l, q, r]` under `policy`, one per choice
    /// term (`out[j] = E[w U(q) + term_j(r_end)]`). A tree walk: one activity's outcome
    /// tree from a single state is small, and the terms at each end state are read once
    /// per choice and shared by every region (`sc`). Summed in the order of the exact
    /// evaluation (`evaluate_pru`), so the two agree except on exact ties.
    #[allow(clippy::too_many_arguments)]
    fn lookahead(
        &self,
        pru: &Pru,
        policy: &PolicyTable,
        weight: f64,
        vhat: &Prepared<'_>,
        l: usize,
        q: usize,
        r: usize,
        sc: &mut Scratch,
        out: &mut [f64],
    ) {
        let v = self.walk(pru, policy, weight, vhat, l, q, r, sc, out.len());
        out.copy_from_slice(&v[..out.len()]);
    }

    #[allow(clippy::too_many_arguments)]
    fn walk(
        &self,
        pru: &Pru,
        policy: &PolicyTable,
        weight: f64,
        vhat: &Prepared<'_>,
        l: usize,
        q: usize,
        r: usize,
        sc: &mut Scratch,
        terms: usize,
    ) -> [f64; MAX_TERMS] {
        let mut acc = [0.0; MAX_TERMS];
        if l == pru.level_count() {
            let u = weight * pru.reward[q];
            let (pt, k) = unflat_small(&self.grid, r);
            let slot = sc.slot(r, |j| self.choice.term_value(vhat, j, &pt[..k]));
            for (a, v) in acc.iter_mut().zip(&sc.values[slot..slot + terms]) {
                *a = u + v;
            }
            return acc;
        }
        let j = policy.decide(l, q, r) as usize;
        match pru.levels[l].modules.get(j).map(|m| &m.branches[q]) {
            Some(b)
                if j != 0 && b.admits(&unflat_small(&self.grid, r).0[..self.grid.dims.len()]) =>
            {
                for o in &b.outcomes {
                    let child = self.walk(
                        pru,
                        policy,
                        weight,
                        vhat,
                        l + 1,
                        o.q_out,
                        r - o.offset,
                        sc,
                        terms,
                    );
                    for (a, c) in acc[..terms].iter_mut().zip(&child[..terms]) {
                        *a += o.p * c;
                    }
                }
                acc
            }
            _ => self.walk(pru, policy, weight, vhat, l + 1, 0, r, sc, terms),
        }
    }

    fn builder(&self, region: u32, epoch: u64) -> Result<LibraryBuilder<'_>, LibraryError> {
        let tables = self
            .tables
            .get(region as usize)
            .ok_or_else(|| LibraryError::Build(format!("no region {region}")))?;
        let mut b = LibraryBuilder::new(LibraryMeta {
            mission_hash: self.mission_hash,
            region,
            epoch,
            mode: LibraryMode::RegionPerActivity,
            qualities: self.qualities,
            dims: self.grid.dims.clone(),
        })?;
        for (a, t) in tables.iter().enumerate() {
            b.add_table(TableSpec {
                key: a as u32,
                activity: a as u32,
                levels: t.levels,
                table: &t.table,
                module_counts: &self.module_counts[a],
            })?;
        }
        Ok(b)
    }

    /// Bytes of region `region`'s library blob (0 if there is no such region).
    pub fn library_len(&self, region: u32) -> usize {
        self.builder(region, 0)
            .map(|b| b.encoded_len())
            .unwrap_or(0)
    }

    /// Write region `region`'s library (one table per activity type) into `out`, which
    /// must be exactly `library_len(region)` bytes (for example a loaned sample).
    pub fn write_library(
        &self,
        region: u32,
        epoch: u64,
        out: &mut [u8],
    ) -> Result<usize, LibraryError> {
        self.builder(region, epoch)?.write_into(out)
    }

    pub fn library(&self, region: u32, epoch: u64) -> Result<Vec<u8>, LibraryError> {
        Ok(self.builder(region, epoch)?.finish())
    }

    /// Bytes of all decision tables (every region, every type).
    pub fn table_bytes(&self) -> usize {
        self.tables.iter().flatten().map(|t| t.bytes()).sum()
    }
}

/// Grid coordinates of flat index `r` without allocating (grids have at most 4
/// resources; the choice walks many states per decision).
fn unflat_small(grid: &Grid, mut r: usize) -> ([usize; 4], usize) {
    let mut pt = [0usize; 4];
    let k = grid.dims.len().min(4);
    for (p, s) in pt.iter_mut().zip(&grid.strides).take(k) {
        *p = r / s;
        r %= s;
    }
    (pt, k)
}
