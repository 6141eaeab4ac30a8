//! The region store as the compiler process holds it ([`ServingStore`]): the decision
//! tables as runs, and only the plain tables being read at the moment — those of the
//! activity type about to start, for the region choice, and one region's while its
//! library is written. On sol-default with 16 regions the plain store holds 111 MB of
//! tables; the runs and one type's plain tables are a fraction of that (measured in
//! `bench/RESULTS.md`), which is what lets the process set fit a flight computer's
//! memory.

use rover_model::library::{LibraryBuilder, LibraryError, LibraryMeta, LibraryMode, TableSpec};
use rover_model::PlanEntry;

use crate::estimator::EstimatorKind;
use crate::region::store::{RegionStore, ServingStore};
use crate::solve::RunPolicy;

pub struct Served {
    s: ServingStore,
    /// The activity types whose plain tables (of their distinct regions) are in
    /// `s.store.tables` now: the one about to start and those the choice looks
    /// ahead through.
    columns: Vec<usize>,
    /// The last choice made: (remaining plan, resources, region). The loop asks at
    /// every wake-up; under a small `--cpu-budget` recomputing an unchanged choice
    /// (its look-ahead reads whole tables) took the CPU the next re-estimate and the
    /// anytime solve needed.
    last: Option<(Vec<PlanEntry>, usize, u32)>,
}

impl Served {
    pub fn new(s: ServingStore) -> Served {
        Served {
            s,
            columns: Vec::new(),
            last: None,
        }
    }

    /// A store built here (trained on board): its tables become runs and its
    /// prototypes are dropped, as [`ServingStore::load`] would have loaded it.
    pub fn from_store(mut store: RegionStore) -> anyhow::Result<Served> {
        // Which regions share a table, from the plain tables, before they go.
        let _ = store.distinct_regions(0);
        let mut runs = Vec::with_capacity(store.tables.len());
        for region in &mut store.tables {
            let mut r = Vec::with_capacity(region.len());
            for t in region.iter_mut() {
                r.push(RunPolicy::from_table(t).ok_or_else(|| {
                    anyhow::anyhow!("a region table has too many states for runs")
                })?);
                t.table = Vec::new();
            }
            runs.push(r);
        }
        for p in &mut store.prototypes {
            *p = Vec::new();
        }
        Ok(Served::new(ServingStore { store, runs }))
    }

    pub fn region_count(&self) -> usize {
        self.s.store.region_count()
    }

    pub fn estimator_kind(&self) -> EstimatorKind {
        self.s.store.estimator_kind()
    }

    /// Bytes of the tables as runs.
    pub fn run_bytes(&self) -> usize {
        self.s.runs.iter().flatten().map(|r| r.bytes()).sum()
    }

    /// [`RegionStore::region_for`], bit for bit (the same tables, made plain for the
    /// type about to start and the types the choice looks ahead through).
    pub fn region_for(&mut self, remaining_plan: &[PlanEntry], resources_flat: usize) -> u32 {
        if let Some((plan, flat, region)) = &self.last {
            if *flat == resources_flat && plan.as_slice() == remaining_plan {
                return *region;
            }
        }
        if !remaining_plan.is_empty() {
            let depth = self.s.store.lookahead_depth(remaining_plan.len() - 1);
            let mut want: Vec<usize> = Vec::with_capacity(depth + 1);
            for e in &remaining_plan[..=depth.min(remaining_plan.len() - 1)] {
                if !want.contains(&e.activity) {
                    want.push(e.activity);
                }
            }
            self.columns(&want);
        }
        let region = self.s.store.region_for(remaining_plan, resources_flat);
        self.last = Some((remaining_plan.to_vec(), resources_flat, region));
        region
    }

    /// Make the tables of types `want` plain in the store (only their distinct
    /// regions': the region choice reads no other), reusing the buffers of the types
    /// no longer wanted (no fresh pages to fault in at every activity).
    fn columns(&mut self, want: &[usize]) {
        let store = &mut self.s.store;
        let mut pool: Vec<Vec<u8>> = Vec::new();
        let held = std::mem::take(&mut self.columns);
        for &old in held.iter().filter(|a| !want.contains(a)) {
            for region in &mut store.tables {
                if let Some(t) = region.get_mut(old) {
                    if !t.table.is_empty() {
                        pool.push(std::mem::take(&mut t.table));
                    }
                }
            }
        }
        for &a in want {
            if a >= store.module_counts.len() {
                continue;
            }
            if held.contains(&a) {
                self.columns.push(a);
                continue;
            }
            let distinct = store.distinct_regions(a).to_vec();
            for k in distinct {
                let k = k as usize;
                let runs = &self.s.runs[k][a];
                let mut buf = pool.pop().unwrap_or_default();
                buf.clear();
                buf.resize(runs.levels * runs.qualities * runs.states, 0);
                runs.write_table(&mut buf);
                store.tables[k][a].table = buf;
            }
            self.columns.push(a);
        }
    }

