//! The writer. It borrows the tables (no copy until the blob is written) and can write
//! into a caller's buffer of exactly [`LibraryBuilder::encoded_len`] bytes, so the
//! compiler process can build a library directly inside a loaned shared-memory sample.

use super::checksum::{block_checksum, meta_checksum};
use super::error::LibraryError;
use super::layout::*;
use super::view::LibraryMode;

/// What a library says about itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LibraryMeta {
    pub mission_hash: u64,
    pub region: u32,
    pub epoch: u64,
    pub mode: LibraryMode,
    /// Quality levels Q of the mission.
    pub qualities: usize,
    /// Grid points per resource (the `Grid::dims` of the mission).
    pub dims: Vec<usize>,
}

/// One table to store: the solver's `PolicyTable` bytes plus what they mean.
#[derive(Debug, Clone, Copy)]
pub struct TableSpec<'a> {
    /// Plan position (exact mode) or activity type (region mode).
    pub key: u32,
    pub activity: u32,
    pub levels: usize,
    /// `table[(l * Q + q) * states + r]`, length `levels * Q * states`.
    pub table: &'a [u8],
    /// Module count per level including skip (so the largest valid index is count - 1).
    pub module_counts: &'a [usize],
}

#[derive(Debug, Clone)]
pub struct LibraryBuilder<'a> {
    meta: LibraryMeta,
    states: usize,
    tables: Vec<TableSpec<'a>>,
}

/// Where each part of one table goes.
struct Placement {
    table_offset: usize,
    max_index_offset: usize,
    sums_offset: usize,
}

/// The whole blob's layout.
struct Layout {
    tables: Vec<Placement>,
    meta_len: usize,
    total: usize,
}

