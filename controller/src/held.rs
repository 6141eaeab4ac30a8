//! The library in force, held where it lies: the shared-memory sample the compiler
//! published (or a buffer loaded from the on-disk store), read in place for every
//! decision.
//!
//! Validation is split so a switch costs O(metadata), not O(size): on arrival the
//! metadata (header, directory, module index lists, block checksums) is verified and
//! every table checked against the mission; each block of table bytes (16 KiB) is
//! verified (checksum and module indices) before the first decision read from it,
//! and a verified bit per block remembers it. A block that fails marks the whole
//! library corrupt: it answers no more decisions and the controller drops it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use rover_model::library::{LibraryError, LibraryMode, LibraryView};
use rover_model::{Grid, Mission, MAX_RESOURCES};
use rover_transport::msg::{
    DecisionRequest, DecisionResponse, DecisionStatus, LibraryHeaderMsg, MsgError,
};
use rover_transport::LibrarySample;

/// Why a library was refused (it is then never served).
#[derive(Debug, thiserror::Error)]
pub enum HoldError {
    #[error("library header: {0}")]
    Header(#[from] MsgError),
    #[error("library blob: {0}")]
    Blob(#[from] LibraryError),
    #[error("library does not fit the mission: {0}")]
    Mismatch(String),
}

/// The memory a held library lives in. Both keep their bytes at a fixed address
/// while the value moves (shared memory; a heap buffer).
enum Backing {
    Shm(LibrarySample),
    Heap(Vec<u8>),
}

impl Backing {
    fn bytes(&self) -> &[u8] {
        match self {
            Backing::Shm(s) => s.payload(),
            Backing::Heap(v) => v,
        }
    }
}

/// Grid geometry for the allocation-free hot path.
#[derive(Debug, Clone, Copy)]
struct Geometry {
    n: usize,
    steps: [u64; MAX_RESOURCES],
    dims: [usize; MAX_RESOURCES],
    strides: [usize; MAX_RESOURCES],
}

impl Geometry {
    fn new(grid: &Grid) -> Geometry {
        let mut g = Geometry {
            n: grid.dims.len().min(MAX_RESOURCES),
            steps: [1; MAX_RESOURCES],
            dims: [1; MAX_RESOURCES],
            strides: [0; MAX_RESOURCES],
        };
        for i in 0..g.n {
            g.steps[i] = grid.steps[i].max(1);
            g.dims[i] = grid.dims[i];
            g.strides[i] = grid.strides[i];
        }
        g
    }

    /// `Grid::flat(Grid::point(r))` without allocating.
    #[inline]
    fn flat(&self, r: &[u64; MAX_RESOURCES]) -> usize {
        let mut flat = 0;
        let axes = r.iter().zip(&self.steps).zip(&self.dims).zip(&self.strides);
        for (((&amount, &step), &dim), &stride) in axes.take(self.n) {
            let p = ((amount / step) as usize).min(dim - 1);
            flat += p * stride;
        }
        flat
    }
}

/// A validated library and the memory it lives in.
pub struct HeldLibrary {
    // SAFETY invariant: `view` borrows `backing`'s bytes. Fields drop in declaration
    // order, so the view goes before the memory it points into; the bytes never
    // move (shared-memory mapping or heap buffer) and are never written after send.
    view: LibraryView<'static>,
    backing: Backing,
    header: LibraryHeaderMsg,
    geometry: Geometry,
    /// First bit of each table's blocks in `verified`.
    block_base: Vec<usize>,
    /// One bit per table block: verified (checksum and module indices).
    verified: Vec<AtomicU64>,
    /// A block failed its verification: serve nothing more from this library.
    corrupt: AtomicBool,
    /// Where it came from, for logs.
    pub source: &'static str,
}

impl std::fmt::Debug for HeldLibrary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeldLibrary")
            .field("header", &self.header)
            .field("source", &self.source)
            .finish()
    }
}

impl HeldLibrary {
    /// Validate a sample from the compiler: its header, the blob's metadata (magic,
    /// version, metadata checksum, bounds), and that every table fits `mission`.
    /// Table blocks are verified on first use.
    pub fn from_sample(
        sample: LibrarySample,
        mission: &Mission,
        hash: u64,
        grid: &Grid,
    ) -> Result<Self, HoldError> {
        let header = *sample.user_header();
        header.validate(hash, sample.payload().len())?;
        Self::hold(
            Backing::Shm(sample),
            header,
            mission,
            hash,
            grid,
            "shared memory",
            false,
        )
    }