    /// Region `region`'s library, the same bytes as [`RegionStore::library`], each
    /// table written from its runs straight into the blob.
    pub fn library(&self, region: u32, epoch: u64) -> Result<Vec<u8>, LibraryError> {
        let store = &self.s.store;
        let runs = self
            .s
            .runs
            .get(region as usize)
            .ok_or_else(|| LibraryError::Build(format!("no region {region}")))?;
        let meta = LibraryMeta {
            mission_hash: store.mission_hash,
            region,
            epoch,
            mode: LibraryMode::RegionPerActivity,
            qualities: store.qualities,
            dims: store.grid.dims.clone(),
        };
        let keyed: Vec<(u32, u32, &RunPolicy, &[usize])> = runs
            .iter()
            .enumerate()
            .map(|(a, r)| (a as u32, a as u32, r, store.module_counts[a].as_slice()))
            .collect();
        library_from_runs(meta, &keyed)
    }
}

/// A library whose tables are runs, written without making them plain first:
/// `tables` are (key, activity, runs, module counts) in key order.
pub fn library_from_runs(
    meta: LibraryMeta,
    tables: &[(u32, u32, &RunPolicy, &[usize])],
) -> Result<Vec<u8>, LibraryError> {
    let len = |r: &RunPolicy| r.levels * r.qualities * r.states;
    // What each table's length is read from (untouched zero pages cost no memory).
    let zeros = vec![0u8; tables.iter().map(|t| len(t.2)).max().unwrap_or(0)];
    let mut b = LibraryBuilder::new(meta)?;
    for &(key, activity, r, module_counts) in tables {
        b.add_table(TableSpec {
            key,
            activity,
            levels: r.levels,
            table: &zeros[..len(r)],
            module_counts,
        })?;
    }
    b.finish_with(|i, out| tables[i].2.write_table(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rover_model::{mission, Grid};

    /// The served store against the plain one it was loaded from: the same library
    /// bytes for every region, the same region for every (position, resources) probe.
    #[test]
    fn a_served_store_answers_as_the_plain_store() {
        let text = include_str!("../../../missions/tight-long.toml");
        let m = mission::parse_str(text, "tight-long").unwrap();
        let grid = Grid::new(&m);
        let built = RegionStore::build(&m, &grid, 4, EstimatorKind::Auto).unwrap();
        let dir = std::env::temp_dir().join(format!("rover-served-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.store");
        built.save(&path).unwrap();
        let plain = RegionStore::load(&path, &m).unwrap();
        let mut loaded = Served::new(ServingStore::load(&path, &m).unwrap());
        let mut converted = Served::from_store(RegionStore::load(&path, &m).unwrap()).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(loaded.region_count(), plain.region_count());
        for k in 0..plain.region_count() as u32 {
            let want = plain.library(k, 7).unwrap();
            assert!(loaded.library(k, 7).unwrap() == want, "region {k}");
            assert!(converted.library(k, 7).unwrap() == want, "region {k}");
        }
        assert!(loaded.run_bytes() < plain.table_bytes());
        let mut differ = 0;
        for pos in 0..m.plan.len() {
            for flat in (0..grid.len()).step_by(grid.len() / 37 + 1) {
                let want = plain.region_for(&m.plan[pos..], flat);
                assert_eq!(loaded.region_for(&m.plan[pos..], flat), want);
                assert_eq!(converted.region_for(&m.plan[pos..], flat), want);
                differ += usize::from(want != 0);
            }
        }
        // The probes exercise more than one region.
        assert!(differ > 0);
    }

    #[test]
    fn a_corrupted_store_is_refused_by_the_serving_load() {
        let text = include_str!("../../../missions/tight-long.toml");
        let m = mission::parse_str(text, "tight-long").unwrap();
        let grid = Grid::new(&m);
        let built = RegionStore::build(&m, &grid, 2, EstimatorKind::Auto).unwrap();
        let dir = std::env::temp_dir().join(format!("rover-served-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.store");
        built.save(&path).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let at = bytes.len() / 2;
        bytes[at] ^= 0x55;
        std::fs::write(&path, &bytes).unwrap();
        let err = ServingStore::load(&path, &m).err().expect("refused");
        assert!(
            matches!(
                err,
                crate::region::store::StoreError::ChecksumMismatch { .. }
            ),
            "{err}"
        );
        bytes.truncate(at);
        std::fs::write(&path, &bytes).unwrap();
        assert!(ServingStore::load(&path, &m).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
