//! Byte layout of the policy library blob: every offset and size in one place, so the
//! writer ([`super::builder`]) and the reader ([`super::view`]) cannot disagree.
//! README.md beside this file explains the layout in prose.

/// First 8 bytes of every library blob.
pub const MAGIC: [u8; 8] = *b"ROVERLIB";
/// The only format this reader understands. Bump on any layout change; a reader
/// refuses every other version rather than guessing.
pub const FORMAT_VERSION: u32 = 2;

/// Size of the fixed header.
pub const HEADER_LEN: usize = 128;
/// Size of one table directory entry.
pub const DIR_ENTRY_LEN: usize = 56;
/// Bytes of table covered by one block checksum. A reader that validates lazily
/// checks one block (XXH3 plus the module-index scan, a few microseconds) before
/// its first decision from it, instead of the whole blob at switch time.
pub const BLOCK_LEN: usize = 16 * 1024;
/// Bounds a reader accepts for the header's block length (a power of two).
pub const MIN_BLOCK_LEN: u32 = 64;
pub const MAX_BLOCK_LEN: u32 = 1 << 24;
/// Alignment of every decision table (a cache line, so a table never shares its first
/// line with metadata and the controller's reads start on a line).
pub const TABLE_ALIGN: usize = 64;
/// Most resources a grid can have (docs/mission-format.md).
pub const MAX_DIMS: usize = 4;
/// Most levels a table may declare: far above any real PRU, low enough that a
/// corrupted count cannot make the reader do unbounded work before the bounds check.
pub const MAX_LEVELS: u32 = 4096;

// Header field offsets (all little endian).
pub const H_MAGIC: usize = 0; // [u8; 8]
pub const H_VERSION: usize = 8; // u32
pub const H_HEADER_LEN: usize = 12; // u32
pub const H_TOTAL_LEN: usize = 16; // u64
pub const H_CHECKSUM: usize = 24; // u64: checksum of the metadata region
/// The metadata checksum covers `[0, H_CHECKSUM)` and `[CHECKSUM_REST, meta_len)`:
/// header, directory, module index lists and block checksums. Table bytes are
/// covered by their block checksums.
pub const CHECKSUM_REST: usize = 32;
pub const H_MISSION_HASH: usize = 32; // u64
pub const H_EPOCH: usize = 40; // u64
pub const H_REGION: usize = 48; // u32
pub const H_MODE: usize = 52; // u32
pub const H_TABLE_COUNT: usize = 56; // u32
pub const H_RESOURCE_COUNT: usize = 60; // u32
pub const H_DIMS: usize = 64; // [u32; 4], unused dims are 0
pub const H_QUALITIES: usize = 80; // u32
pub const H_RESERVED0: usize = 84; // u32, zero
pub const H_STATES: usize = 88; // u64 = product of dims
pub const H_DIR_OFFSET: usize = 96; // u64
pub const H_META_LEN: usize = 104; // u64: end of the metadata region (tables start after it)
pub const H_BLOCK_LEN: usize = 112; // u32: table bytes per block checksum
pub const H_RESERVED1: usize = 116; // [u8; 12], zero

// Directory entry field offsets, relative to the entry.
pub const E_KEY: usize = 0; // u32: plan position (exact mode) or activity type (region mode)
pub const E_ACTIVITY: usize = 4; // u32: activity type of the table
pub const E_LEVELS: usize = 8; // u32
pub const E_QUALITIES: usize = 12; // u32
pub const E_STATES: usize = 16; // u64
pub const E_TABLE_OFFSET: usize = 24; // u64
pub const E_TABLE_LEN: usize = 32; // u64 = levels * qualities * states
pub const E_MAX_INDEX_OFFSET: usize = 40; // u64: `levels` bytes, largest module index per level
pub const E_SUMS_OFFSET: usize = 48; // u64: ceil(table_len / block_len) u64 block checksums

pub fn align_up(x: usize, a: usize) -> usize {
    x.div_ceil(a) * a
}

pub fn rd_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

pub fn rd_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

pub fn wr_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

pub fn wr_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}