    /// Validate a blob loaded from the library store; `plan_version` as recorded by
    /// the compiler next to it.
    pub fn from_bytes(
        blob: Vec<u8>,
        plan_version: u64,
        mission: &Mission,
        hash: u64,
        grid: &Grid,
    ) -> Result<Self, HoldError> {
        let view = LibraryView::parse(&blob)?;
        let h = *view.header();
        let header = LibraryHeaderMsg::new(
            h.mode as u32,
            h.mission_hash,
            h.epoch,
            plan_version,
            blob.len(),
            h.region,
        );
        header.validate(hash, blob.len())?;
        Self::hold(
            Backing::Heap(blob),
            header,
            mission,
            hash,
            grid,
            "library store",
            // parse() above verified every block already.
            true,
        )
    }

    fn hold(
        backing: Backing,
        header: LibraryHeaderMsg,
        mission: &Mission,
        hash: u64,
        grid: &Grid,
        source: &'static str,
        all_verified: bool,
    ) -> Result<Self, HoldError> {
        let all = backing.bytes();
        let bytes = all.get(..header.blob_len as usize).ok_or_else(|| {
            HoldError::Mismatch(format!(
                "blob length {} > payload {}",
                header.blob_len,
                all.len()
            ))
        })?;
        // SAFETY: `bytes` points into `backing`, which is stored in the same struct as
        // the view and outlives it (field drop order, see the struct). The memory does
        // not move when `backing` moves: it is a shared-memory mapping held by the
        // sample, or a Vec's heap buffer that is never resized. Nothing writes to it.
        let bytes: &'static [u8] =
            unsafe { std::slice::from_raw_parts(bytes.as_ptr(), bytes.len()) };
        let view = LibraryView::parse_lazy(bytes)?;
        view.expect_mission(hash)?;
        check_fits(&view, &header, mission, grid)?;
        let mut block_base = Vec::with_capacity(view.table_count());
        let mut bits = 0;
        for t in 0..view.table_count() {
            block_base.push(bits);
            bits += view.block_count(t);
        }
        let fill = if all_verified { u64::MAX } else { 0 };
        let verified = (0..bits.div_ceil(64))
            .map(|_| AtomicU64::new(fill))
            .collect();
        Ok(HeldLibrary {
            view,
            backing,
            header,
            geometry: Geometry::new(grid),
            block_base,
            verified,
            corrupt: AtomicBool::new(false),
            source,
        })
    }

    pub fn epoch(&self) -> u64 {
        self.header.epoch
    }

    /// A copy of this library on the heap (its shared-memory sample can then be given
    /// back). Already checked against the mission; the verified blocks stay verified.
    pub fn to_heap(&self) -> Result<HeldLibrary, HoldError> {
        let blob = self.backing.bytes()[..self.header.blob_len as usize].to_vec();
        let backing = Backing::Heap(blob);
        let bytes = backing.bytes();
        // SAFETY: as in `hold`: the view borrows the heap buffer owned by the same
        // struct, declared after it, never resized or written.
        let bytes: &'static [u8] =
            unsafe { std::slice::from_raw_parts(bytes.as_ptr(), bytes.len()) };
        let view = LibraryView::parse_lazy(bytes)?;
        Ok(HeldLibrary {
            view,
            backing,
            header: self.header,
            geometry: self.geometry,
            block_base: self.block_base.clone(),
            verified: self
                .verified
                .iter()
                .map(|w| AtomicU64::new(w.load(Ordering::Relaxed)))
                .collect(),
            corrupt: AtomicBool::new(self.is_corrupt()),
            source: self.source,
        })
    }

    pub fn region(&self) -> u32 {
        self.header.region
    }

    pub fn plan_version(&self) -> u64 {
        self.header.plan_version
    }

    pub fn mode(&self) -> LibraryMode {
        self.view.header().mode
    }

