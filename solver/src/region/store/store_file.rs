//! The store on disk: `ROVSTOR1`, then postcard of `{version, mission_hash, checksum,
//! payload}` where payload is postcard of the [`RegionStore`] and checksum its XXH3-64.
//! Written atomically (temp file, fsync, rename). Loading refuses another format
//! version, a bad checksum, or a store built for another mission model or grid.

use std::path::{Path, PathBuf};

use rover_model::library::file::write_atomic;
use rover_model::{Grid, Mission};
use serde::{Deserialize, Serialize};
use xxhash_rust::xxh3::xxh3_64;

use super::{RegionStore, STORE_FORMAT_VERSION};

const STORE_MAGIC: [u8; 8] = *b"ROVSTOR1";

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("library store {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a library store (bad magic)")]
    BadMagic { path: PathBuf },
    #[error("{path}: unsupported store format version {found} (this build reads {supported})")]
    UnsupportedVersion {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error("{path}: store checksum mismatch (file corrupted)")]
    ChecksumMismatch { path: PathBuf },
    #[error("{path}: store built for mission {found:#018x}, this mission is {expected:#018x}")]
    MissionMismatch {
        path: PathBuf,
        expected: u64,
        found: u64,
    },
    #[error("{path}: store built for another resource grid")]
    GridMismatch { path: PathBuf },
    #[error("{path}: malformed store: {reason}")]
    Malformed { path: PathBuf, reason: String },
}

#[derive(Serialize, Deserialize)]
struct Envelope {
    version: u32,
    mission_hash: u64,
    checksum: u64,
    payload: Vec<u8>,
}

impl RegionStore {
    pub fn save(&self, path: &Path) -> Result<(), StoreError> {
        let malformed = |e: postcard::Error| StoreError::Malformed {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let payload = postcard::to_allocvec(self).map_err(malformed)?;
        let env = Envelope {
            version: STORE_FORMAT_VERSION,
            mission_hash: self.mission_hash,
            checksum: xxh3_64(&payload),
            payload,
        };
        let mut out = STORE_MAGIC.to_vec();
        out.extend(postcard::to_allocvec(&env).map_err(malformed)?);
        write_atomic(path, &out).map_err(|source| StoreError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    pub fn load(path: &Path, mission: &Mission) -> Result<RegionStore, StoreError> {
        let bytes = std::fs::read(path).map_err(|source| StoreError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        RegionStore::decode(path, &bytes, mission)
    }

    /// [`load`](Self::load) from bytes already read (`path` names them in errors).
    pub fn decode(path: &Path, bytes: &[u8], mission: &Mission) -> Result<RegionStore, StoreError> {
        let p = || path.to_path_buf();
        if bytes.len() < 8 || bytes[..8] != STORE_MAGIC {
            return Err(StoreError::BadMagic { path: p() });
        }
        let (env, rest): (Envelope, &[u8]) =
            postcard::take_from_bytes(&bytes[8..]).map_err(|e| StoreError::Malformed {
                path: p(),
                reason: e.to_string(),
            })?;
        if !rest.is_empty() {
            return Err(StoreError::Malformed {
                path: p(),
                reason: format!("{} trailing bytes", rest.len()),
            });
        }
        if env.version != STORE_FORMAT_VERSION {
            return Err(StoreError::UnsupportedVersion {
                path: p(),
                found: env.version,
                supported: STORE_FORMAT_VERSION,
            });
        }
        if xxh3_64(&env.payload) != env.checksum {
            return Err(StoreError::ChecksumMismatch { path: p() });
        }
        let expected = mission.model_hash();
        if env.mission_hash != expected {
            return Err(StoreError::MissionMismatch {
                path: p(),
                expected,
                found: env.mission_hash,
            });
        }
        let mut store: RegionStore =
            postcard::from_bytes(&env.payload).map_err(|e| StoreError::Malformed {
                path: p(),
                reason: e.to_string(),
            })?;
        if store.mission_hash != expected || store.format_version != STORE_FORMAT_VERSION {
            return Err(StoreError::Malformed {
                path: p(),
                reason: "payload disagrees with its envelope".into(),
            });
        }
        if store.grid != Grid::new(mission) {
            return Err(StoreError::GridMismatch { path: p() });
        }
        store
            .check_shape()
            .map_err(|reason| StoreError::Malformed { path: p(), reason })?;
        store.prus = crate::pru::discretise(mission, &store.grid);
        Ok(store)
    }

    /// Internal consistency, so a store that passed its checksum but was written by a
    /// buggy build cannot make `region_for` or `write_library` index out of range.
    fn check_shape(&self) -> Result<(), String> {
        let states = self.grid.len();
        let types = self.module_counts.len();
        if self.prototypes.is_empty() || self.prototypes.len() != self.tables.len() {
            return Err("prototype and table counts differ".into());
        }
        if self.prototypes.iter().any(|p| p.len() != states) {
            return Err("prototype of wrong length".into());
        }
        if self.probes.len() != types
            || self
                .probes
                .iter()
                .flatten()
                .any(|d| d.len() != self.grid.dims.len())
        {
            return Err("probe sets do not match the types or the grid".into());
        }
        self.estimator.check(types, self.grid.dims.len())?;
        for region in &self.tables {
            if region.len() != types {
                return Err("a region lacks a table for some activity type".into());
            }
            for (t, counts) in region.iter().zip(&self.module_counts) {
                if t.states != states || t.qualities != self.qualities || t.levels != counts.len() {
                    return Err("a table has the wrong shape".into());
                }
                if t.table.len() != t.levels * t.qualities * t.states {
                    return Err("a table has the wrong length".into());
                }
            }
        }
        Ok(())
    }
}
