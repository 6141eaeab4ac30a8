//! The store on disk: `ROVSTOR1`, then postcard of `{version, mission_hash, checksum,
//! payload}` where payload is postcard of the [`RegionStore`] and checksum its XXH3-64.
//! Written atomically (temp file, fsync, rename). Loading refuses another format
//! version, a bad checksum, or a store built for another mission model or grid.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use rover_model::library::file::write_atomic;
use rover_model::{Grid, Mission};
use serde::de::{SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use xxhash_rust::xxh3::xxh3_64;

use super::packed::{RunsSeed, SkipCurves};
use super::{ChoiceRule, Lookahead, RegionStore, STORE_FORMAT_VERSION};
use crate::estimator::Estimator;
use crate::solve::{PolicyTable, RunPolicy};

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
        self.check_serving_shape()?;
        let states = self.grid.len();
        if self.prototypes.iter().any(|p| p.len() != states) {
            return Err("prototype of wrong length".into());
        }
        let bytes = |t: &PolicyTable| t.table.len() == t.levels * t.qualities * t.states;
        if !self.tables.iter().flatten().all(bytes) {
            return Err("a table has the wrong length".into());
        }
        Ok(())
    }
}

/// A store as the compiler process serves it: everything [`RegionStore::region_for`]
/// and a region's library need, in a fraction of the plain store's memory. The
/// decision tables are kept as runs ([`RunPolicy`]); `store.tables` holds a table
/// shell per (region, type) (its shape, no bytes) that the server fills with the
/// plain tables it is about to read; the prototype curves are left out (serving never
/// reads them: `store.prototypes` holds one empty curve per region). Never save it.
pub struct ServingStore {
    pub store: RegionStore,
    /// `runs[k][a]`: region `k`'s table for type `a`, bit for bit the plain store's.
    pub runs: Vec<Vec<RunPolicy>>,
}

/// A `std::io::Read` as a postcard input, read one value at a time (nothing of the
/// store's payload is held beyond the value being decoded).
struct ReadFlavor<R> {
    r: R,
    temp: Vec<u8>,
}

impl<'de, R: BufRead + 'de> postcard::de_flavors::Flavor<'de> for ReadFlavor<R> {
    type Remainder = R;
    type Source = ();

    fn pop(&mut self) -> postcard::Result<u8> {
        // Straight from the buffer: a store is tens of millions of one-byte pops.
        let b = *self
            .r
            .fill_buf()
            .map_err(|_| postcard::Error::DeserializeUnexpectedEnd)?
            .first()
            .ok_or(postcard::Error::DeserializeUnexpectedEnd)?;
        self.r.consume(1);
        Ok(b)
    }

    /// A store holds no borrowed bytes or strings.
    fn try_take_n(&mut self, _ct: usize) -> postcard::Result<&'de [u8]> {
        Err(postcard::Error::DeserializeBadEncoding)
    }

    fn try_take_n_temp<'a>(&'a mut self, ct: usize) -> postcard::Result<&'a [u8]>
    where
        'de: 'a,
    {
        self.temp.resize(ct, 0);
        self.r
            .read_exact(&mut self.temp)
            .map_err(|_| postcard::Error::DeserializeUnexpectedEnd)?;
        Ok(&self.temp)
    }

    fn finalize(self) -> postcard::Result<R> {
        Ok(self.r)
    }
}

/// One postcard varint (LEB128) from a reader.
fn read_varint(r: &mut impl Read) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let mut b = [0u8];
        r.read_exact(&mut b).ok()?;
        v |= u64::from(b[0] & 0x7f) << shift;
        if b[0] & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

/// The fields of [`RegionStore`] in its serialized order (postcard writes a struct as
/// the tuple of its fields).
const STORE_FIELDS: [&str; 14] = [
    "format_version",
    "mission_hash",
    "grid",
    "qualities",
    "estimator",
    "prototypes",
    "tables",
    "module_counts",
    "probes",
    "training_value_kept",
    "training_choice_kept",
    "build_seconds",
    "choice",
    "lookahead",
];

struct ServingVisitor;

impl<'de> Visitor<'de> for ServingVisitor {
    type Value = (RegionStore, Vec<Vec<RunPolicy>>);

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a region store")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        use serde::de::Error;
        fn next<'de, T: Deserialize<'de>, A: SeqAccess<'de>>(
            seq: &mut A,
            what: &str,
        ) -> Result<T, A::Error> {
            seq.next_element()?
                .ok_or_else(|| A::Error::custom(format!("store ends before {what}")))
        }
        let format_version: u32 = next(&mut seq, STORE_FIELDS[0])?;
        let mission_hash: u64 = next(&mut seq, STORE_FIELDS[1])?;
        let grid: Grid = next(&mut seq, STORE_FIELDS[2])?;
        let qualities: usize = next(&mut seq, STORE_FIELDS[3])?;
        let estimator: Estimator = next(&mut seq, STORE_FIELDS[4])?;
        let curves = seq
            .next_element_seed(SkipCurves)?
            .ok_or_else(|| A::Error::custom("store ends before prototypes"))?;
        if curves.iter().any(|&n| n != grid.len()) {
            return Err(A::Error::custom("prototype of wrong length"));
        }
        let runs = seq
            .next_element_seed(RunsSeed {
                states: grid.len(),
                qualities,
            })?
            .ok_or_else(|| A::Error::custom("store ends before tables"))?;
        let module_counts: Vec<Vec<usize>> = next(&mut seq, STORE_FIELDS[7])?;
        let probes: Vec<Vec<Vec<usize>>> = next(&mut seq, STORE_FIELDS[8])?;
        let training_value_kept: f64 = next(&mut seq, STORE_FIELDS[9])?;
        let training_choice_kept: f64 = next(&mut seq, STORE_FIELDS[10])?;
        let build_seconds: f64 = next(&mut seq, STORE_FIELDS[11])?;
        let choice: ChoiceRule = next(&mut seq, STORE_FIELDS[12])?;
        let lookahead: Lookahead = next(&mut seq, STORE_FIELDS[13])?;
        let tables = runs
            .iter()
            .map(|region| {
                region
                    .iter()
                    .map(|r| PolicyTable {
                        levels: r.levels,
                        qualities: r.qualities,
                        states: r.states,
                        table: Vec::new(),
                    })
                    .collect()
            })
            .collect();
        let store = RegionStore {
            format_version,
            mission_hash,
            grid,
            qualities,
            estimator,
            prototypes: vec![Vec::new(); curves.len()],
            tables,
            module_counts,
            probes,
            training_value_kept,
            training_choice_kept,
            build_seconds,
            choice,
            lookahead,
            prus: Vec::new(),
            distinct: Default::default(),
        };
        Ok((store, runs))
    }
}