impl<'a> LibraryBuilder<'a> {
    pub fn new(meta: LibraryMeta) -> Result<LibraryBuilder<'a>, LibraryError> {
        if meta.dims.is_empty() || meta.dims.len() > MAX_DIMS || meta.dims.contains(&0) {
            return Err(LibraryError::Build(format!(
                "bad grid dims {:?}",
                meta.dims
            )));
        }
        if meta.dims.iter().any(|&d| d > u32::MAX as usize) {
            return Err(LibraryError::Build("grid dim exceeds u32".into()));
        }
        if meta.qualities == 0 || meta.qualities > 256 {
            return Err(LibraryError::Build(format!(
                "bad quality count {}",
                meta.qualities
            )));
        }
        let states = meta.dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
        let states = states.ok_or_else(|| LibraryError::Build("grid too large".into()))?;
        Ok(LibraryBuilder {
            meta,
            states,
            tables: Vec::new(),
        })
    }

    /// Add a table. Keys must be added in increasing order (the reader's lookup
    /// depends on it); the table's dims and module indices are checked here so a
    /// builder never writes a blob the reader would refuse.
    pub fn add_table(&mut self, spec: TableSpec<'a>) -> Result<&mut Self, LibraryError> {
        if let Some(last) = self.tables.last() {
            if spec.key <= last.key {
                return Err(LibraryError::Build(format!(
                    "key {} added after key {}",
                    spec.key, last.key
                )));
            }
        }
        if spec.levels == 0 || spec.levels > MAX_LEVELS as usize {
            return Err(LibraryError::Build(format!(
                "bad level count {}",
                spec.levels
            )));
        }
        if spec.module_counts.len() != spec.levels {
            return Err(LibraryError::Build("module_counts length != levels".into()));
        }
        let per_level = self.meta.qualities * self.states;
        if spec.table.len() != spec.levels * per_level {
            return Err(LibraryError::Build(format!(
                "table of key {} has {} bytes, expected {}",
                spec.key,
                spec.table.len(),
                spec.levels * per_level
            )));
        }
        for (l, (&count, chunk)) in spec
            .module_counts
            .iter()
            .zip(spec.table.chunks_exact(per_level))
            .enumerate()
        {
            if count == 0 || count > 256 {
                return Err(LibraryError::Build(format!(
                    "level {l}: module count {count}"
                )));
            }
            if let Some(&bad) = chunk.iter().find(|&&m| m as usize >= count) {
                return Err(LibraryError::Build(format!(
                    "key {} level {l}: module {bad} >= module count {count}",
                    spec.key
                )));
            }
        }
        self.tables.push(spec);
        Ok(self)
    }

    fn placements(&self) -> Layout {
        let mut at = HEADER_LEN + self.tables.len() * DIR_ENTRY_LEN;
        // The metadata first (module index lists, then the block checksums), then
        // the big tables, each starting on its own cache line.
        let mut mi = Vec::with_capacity(self.tables.len());
        for t in &self.tables {
            mi.push(at);
            at += t.levels;
        }
        at = align_up(at, 8);
        let mut sums = Vec::with_capacity(self.tables.len());
        for t in &self.tables {
            sums.push(at);
            at += 8 * t.table.len().div_ceil(BLOCK_LEN);
        }
        let meta_len = at;
        let mut out = Vec::with_capacity(self.tables.len());
        for ((t, &max_index_offset), &sums_offset) in self.tables.iter().zip(&mi).zip(&sums) {
            at = align_up(at, TABLE_ALIGN);
            out.push(Placement {
                table_offset: at,
                max_index_offset,
                sums_offset,
            });
            at += t.table.len();
        }
        Layout {
            tables: out,
            meta_len,
            total: at,
        }
    }

    /// Exact size of the blob in bytes.
    pub fn encoded_len(&self) -> usize {
        self.placements().total
    }

    /// Write the blob into `out`, which must be exactly `encoded_len()` bytes (its
    /// previous contents do not matter: every byte is written).
    pub fn write_into(&self, out: &mut [u8]) -> Result<usize, LibraryError> {
        self.write(out, None)
    }

    /// [`write_into`](Self::write_into) for tables made while the blob is written:
    /// each added table's `table` stands only for its length (a slice of zeros will
    /// do), and `fill(i, dest)` writes the bytes of the `i`-th table added into their
    /// place in the blob, where they are checked against the module counts and
    /// checksummed as [`add_table`](Self::add_table) would have. A library of tables
    /// kept compressed never needs them all plain at once.
    pub fn write_into_with(
        &self,
        out: &mut [u8],
        mut fill: impl FnMut(usize, &mut [u8]),
    ) -> Result<usize, LibraryError> {
        self.write(out, Some(&mut fill))
    }

    fn write(
        &self,
        out: &mut [u8],
        mut fill: Option<&mut dyn FnMut(usize, &mut [u8])>,
    ) -> Result<usize, LibraryError> {
        let layout = self.placements();
        let (placements, total) = (&layout.tables, layout.total);
        if out.len() != total {
            return Err(LibraryError::BufferSize {
                what: "output buffer",
                needed: total as u64,
                found: out.len() as u64,
            });
        }
        out.fill(0);
        let m = &self.meta;
        out[H_MAGIC..H_MAGIC + 8].copy_from_slice(&MAGIC);
        wr_u32(out, H_VERSION, FORMAT_VERSION);
        wr_u32(out, H_HEADER_LEN, HEADER_LEN as u32);
        wr_u64(out, H_TOTAL_LEN, total as u64);
        wr_u64(out, H_MISSION_HASH, m.mission_hash);
        wr_u64(out, H_EPOCH, m.epoch);
        wr_u32(out, H_REGION, m.region);
        wr_u32(out, H_MODE, m.mode as u32);
        wr_u32(out, H_TABLE_COUNT, self.tables.len() as u32);
        wr_u32(out, H_RESOURCE_COUNT, m.dims.len() as u32);
        for (i, &d) in m.dims.iter().enumerate() {
            wr_u32(out, H_DIMS + 4 * i, d as u32);
        }
        wr_u32(out, H_QUALITIES, m.qualities as u32);
        wr_u64(out, H_STATES, self.states as u64);
        wr_u64(out, H_DIR_OFFSET, HEADER_LEN as u64);
        wr_u64(out, H_META_LEN, layout.meta_len as u64);
        wr_u32(out, H_BLOCK_LEN, BLOCK_LEN as u32);
        let per_level = self.meta.qualities * self.states;
        for (i, (t, p)) in self.tables.iter().zip(placements).enumerate() {
            let e = HEADER_LEN + i * DIR_ENTRY_LEN;
            wr_u32(out, e + E_KEY, t.key);
            wr_u32(out, e + E_ACTIVITY, t.activity);
            wr_u32(out, e + E_LEVELS, t.levels as u32);
            wr_u32(out, e + E_QUALITIES, m.qualities as u32);
            wr_u64(out, e + E_STATES, self.states as u64);
            wr_u64(out, e + E_TABLE_OFFSET, p.table_offset as u64);
            wr_u64(out, e + E_TABLE_LEN, t.table.len() as u64);
            wr_u64(out, e + E_MAX_INDEX_OFFSET, p.max_index_offset as u64);
            wr_u64(out, e + E_SUMS_OFFSET, p.sums_offset as u64);
            for (l, &c) in t.module_counts.iter().enumerate() {
                out[p.max_index_offset + l] = (c - 1) as u8;
            }
            let range = p.table_offset..p.table_offset + t.table.len();
            match fill.as_mut() {
                None => out[range.clone()].copy_from_slice(t.table),
                Some(f) => {
                    f(i, &mut out[range.clone()]);
                    for (l, (&count, chunk)) in t
                        .module_counts
                        .iter()
                        .zip(out[range.clone()].chunks_exact(per_level))
                        .enumerate()
                    {
                        if let Some(&bad) = chunk.iter().find(|&&m| m as usize >= count) {
                            return Err(LibraryError::Build(format!(
                                "key {} level {l}: module {bad} >= module count {count}",
                                t.key
                            )));
                        }
                    }
                }
            }
            let sums: Vec<u64> = out[range]
                .chunks(BLOCK_LEN)
                .enumerate()
                .map(|(b, block)| block_checksum(block, (p.table_offset + b * BLOCK_LEN) as u64))
                .collect();
            for (b, sum) in sums.into_iter().enumerate() {
                wr_u64(out, p.sums_offset + 8 * b, sum);
            }
        }
        let sum = meta_checksum(out, layout.meta_len);
        wr_u64(out, H_CHECKSUM, sum);
        Ok(total)
    }

    /// [`write_into_with`](Self::write_into_with) into a new vector.
    pub fn finish_with(&self, fill: impl FnMut(usize, &mut [u8])) -> Result<Vec<u8>, LibraryError> {
        let mut out = vec![0u8; self.encoded_len()];
        self.write_into_with(&mut out, fill)?;
        Ok(out)
    }

    /// The blob as a new vector.
    pub fn finish(&self) -> Vec<u8> {
        let mut out = vec![0u8; self.encoded_len()];
        // Cannot fail: the buffer has exactly the encoded length.
        let _ = self.write_into(&mut out);
        out
    }
}

/// Give a built blob another epoch: the header field and the metadata checksum that
/// covers it are rewritten, nothing else (table bytes and their block checksums do
/// not depend on the epoch), so the result is the blob a builder with that epoch
/// would have written. A library written ahead of its publication (an exact library
/// built on the compiler's solve thread) is stamped when the publishing loop knows
/// its epoch, without a second pass over its tables.
pub fn restamp_epoch(blob: &mut [u8], epoch: u64) -> Result<(), LibraryError> {
    if blob.len() < HEADER_LEN {
        return Err(LibraryError::Truncated {
            needed: HEADER_LEN as u64,
            found: blob.len() as u64,
        });
    }
    if blob[H_MAGIC..H_MAGIC + 8] != MAGIC {
        let mut found = [0u8; 8];
        found.copy_from_slice(&blob[H_MAGIC..H_MAGIC + 8]);
        return Err(LibraryError::BadMagic { found });
    }
    let meta_len = usize::try_from(rd_u64(blob, H_META_LEN)).unwrap_or(usize::MAX);
    wr_u64(blob, H_EPOCH, epoch);
    let sum = meta_checksum(blob, meta_len);
    wr_u64(blob, H_CHECKSUM, sum);
    Ok(())
}
