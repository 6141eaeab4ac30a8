//! What the measured processes are given: a mission and a policy library that
//! fits it. The latency of a decision does not depend on which module a table
//! names, so the tables are filled with "skip" (always a valid index) instead of
//! being solved; the controller still validates the library (checksum, bounds,
//! fit to the mission) and looks every decision up in place.

use anyhow::{Context, Result};
use rover_model::library::{LibraryBuilder, LibraryMeta, LibraryMode, TableSpec};
use rover_model::{Grid, Mission};
use rover_transport::msg::LibraryHeaderMsg;

/// A region library for `mission` with one table per activity type in `activities`.
pub struct Library {
    pub meta: LibraryMeta,
    tables: Vec<(u32, usize, Vec<u8>, Vec<usize>)>,
}

impl Library {
    pub fn skip_tables(
        mission: &Mission,
        activities: impl IntoIterator<Item = usize>,
        epoch: u64,
    ) -> Library {
        let grid = Grid::new(mission);
        let states: usize = grid.dims.iter().product();
        let q = mission.quality_levels;
        let tables = activities
            .into_iter()
            .filter_map(|a| mission.activities.get(a).map(|act| (a, act)))
            .map(|(a, act)| {
                let levels = act.levels.len();
                let counts = act.levels.iter().map(|l| l.module_count()).collect();
                (a as u32, levels, vec![0u8; levels * q * states], counts)
            })
            .collect();
        Library {
            meta: LibraryMeta {
                mission_hash: mission.model_hash(),
                region: 0,
                epoch,
                mode: LibraryMode::RegionPerActivity,
                qualities: q,
                dims: grid.dims,
            },
            tables,
        }
    }

    fn builder(&self) -> Result<LibraryBuilder<'_>> {
        let mut b = LibraryBuilder::new(self.meta.clone()).context("library meta")?;
        for (key, levels, table, counts) in &self.tables {
            b.add_table(TableSpec {
                key: *key,
                activity: *key,
                levels: *levels,
                table,
                module_counts: counts,
            })
            .context("library table")?;
        }
        Ok(b)
    }

    pub fn encoded_len(&self) -> Result<usize> {
        Ok(self.builder()?.encoded_len())
    }

    /// The blob, as a file the controller's `--library` reads.
    pub fn to_vec(&self) -> Result<Vec<u8>> {
        Ok(self.builder()?.finish())
    }

    /// Write the blob in place (a loaned shared-memory sample).
    pub fn write_into(&self, out: &mut [u8]) -> Result<usize> {
        self.builder()?
            .write_into(out)
            .context("writing the library")
    }

    pub fn header(&self, len: usize) -> LibraryHeaderMsg {
        LibraryHeaderMsg::new(
            self.meta.mode as u32,
            self.meta.mission_hash,
            self.meta.epoch,
            0,
            len,
            self.meta.region,
        )
    }
}

/// A one-resource, one-activity, one-level mission whose region library is about
/// `bytes` long (2 quality levels x grid points), for the refresh measurement.
pub fn sized_mission_toml(bytes: usize) -> String {
    let points = (bytes / 2).max(2);
    format!(
        r#"name = "bench-refresh-{bytes}"
quality_levels = 2

[[resource]]
name = "time"
unit = "s"
initial = {initial}
step = 1

[[activity]]
name = "probe"
reward = [0.0, 1.0]

[[activity.level]]
name = "only"

[[activity.level.module]]
name = "do-it"
outcomes = [ {{ q = 1, p = 1.0, use = [1] }} ]

[[plan]]
activity = "probe"
"#,
        initial = points - 1
    )
}