    pub fn len(&self) -> usize {
        self.backing.bytes().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A table block failed verification: drop this library.
    pub fn is_corrupt(&self) -> bool {
        self.corrupt.load(Ordering::Relaxed)
    }

    /// Whether block `block` of table `t` may be read: verified now or before.
    /// Single-threaded use; the atomics only make the bits shareable.
    #[inline]
    fn block_ok(&self, t: usize, block: usize) -> bool {
        if self.is_corrupt() {
            return false;
        }
        let Some(bit) = self.block_base.get(t).map(|b| b + block) else {
            return false;
        };
        let Some(word) = self.verified.get(bit / 64) else {
            return false;
        };
        let mask = 1u64 << (bit % 64);
        if word.load(Ordering::Relaxed) & mask != 0 {
            return true;
        }
        match self.view.verify_block(t, block) {
            Ok(()) => {
                word.fetch_or(mask, Ordering::Relaxed);
                true
            }
            Err(e) => {
                self.corrupt.store(true, Ordering::Relaxed);
                tracing::error!(
                    "library epoch {} from {} is corrupt, no longer served: {e}",
                    self.header.epoch,
                    self.source
                );
                false
            }
        }
    }

    /// The module for a request already validated against the mission. Never
    /// allocates; never computes a policy.
    #[inline]
    pub fn decide(&self, req: &DecisionRequest) -> DecisionResponse {
        let (epoch, region) = (self.header.epoch, self.header.region);
        let table = match self.view.header().mode {
            LibraryMode::ExactPerPosition => {
                if self.header.plan_version != req.plan_version {
                    return DecisionResponse::new(req, DecisionStatus::StalePlan, epoch, region, 0);
                }
                self.view.table_for_position(req.plan_position as usize)
            }
            LibraryMode::RegionPerActivity => self.view.table_for_activity(req.activity as usize),
        };
        let Some(table) = table.filter(|t| t.activity == req.activity) else {
            return DecisionResponse::new(req, DecisionStatus::NoTable, epoch, region, 0);
        };
        let flat = self.geometry.flat(&req.resources);
        let Some(cell) = table.cell(req.level as usize, req.quality as usize, flat) else {
            return DecisionResponse::new(req, DecisionStatus::NoTable, epoch, region, 0);
        };
        if !self.block_ok(table.index, cell / self.view.block_len()) {
            return DecisionResponse::new(req, DecisionStatus::NoLibrary, epoch, region, 0);
        }
        match table.at(cell) {
            Some(m) => DecisionResponse::new(req, DecisionStatus::Ok, epoch, region, m as u32),
            None => DecisionResponse::new(req, DecisionStatus::NoTable, epoch, region, 0),
        }
    }
}

/// Every table must match the mission: grid, quality levels, its activity's level
/// count and module counts (the blob only checks itself).
fn check_fits(
    view: &LibraryView<'_>,
    header: &LibraryHeaderMsg,
    mission: &Mission,
    grid: &Grid,
) -> Result<(), HoldError> {
    let h = view.header();
    if h.epoch != header.epoch || h.mode as u32 != header.mode || h.region != header.region {
        return Err(HoldError::Mismatch(
            "sample header disagrees with the blob header".into(),
        ));
    }
    let dims: Vec<usize> = h.dims().iter().map(|&d| d as usize).collect();
    if dims != grid.dims {
        return Err(HoldError::Mismatch(format!(
            "grid {:?}, mission grid {:?}",
            dims, grid.dims
        )));
    }
    if h.qualities as usize != mission.quality_levels {
        return Err(HoldError::Mismatch(format!(
            "{} quality levels, mission has {}",
            h.qualities, mission.quality_levels
        )));
    }
    for t in 0..view.table_count() {
        let table = view
            .table_at(t)
            .ok_or_else(|| HoldError::Mismatch(format!("table {t} missing")))?;
        let activity = mission
            .activities
            .get(table.activity as usize)
            .ok_or_else(|| {
                HoldError::Mismatch(format!("table {t}: activity {} unknown", table.activity))
            })?;
        if h.mode == LibraryMode::RegionPerActivity && table.key != table.activity {
            return Err(HoldError::Mismatch(format!(
                "table {t}: key {} != activity {}",
                table.key, table.activity
            )));
        }
        if table.levels != activity.levels.len() {
            return Err(HoldError::Mismatch(format!(
                "table {t}: {} levels, activity {} has {}",
                table.levels,
                activity.name,
                activity.levels.len()
            )));
        }
        for (l, (&max, level)) in table
            .max_module_index()
            .iter()
            .zip(&activity.levels)
            .enumerate()
        {
            if max as usize >= level.module_count() {
                return Err(HoldError::Mismatch(format!(
                    "table {t} level {l}: module {max} but the level has {}",
                    level.module_count()
                )));
            }
        }
    }
    Ok(())
}