impl ServingStore {
    /// Load a store file to serve it ([`ServingStore`]). The same checks as
    /// [`RegionStore::load`], in two passes over the file, neither of which holds it:
    /// the checksum first, then the payload decoded value by value.
    pub fn load(path: &Path, mission: &Mission) -> Result<ServingStore, StoreError> {
        let p = || path.to_path_buf();
        let io = |source| StoreError::Io { path: p(), source };
        let malformed = |reason: String| StoreError::Malformed { path: p(), reason };
        let open = || -> Result<(BufReader<File>, u64, u64), StoreError> {
            let mut r = BufReader::with_capacity(1 << 16, File::open(path).map_err(io)?);
            let mut magic = [0u8; 8];
            if r.read_exact(&mut magic).is_err() || magic != STORE_MAGIC {
                return Err(StoreError::BadMagic { path: p() });
            }
            let header = (|| {
                Some((
                    read_varint(&mut r)?,
                    read_varint(&mut r)?,
                    read_varint(&mut r)?,
                    read_varint(&mut r)?,
                ))
            })()
            .ok_or_else(|| malformed("truncated envelope".into()))?;
            let (version, hash, checksum, len) = header;
            if version != u64::from(STORE_FORMAT_VERSION) {
                return Err(StoreError::UnsupportedVersion {
                    path: p(),
                    found: version as u32,
                    supported: STORE_FORMAT_VERSION,
                });
            }
            let expected = mission.model_hash();
            if hash != expected {
                return Err(StoreError::MissionMismatch {
                    path: p(),
                    expected,
                    found: hash,
                });
            }
            Ok((r, checksum, len))
        };
        // Pass 1: the checksum, and nothing after the payload.
        let (r, checksum, len) = open()?;
        let mut payload = r.take(len);
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        let mut buf = vec![0u8; 1 << 16];
        let mut seen = 0u64;
        loop {
            let n = payload.read(&mut buf).map_err(io)?;
            if n == 0 {
                break;
            }
            h.update(&buf[..n]);
            seen += n as u64;
        }
        let mut rest = payload.into_inner();
        if seen != len {
            return Err(malformed("truncated payload".into()));
        }
        if rest.read(&mut buf).map_err(io)? != 0 {
            return Err(malformed("trailing bytes".into()));
        }
        if h.digest() != checksum {
            return Err(StoreError::ChecksumMismatch { path: p() });
        }
        drop(buf);
        // Pass 2: the payload, value by value.
        let (r, _, len) = open()?;
        let mut de = postcard::Deserializer::from_flavor(ReadFlavor {
            r: r.take(len),
            temp: Vec::new(),
        });
        let (mut store, runs) = serde::Deserializer::deserialize_struct(
            &mut de,
            "RegionStore",
            &STORE_FIELDS,
            ServingVisitor,
        )
        .map_err(|e| malformed(e.to_string()))?;
        let left = de.finalize().map_err(|e| malformed(e.to_string()))?.limit();
        if left != 0 {
            return Err(malformed(format!("{left} trailing payload bytes")));
        }
        let expected = mission.model_hash();
        if store.mission_hash != expected || store.format_version != STORE_FORMAT_VERSION {
            return Err(malformed("payload disagrees with its envelope".into()));
        }
        if store.grid != Grid::new(mission) {
            return Err(StoreError::GridMismatch { path: p() });
        }
        store.check_serving_shape().map_err(malformed)?;
        // Which regions share a table, from the runs (equal runs <=> equal tables: a
        // table's runs are its maximal runs).
        let distinct = (0..store.module_counts.len())
            .map(|a| {
                let mut keep: Vec<u32> = Vec::new();
                for k in 0..runs.len() {
                    if !keep.iter().any(|&j| runs[j as usize][a] == runs[k][a]) {
                        keep.push(k as u32);
                    }
                }
                keep
            })
            .collect();
        let _ = store.distinct.set(distinct);
        store.prus = crate::pru::discretise(mission, &store.grid);
        Ok(ServingStore { store, runs })
    }
}

impl RegionStore {
    /// The shape checks a serving store's shells can pass (every table's shape, no
    /// bytes, no prototype curves); [`check_shape`](Self::check_shape) adds the bytes.
    fn check_serving_shape(&self) -> Result<(), String> {
        let states = self.grid.len();
        let types = self.module_counts.len();
        if self.prototypes.is_empty() || self.prototypes.len() != self.tables.len() {
            return Err("prototype and table counts differ".into());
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
            }
        }
        Ok(())
    }
}
