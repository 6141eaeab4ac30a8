//! The blob checksum: XXH3-64 over every byte except the checksum field itself.
//!
//! XXH3 rather than a CRC because the controller verifies a whole library (up to
//! 10 MB) on every refresh inside a < 1 ms budget (issue 7): XXH3 runs at tens of
//! GB/s, a table-less CRC at a few. It is not cryptographic: it guards against
//! corruption (a flipped bit, a torn or truncated write), not against an adversary.

use xxhash_rust::xxh3::{xxh3_64, xxh3_64_with_seed};

use super::layout::{CHECKSUM_REST, H_CHECKSUM};

/// Checksum of a blob whose length is at least the header length.
pub fn blob_checksum(blob: &[u8]) -> u64 {
    // Two one-shot hashes chained through the seed: as strong as one pass over the
    // blob with the field zeroed, and it needs no copy of the blob.
    let head = xxh3_64(&blob[..H_CHECKSUM]);
    xxh3_64_with_seed(&blob[CHECKSUM_REST..], head)
}
