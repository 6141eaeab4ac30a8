//! The checksums: XXH3-64 over the metadata region (header, directory, module
//! index lists, block checksums; every byte but the checksum field itself), and one
//! XXH3-64 per block of table bytes.
//!
//! Why blocks: the controller switches to a new library of up to 10 MB within a
//! 1 ms budget. Hashing the whole blob at switch time costs about that
//! much on its own, so a switch validates the metadata (O(header + directory)) and
//! each table block is verified before its first use (see `LibraryView::verify_block`);
//! a full parse (files on disk) still verifies every block, so every byte of a blob
//! is covered either way. XXH3 because it runs at tens of GB/s; it is not
//! cryptographic: it guards against corruption (a flipped bit, a torn or truncated
//! write), not against an adversary.

use xxhash_rust::xxh3::{xxh3_64, xxh3_64_with_seed};

use super::layout::{rd_u64, CHECKSUM_REST, HEADER_LEN, H_CHECKSUM, H_META_LEN};

/// Checksum of the metadata region `[0, meta_len)` minus the checksum field.
/// `meta_len` is clamped to `[HEADER_LEN, blob.len()]`; the blob must be at least
/// `HEADER_LEN` long.
pub fn meta_checksum(blob: &[u8], meta_len: usize) -> u64 {
    let end = meta_len.clamp(HEADER_LEN, blob.len().max(HEADER_LEN));
    // Two one-shot hashes chained through the seed: as strong as one pass with the
    // field zeroed, and it needs no copy.
    let head = xxh3_64(&blob[..H_CHECKSUM]);
    xxh3_64_with_seed(&blob[CHECKSUM_REST..end], head)
}

/// [`meta_checksum`] with the blob's own `meta_len` field.
pub fn blob_checksum(blob: &[u8]) -> u64 {
    let meta_len = usize::try_from(rd_u64(blob, H_META_LEN)).unwrap_or(usize::MAX);
    meta_checksum(blob, meta_len)
}

/// Checksum of one block of table bytes starting at `offset` in the blob (the
/// offset seeds the hash, so a block copied to another place does not verify).
pub fn block_checksum(block: &[u8], offset: u64) -> u64 {
    xxh3_64_with_seed(block, offset)
}
