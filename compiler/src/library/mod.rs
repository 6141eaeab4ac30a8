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
mod packed;
pub mod store_file;

use rover_model::library::{LibraryBuilder, LibraryError, LibraryMeta, LibraryMode, TableSpec};
use rover_model::{Grid, Mission, PlanEntry};
use serde::{Deserialize, Serialize};

use crate::estimator::{Estimator, EstimatorKind, PlanSummary, Prepared};
use crate::pru::Pru;
use crate::solve::PolicyTable;
pub use build::{Training, TrainingConfig};
pub use store_file::StoreError;

/// Bump on any change of [`RegionStore`]'s fields.
pub const STORE_FORMAT_VERSION: u32 = 3;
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
    /// The activity types on the grid (rebuilt from the mission on load, not stored).
    #[serde(skip)]
    pub prus: Vec<Pru>,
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
        let Some(cur) = remaining_plan.first() else {
            return 0;
        };
        let summary = PlanSummary::new(&remaining_plan[1..]);
        let r = self
            .grid
            .unflat(resources_flat.min(self.grid.len().saturating_sub(1)));
        self.region_for_summary(cur.activity, cur.weight, &summary, &r)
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
            || self.prus.is_empty()
        {
            return 0;
        }
        let pru = &self.prus[activity];
        let start = self.grid.flat(r);
        let mut cache: Vec<(usize, f64)> = Vec::with_capacity(64);
        let mut best = (f64::NEG_INFINITY, 0u32);
        for (k, tables) in self.tables.iter().enumerate() {
            let v = self.lookahead(
                pru,
                &tables[activity],
                weight,
                vhat,
                0,
                0,
                start,
                &mut cache,
            );
            if v > best.0 {
                best = (v, k as u32);
            }
        }
        best.1
    }

    /// Expected `w U(q) + V_hat(r_end)` from state `[l, q, r]` under `policy` (a tree
    /// walk: one activity's outcome tree from a single state is small).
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
        cache: &mut Vec<(usize, f64)>,
    ) -> f64 {
        if l == pru.level_count() {
            let v = if vhat.is_slow() {
                match cache.iter().find(|(x, _)| *x == r) {
                    Some(&(_, v)) => v,
                    None => {
                        let v = vhat.value(&self.grid.unflat(r));
                        cache.push((r, v));
                        v
                    }
                }
            } else {
                vhat.value(&self.grid.unflat(r))
            };
            return weight * pru.reward[q] + v;
        }
        let j = policy.decide(l, q, r) as usize;
        match pru.levels[l].modules.get(j).map(|m| &m.branches[q]) {
            Some(b) if j != 0 && b.admits(&self.grid.unflat(r)) => b
                .outcomes
                .iter()
                .map(|o| {
                    o.p * self.lookahead(
                        pru,
                        policy,
                        weight,
                        vhat,
                        l + 1,
                        o.q_out,
                        r - o.offset,
                        cache,
                    )
                })
                .sum(),
            _ => self.lookahead(pru, policy, weight, vhat, l + 1, 0, r, cache),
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
