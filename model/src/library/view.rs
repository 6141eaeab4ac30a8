//! The in-place reader. [`LibraryView::parse`] validates a blob once, completely;
//! [`LibraryView::parse_lazy`] validates only the metadata (header, directory,
//! module index lists, block checksums: O(tables), not O(bytes)) and leaves each
//! table block to [`LibraryView::verify_block`] before its first use, so a switch
//! to a 10 MB library in shared memory costs microseconds. Either way every lookup
//! reads the caller's bytes where they lie, without copying a table.

use super::checksum::{block_checksum, meta_checksum};
use super::error::LibraryError;
use super::layout::*;

/// What the tables of a library are keyed by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[repr(u32)]
pub enum LibraryMode {
    /// One table per plan position (key = position): the exact OC-policies of one plan.
    ExactPerPosition = 1,
    /// One table per activity type (key = activity type) for one OC region.
    RegionPerActivity = 2,
}

impl LibraryMode {
    pub fn from_u32(v: u32) -> Option<LibraryMode> {
        match v {
            1 => Some(LibraryMode::ExactPerPosition),
            2 => Some(LibraryMode::RegionPerActivity),
            _ => None,
        }
    }
}

/// The decoded fixed header (a small copy; the tables are never copied).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LibraryHeader {
    pub magic: [u8; 8],
    pub format_version: u32,
    pub total_len: u64,
    pub checksum: u64,
    /// `Mission::model_hash()` of the mission the policies were compiled for.
    pub mission_hash: u64,
    pub epoch: u64,
    pub region: u32,
    pub mode: LibraryMode,
    pub table_count: u32,
    pub resource_count: u32,
    /// Grid points per resource; entries past `resource_count` are 0.
    pub dims: [u32; MAX_DIMS],
    pub qualities: u32,
    /// Flat resource states per (level, quality): the product of the dims.
    pub states: u64,
    pub dir_offset: u64,
    /// End of the metadata region (covered by `checksum`); tables lie after it.
    pub meta_len: u64,
    /// Table bytes per block checksum.
    pub block_len: u32,
}

impl LibraryHeader {
    pub fn dims(&self) -> &[u32] {
        &self.dims[..self.resource_count as usize]
    }
}

/// A validated library, borrowing the caller's bytes.
#[derive(Debug, Clone, Copy)]
pub struct LibraryView<'a> {
    bytes: &'a [u8],
    header: LibraryHeader,
}

/// One decision table, read in place: decision at `(l, q, r)` is
/// `table[(l * qualities + q) * states + r]` (the solver's `PolicyTable` layout).
#[derive(Debug, Clone, Copy)]
pub struct TableView<'a> {
    /// Position in the directory (what [`LibraryView::verify_block`] takes).
    pub index: usize,
    pub key: u32,
    pub activity: u32,
    pub levels: usize,
    pub qualities: usize,
    pub states: usize,
    table: &'a [u8],
    max_index: &'a [u8],
}

impl<'a> TableView<'a> {
    /// Module to run at level `level` (0-based: levels done so far), quality `q`,
    /// flat resources `r_flat`; `None` when any index is out of range.
    #[inline]
    pub fn decide(&self, level: usize, q: usize, r_flat: usize) -> Option<u8> {
        self.cell(level, q, r_flat).and_then(|i| self.at(i))
    }

    /// Byte index of the decision at `(level, q, r_flat)` in the table; `None` when
    /// any index is out of range. `index / block_len` is its block.
    #[inline]
    pub fn cell(&self, level: usize, q: usize, r_flat: usize) -> Option<usize> {
        if level >= self.levels || q >= self.qualities || r_flat >= self.states {
            return None;
        }
        Some((level * self.qualities + q) * self.states + r_flat)
    }

    /// The decision byte at index `i` (see [`TableView::cell`]).
    #[inline]
    pub fn at(&self, i: usize) -> Option<u8> {
        self.table.get(i).copied()
    }

    /// The raw table bytes (levels * qualities * states).
    pub fn bytes(&self) -> &'a [u8] {
        self.table
    }

    /// Largest module index of each level (module count including skip, minus one).
    pub fn max_module_index(&self) -> &'a [u8] {
        self.max_index
    }
}

fn header_field(field: &'static str, value: u64) -> LibraryError {
    LibraryError::BadHeaderField { field, value }
}

impl<'a> LibraryView<'a> {
    /// Validate everything, then give in-place access: [`LibraryView::parse_lazy`],
    /// then every block of every table ([`LibraryView::verify_block`]) and the zero
    /// padding between them, so every byte of the blob is checked. Never panics.
    pub fn parse(bytes: &'a [u8]) -> Result<LibraryView<'a>, LibraryError> {
        let view = Self::parse_lazy(bytes)?;
        for t in 0..view.table_count() {
            for b in 0..view.block_count(t) {
                view.verify_block(t, b)?;
            }
        }
        view.check_padding()?;
        Ok(view)
    }

    /// Validate the metadata only. Checks, in order: length, magic, version, the
    /// metadata checksum, every header field, the directory and, for each table,
    /// its dims, alignment and the bounds of its table, module index list and
    /// block checksums. The table bytes themselves are not read: call
    /// [`LibraryView::verify_block`] before the first decision from a block (a
    /// lookup in an unverified block may name a module that does not exist, never
    /// read out of bounds). Never panics.
    pub fn parse_lazy(bytes: &'a [u8]) -> Result<LibraryView<'a>, LibraryError> {
        let found = bytes.len() as u64;
        if bytes.len() < HEADER_LEN {
            return Err(LibraryError::Truncated {
                needed: HEADER_LEN as u64,
                found,
            });
        }
        let mut magic = [0u8; 8];
        magic.copy_from_slice(&bytes[H_MAGIC..H_MAGIC + 8]);
        if magic != MAGIC {
            return Err(LibraryError::BadMagic { found: magic });
        }
        let format_version = rd_u32(bytes, H_VERSION);
        if format_version != FORMAT_VERSION {
            return Err(LibraryError::UnsupportedVersion {
                found: format_version,
                supported: FORMAT_VERSION,
            });
        }
        let total_len = rd_u64(bytes, H_TOTAL_LEN);
        if total_len > found {
            return Err(LibraryError::Truncated {
                needed: total_len,
                found,
            });
        }
        if total_len != found {
            return Err(LibraryError::LengthMismatch {
                header: total_len,
                found,
            });
        }
        let meta_len = rd_u64(bytes, H_META_LEN);
        if meta_len < HEADER_LEN as u64 || meta_len > total_len {
            return Err(header_field("meta_len", meta_len));
        }
        // The checksum comes before any other field is believed: past this point a
        // bad value means a writer bug, not corruption.
        let stored = rd_u64(bytes, H_CHECKSUM);
        let computed = meta_checksum(bytes, meta_len as usize);
        if stored != computed {
            return Err(LibraryError::ChecksumMismatch { stored, computed });
        }
        let header_len = rd_u32(bytes, H_HEADER_LEN);
        if header_len as usize != HEADER_LEN {
            return Err(header_field("header_len", header_len as u64));
        }
        let mode_raw = rd_u32(bytes, H_MODE);
        let mode = LibraryMode::from_u32(mode_raw).ok_or(LibraryError::UnknownMode(mode_raw))?;
        let resource_count = rd_u32(bytes, H_RESOURCE_COUNT);
        if resource_count == 0 || resource_count as usize > MAX_DIMS {
            return Err(header_field("resource_count", resource_count as u64));
        }
        let mut dims = [0u32; MAX_DIMS];
        let mut states: u64 = 1;
        for (i, d) in dims.iter_mut().enumerate() {
            *d = rd_u32(bytes, H_DIMS + 4 * i);
            let used = i < resource_count as usize;
            if used && *d == 0 || !used && *d != 0 {
                return Err(header_field("dims", *d as u64));
            }
            if used {
                states = states
                    .checked_mul(*d as u64)
                    .ok_or(header_field("dims", *d as u64))?;
            }
        }
        if rd_u64(bytes, H_STATES) != states {
            return Err(header_field("states", rd_u64(bytes, H_STATES)));
        }
        let qualities = rd_u32(bytes, H_QUALITIES);
        if qualities == 0 || qualities > 256 {
            return Err(header_field("qualities", qualities as u64));
        }
        let block_len = rd_u32(bytes, H_BLOCK_LEN);
        if !block_len.is_power_of_two() || !(MIN_BLOCK_LEN..=MAX_BLOCK_LEN).contains(&block_len) {
            return Err(header_field("block_len", block_len as u64));
        }
        if rd_u32(bytes, H_RESERVED0) != 0 || bytes[H_RESERVED1..HEADER_LEN].iter().any(|&b| b != 0)
        {
            return Err(header_field("reserved", 1));
        }
        let table_count = rd_u32(bytes, H_TABLE_COUNT);
        let dir_offset = rd_u64(bytes, H_DIR_OFFSET);
        let dir_len = table_count as u64 * DIR_ENTRY_LEN as u64;
        if dir_offset < HEADER_LEN as u64
            || dir_offset
                .checked_add(dir_len)
                .is_none_or(|end| end > meta_len)
        {
            return Err(LibraryError::DirectoryOutOfBounds {
                offset: dir_offset,
                len: dir_len,
                total: total_len,
            });
        }
        let header = LibraryHeader {
            magic,
            format_version,
            total_len,
            checksum: stored,
            mission_hash: rd_u64(bytes, H_MISSION_HASH),
            epoch: rd_u64(bytes, H_EPOCH),
            region: rd_u32(bytes, H_REGION),
            mode,
            table_count,
            resource_count,
            dims,
            qualities,
            states,
            dir_offset,
            meta_len,
            block_len,
        };
        let view = LibraryView { bytes, header };
        let mut previous: Option<u32> = None;
        for t in 0..table_count {
            let key = view.check_entry(t)?;
            if let Some(p) = previous {
                if key <= p {
                    return Err(LibraryError::KeysNotIncreasing {
                        table: t,
                        key,
                        previous: p,
                    });
                }
            }
            previous = Some(key);
        }
        Ok(view)
    }

    fn entry_at(&self, t: u32) -> usize {
        self.header.dir_offset as usize + t as usize * DIR_ENTRY_LEN
    }

    /// Validate directory entry `t`: dims, alignment, bounds (tables after the
    /// metadata, their module index lists and block checksums inside it); returns
    /// its key. Reads no table byte.
    fn check_entry(&self, t: u32) -> Result<u32, LibraryError> {
        let b = self.bytes;
        let e = self.entry_at(t);
        let total = self.header.total_len;
        let meta = self.header.meta_len;
        let dims_err = |field, found: u64, expected: u64| LibraryError::TableDims {
            table: t,
            field,
            found,
            expected,
        };
        let levels = rd_u32(b, e + E_LEVELS);
        if levels == 0 || levels > MAX_LEVELS {
            return Err(dims_err("levels", levels as u64, MAX_LEVELS as u64));
        }
        let qualities = rd_u32(b, e + E_QUALITIES);
        if qualities != self.header.qualities {
            return Err(dims_err(
                "qualities",
                qualities as u64,
                self.header.qualities as u64,
            ));
        }
        let states = rd_u64(b, e + E_STATES);
        if states != self.header.states {
            return Err(dims_err("states", states, self.header.states));
        }
        let per_level = qualities as u64 * states;
        let expected_len = per_level.checked_mul(levels as u64).ok_or(dims_err(
            "table_len",
            u64::MAX,
            u64::MAX,
        ))?;
        let table_len = rd_u64(b, e + E_TABLE_LEN);
        if table_len != expected_len {
            return Err(dims_err("table_len", table_len, expected_len));
        }
        let offset = rd_u64(b, e + E_TABLE_OFFSET);
        if !offset.is_multiple_of(TABLE_ALIGN as u64) {
            return Err(LibraryError::Misaligned {
                table: t,
                offset,
                align: TABLE_ALIGN as u64,
            });
        }
        let within = |lo: u64, hi: u64, off: u64, len: u64| {
            off >= lo && off.checked_add(len).is_some_and(|end| end <= hi)
        };
        if !within(meta, total, offset, table_len) {
            return Err(LibraryError::TableOutOfBounds {
                table: t,
                what: "table",
                offset,
                len: table_len,
                total,
            });
        }
        let mi_offset = rd_u64(b, e + E_MAX_INDEX_OFFSET);
        if !within(HEADER_LEN as u64, meta, mi_offset, levels as u64) {
            return Err(LibraryError::TableOutOfBounds {
                table: t,
                what: "module index list",
                offset: mi_offset,
                len: levels as u64,
                total,
            });
        }
        let sums_offset = rd_u64(b, e + E_SUMS_OFFSET);
        let sums_len = 8 * table_len.div_ceil(self.header.block_len as u64);
        if !within(HEADER_LEN as u64, meta, sums_offset, sums_len) {
            return Err(LibraryError::TableOutOfBounds {
                table: t,
                what: "block checksums",
                offset: sums_offset,
                len: sums_len,
                total,
            });
        }
        Ok(rd_u32(b, e + E_KEY))
    }

    /// Blocks of table `t` (0 when there is no such table).
    pub fn block_count(&self, t: usize) -> usize {
        self.table_at(t)
            .map(|v| v.table.len().div_ceil(self.block_len()))
            .unwrap_or(0)
    }

    /// Table bytes per block.
    pub fn block_len(&self) -> usize {
        self.header.block_len as usize
    }

    /// Verify block `block` of table `t`: its checksum, and that every decision in
    /// it names a module its level has (so a decision can be used without
    /// re-checking it). O(block_len).
    pub fn verify_block(&self, t: usize, block: usize) -> Result<(), LibraryError> {
        let oob = |what| LibraryError::TableOutOfBounds {
            table: t as u32,
            what,
            offset: block as u64,
            len: self.header.block_len as u64,
            total: self.header.total_len,
        };
        let view = self.table_at(t).ok_or(oob("table"))?;
        let bl = self.block_len();
        let start = block.checked_mul(bl).filter(|&s| s < view.table.len());
        let start = start.ok_or(oob("block"))?;
        let end = (start + bl).min(view.table.len());
        let e = self.entry_at(t as u32);
        let offset = rd_u64(self.bytes, e + E_TABLE_OFFSET) + start as u64;
        let sums = rd_u64(self.bytes, e + E_SUMS_OFFSET) as usize;
        let stored = self
            .bytes
            .get(sums + 8 * block..sums + 8 * block + 8)
            .map(|s| rd_u64(s, 0))
            .ok_or(oob("block checksums"))?;
        let computed = block_checksum(&view.table[start..end], offset);
        if stored != computed {
            return Err(LibraryError::BlockChecksumMismatch {
                table: t as u32,
                block: block as u64,
                stored,
                computed,
            });
        }
        let per_level = view.qualities * view.states;
        let mut at = start;
        while at < end {
            let level = at / per_level;
            let stop = ((level + 1) * per_level).min(end);
            let found = view.table[at..stop].iter().fold(0u8, |a, &x| a.max(x));
            let max = view.max_index.get(level).copied().ok_or(oob("level"))?;
            if found > max {
                return Err(LibraryError::ModuleOutOfRange {
                    table: t as u32,
                    level: level as u32,
                    found,
                    max,
                });
            }
            at = stop;
        }
        Ok(())
    }

    /// Every byte outside the metadata and the tables must be zero (alignment
    /// padding), so that a full parse leaves no byte unchecked.
    fn check_padding(&self) -> Result<(), LibraryError> {
        let mut spans: Vec<(usize, usize)> = (0..self.table_count())
            .filter_map(|t| self.table_at(t))
            .map(|v| {
                let start = v.table.as_ptr() as usize - self.bytes.as_ptr() as usize;
                (start, start + v.table.len())
            })
            .collect();
        spans.sort_unstable();
        let mut at = self.header.meta_len as usize;
        for (start, end) in spans
            .into_iter()
            .chain([(self.bytes.len(), self.bytes.len())])
        {
            if let Some(i) = self.bytes[at.min(start)..start]
                .iter()
                .position(|&b| b != 0)
            {
                return Err(LibraryError::PaddingNotZero {
                    offset: (at + i) as u64,
                });
            }
            at = at.max(end);
        }
        Ok(())
    }

    pub fn header(&self) -> &LibraryHeader {
        &self.header
    }

    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Refuse a library built for another mission model.
    pub fn expect_mission(&self, hash: u64) -> Result<(), LibraryError> {
        if self.header.mission_hash != hash {
            return Err(LibraryError::MissionMismatch {
                expected: hash,
                found: self.header.mission_hash,
            });
        }
        Ok(())
    }

    pub fn table_count(&self) -> usize {
        self.header.table_count as usize
    }

    /// Table `t` of the directory (0-based), in key order.
    pub fn table_at(&self, t: usize) -> Option<TableView<'a>> {
        if t >= self.table_count() {
            return None;
        }
        let b = self.bytes;
        let e = self.entry_at(t as u32);
        let levels = rd_u32(b, e + E_LEVELS) as usize;
        let offset = rd_u64(b, e + E_TABLE_OFFSET) as usize;
        let len = rd_u64(b, e + E_TABLE_LEN) as usize;
        let mi = rd_u64(b, e + E_MAX_INDEX_OFFSET) as usize;
        // parse_lazy() checked these ranges; `get` keeps this panic-free regardless.
        Some(TableView {
            index: t,
            key: rd_u32(b, e + E_KEY),
            activity: rd_u32(b, e + E_ACTIVITY),
            levels,
            qualities: self.header.qualities as usize,
            states: self.header.states as usize,
            table: b.get(offset..offset + len)?,
            max_index: b.get(mi..mi + levels)?,
        })
    }

    fn key_at(&self, t: usize) -> u32 {
        rd_u32(self.bytes, self.entry_at(t as u32) + E_KEY)
    }

    /// The table with key `key`: O(1) when keys are dense from 0 (the usual case),
    /// binary search otherwise.
    pub fn table_for_key(&self, key: u32) -> Option<TableView<'a>> {
        let n = self.table_count();
        let k = key as usize;
        if k < n && self.key_at(k) == key {
            return self.table_at(k);
        }
        let (mut lo, mut hi) = (0usize, n);
        while lo < hi {
            let mid = (lo + hi) / 2;
            match self.key_at(mid).cmp(&key) {
                std::cmp::Ordering::Equal => return self.table_at(mid),
                std::cmp::Ordering::Less => lo = mid + 1,
                std::cmp::Ordering::Greater => hi = mid,
            }
        }
        None
    }

    /// Exact mode: the table of plan position `plan_position`.
    pub fn table_for_position(&self, plan_position: usize) -> Option<TableView<'a>> {
        if self.header.mode != LibraryMode::ExactPerPosition {
            return None;
        }
        self.table_for_key(u32::try_from(plan_position).ok()?)
    }

    /// Region mode: the table of activity type `activity_type` in this library's region.
    pub fn table_for_activity(&self, activity_type: usize) -> Option<TableView<'a>> {
        if self.header.mode != LibraryMode::RegionPerActivity {
            return None;
        }
        self.table_for_key(u32::try_from(activity_type).ok()?)
    }
}
