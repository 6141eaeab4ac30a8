//! Library format tests: round trip, corruption of every bit, truncation, mission
//! check, file save/load, and a proptest fuzz of the loader.

use super::*;
use proptest::prelude::*;

/// A small library with two tables of different level counts; decisions follow a
/// pattern so a misplaced byte would be seen.
fn sample(mode: LibraryMode) -> (Vec<u8>, Vec<Vec<u8>>) {
    let dims = vec![3usize, 4];
    let q = 3usize;
    let states = 12;
    let counts_a = vec![2usize, 3];
    let counts_b = vec![3usize, 2, 4];
    let mk = |levels: usize, counts: &[usize], salt: usize| -> Vec<u8> {
        (0..levels * q * states)
            .map(|i| ((i * 7 + salt) % counts[i / (q * states)]) as u8)
            .collect()
    };
    let ta = mk(2, &counts_a, 1);
    let tb = mk(3, &counts_b, 5);
    let meta = LibraryMeta {
        mission_hash: 0xDEAD_BEEF_0123_4567,
        region: 7,
        epoch: 42,
        mode,
        qualities: q,
        dims,
    };
    let mut b = LibraryBuilder::new(meta).unwrap();
    b.add_table(TableSpec {
        key: 0,
        activity: 1,
        levels: 2,
        table: &ta,
        module_counts: &counts_a,
    })
    .unwrap();
    b.add_table(TableSpec {
        key: 1,
        activity: 0,
        levels: 3,
        table: &tb,
        module_counts: &counts_b,
    })
    .unwrap();
    let blob = b.finish();
    (blob, vec![ta.clone(), tb.clone()])
}

#[test]
fn round_trip_reads_every_decision_in_place() {
    let (blob, tables) = sample(LibraryMode::RegionPerActivity);
    let v = LibraryView::parse(&blob).unwrap();
    let h = v.header();
    assert_eq!(h.mission_hash, 0xDEAD_BEEF_0123_4567);
    assert_eq!((h.region, h.epoch, h.table_count), (7, 42, 2));
    assert_eq!(h.dims(), &[3, 4]);
    assert_eq!(h.mode, LibraryMode::RegionPerActivity);
    for (key, t) in tables.iter().enumerate() {
        let tv = v.table_for_activity(key).unwrap();
        // In place: the table's bytes point into the blob.
        let base = blob.as_ptr() as usize;
        let p = tv.bytes().as_ptr() as usize;
        assert!(p >= base && p < base + blob.len());
        assert_eq!((p - base) % TABLE_ALIGN, 0);
        for l in 0..tv.levels {
            for q in 0..3 {
                for r in 0..12 {
                    assert_eq!(tv.decide(l, q, r), Some(t[(l * 3 + q) * 12 + r]));
                }
            }
        }
        assert_eq!(tv.decide(tv.levels, 0, 0), None);
        assert_eq!(tv.decide(0, 3, 0), None);
        assert_eq!(tv.decide(0, 0, 12), None);
    }
    assert!(v.table_for_activity(2).is_none());
    // Mode guards: region libraries have no plan positions.
    assert!(v.table_for_position(0).is_none());
    let (blob, _) = sample(LibraryMode::ExactPerPosition);
    let v = LibraryView::parse(&blob).unwrap();
    assert_eq!(v.table_for_position(1).unwrap().activity, 0);
    assert!(v.table_for_activity(0).is_none());
}

#[test]
fn write_into_a_dirty_buffer_matches_finish() {
    let (blob, _) = sample(LibraryMode::ExactPerPosition);
    let v = LibraryView::parse(&blob).unwrap();
    let (blob2, _) = sample(LibraryMode::ExactPerPosition);
    assert_eq!(blob, blob2);
    // Rebuild via write_into on a buffer full of garbage.
    let ta = v.table_at(0).unwrap();
    let tb = v.table_at(1).unwrap();
    let ca: Vec<usize> = ta
        .max_module_index()
        .iter()
        .map(|&m| m as usize + 1)
        .collect();
    let cb: Vec<usize> = tb
        .max_module_index()
        .iter()
        .map(|&m| m as usize + 1)
        .collect();
    let meta = LibraryMeta {
        mission_hash: 0xDEAD_BEEF_0123_4567,
        region: 7,
        epoch: 42,
        mode: LibraryMode::ExactPerPosition,
        qualities: 3,
        dims: vec![3, 4],
    };
    let mut b = LibraryBuilder::new(meta).unwrap();
    b.add_table(TableSpec {
        key: 0,
        activity: 1,
        levels: 2,
        table: ta.bytes(),
        module_counts: &ca,
    })
    .unwrap();
    b.add_table(TableSpec {
        key: 1,
        activity: 0,
        levels: 3,
        table: tb.bytes(),
        module_counts: &cb,
    })
    .unwrap();
    let mut buf = vec![0xA5u8; b.encoded_len()];
    assert_eq!(b.write_into(&mut buf).unwrap(), blob.len());
    assert_eq!(buf, blob);
    let mut short = vec![0u8; b.encoded_len() - 1];
    assert!(matches!(
        b.write_into(&mut short),
        Err(LibraryError::BufferSize { .. })
    ));
}

#[test]
fn every_single_bit_flip_is_refused() {
    let (blob, _) = sample(LibraryMode::RegionPerActivity);
    let mut refused = 0usize;
    for byte in 0..blob.len() {
        for bit in 0..8 {
            let mut bad = blob.clone();
            bad[byte] ^= 1 << bit;
            assert!(
                LibraryView::parse(&bad).is_err(),
                "flip of byte {byte} bit {bit} accepted"
            );
            refused += 1;
        }
    }
    assert_eq!(refused, blob.len() * 8);
}

#[test]
fn truncation_and_extension_are_refused() {
    let (blob, _) = sample(LibraryMode::RegionPerActivity);
    for len in 0..blob.len() {
        let e = LibraryView::parse(&blob[..len]).unwrap_err();
        assert!(
            matches!(
                e,
                LibraryError::Truncated { .. } | LibraryError::BadMagic { .. }
            ),
            "len {len}: {e}"
        );
    }
    let mut longer = blob.clone();
    longer.push(0);
    assert!(matches!(
        LibraryView::parse(&longer),
        Err(LibraryError::LengthMismatch { .. })
    ));
}

#[test]
fn version_magic_and_mission_are_checked_with_their_own_errors() {
    let (blob, _) = sample(LibraryMode::RegionPerActivity);
    // Version 1 (one whole-blob checksum, 48-byte entries) is refused by name.
    for old in [1u8, 3] {
        let mut v = blob.clone();
        v[layout::H_VERSION] = old;
        for parsed in [LibraryView::parse(&v), LibraryView::parse_lazy(&v)] {
            assert!(matches!(
                parsed,
                Err(LibraryError::UnsupportedVersion { found, supported: 2 }) if found == old as u32
            ));
        }
    }
    let mut m = blob.clone();
    m[0] = b'X';
    assert!(matches!(
        LibraryView::parse(&m),
        Err(LibraryError::BadMagic { .. })
    ));
    // A flipped table byte fails its block checksum; a flipped metadata byte
    // (here: the epoch) fails the metadata checksum, lazily too.
    let mut c = blob.clone();
    let last = c.len() - 1;
    c[last] ^= 1;
    assert!(matches!(
        LibraryView::parse(&c),
        Err(LibraryError::BlockChecksumMismatch { table: 1, .. })
    ));
    let mut h = blob.clone();
    h[layout::H_EPOCH] ^= 1;
    assert!(matches!(
        LibraryView::parse_lazy(&h),
        Err(LibraryError::ChecksumMismatch { .. })
    ));
    let v = LibraryView::parse(&blob).unwrap();
    assert!(v.expect_mission(0xDEAD_BEEF_0123_4567).is_ok());
    assert!(matches!(
        v.expect_mission(1),
        Err(LibraryError::MissionMismatch {
            expected: 1,
            found: 0xDEAD_BEEF_0123_4567
        })
    ));
}

/// Rewrite a field and fix the checksum: the structural checks behind the checksum
/// must catch what a buggy writer could produce.
fn resealed(mut blob: Vec<u8>, f: impl FnOnce(&mut [u8])) -> Vec<u8> {
    f(&mut blob);
    let sum = checksum::blob_checksum(&blob);
    layout::wr_u64(&mut blob, layout::H_CHECKSUM, sum);
    blob
}

#[test]
fn structural_errors_behind_a_valid_checksum_are_refused() {
    use layout::*;
    let (blob, _) = sample(LibraryMode::RegionPerActivity);
    let e0 = HEADER_LEN;
    let cases: Vec<(&str, Vec<u8>)> = vec![
        (
            "offset out of bounds",
            resealed(blob.clone(), |b| wr_u64(b, e0 + E_TABLE_OFFSET, 1 << 40)),
        ),
        (
            "misaligned",
            resealed(blob.clone(), |b| {
                let o = rd_u64(b, e0 + E_TABLE_OFFSET);
                wr_u64(b, e0 + E_TABLE_OFFSET, o + 1)
            }),
        ),
        (
            "bad len",
            resealed(blob.clone(), |b| wr_u64(b, e0 + E_TABLE_LEN, 5)),
        ),
        (
            "bad levels",
            resealed(blob.clone(), |b| wr_u32(b, e0 + E_LEVELS, 0)),
        ),
        (
            "bad states",
            resealed(blob.clone(), |b| wr_u64(b, H_STATES, 13)),
        ),
        (
            "table count",
            resealed(blob.clone(), |b| wr_u32(b, H_TABLE_COUNT, 1 << 30)),
        ),
        (
            "keys",
            resealed(blob.clone(), |b| wr_u32(b, e0 + DIR_ENTRY_LEN + E_KEY, 0)),
        ),
        ("mode", resealed(blob.clone(), |b| wr_u32(b, H_MODE, 9))),
        (
            "module index",
            resealed(blob.clone(), |b| {
                let o = rd_u64(b, e0 + E_TABLE_OFFSET) as usize;
                b[o] = 200;
                // Re-seal the block too: the module scan, not the checksum, must catch it.
                let len = (rd_u64(b, e0 + E_TABLE_LEN) as usize).min(BLOCK_LEN);
                let sum = checksum::block_checksum(&b[o..o + len], o as u64);
                let sums = rd_u64(b, e0 + E_SUMS_OFFSET) as usize;
                wr_u64(b, sums, sum);
            }),
        ),
        (
            "meta_len",
            resealed(blob.clone(), |b| wr_u64(b, H_META_LEN, 64)),
        ),
        (
            "block_len",
            resealed(blob.clone(), |b| wr_u32(b, H_BLOCK_LEN, 1000)),
        ),
        (
            "sums out of the metadata",
            resealed(blob.clone(), |b| {
                wr_u64(b, e0 + E_SUMS_OFFSET, rd_u64(b, H_META_LEN))
            }),
        ),
        (
            "padding",
            resealed(blob.clone(), |b| {
                let meta = rd_u64(b, H_META_LEN) as usize;
                let t0 = rd_u64(b, e0 + E_TABLE_OFFSET) as usize;
                assert!(t0 > meta, "the sample has padding before its first table");
                b[t0 - 1] = 1;
            }),
        ),
    ];
    for (what, bad) in cases {
        assert!(LibraryView::parse(&bad).is_err(), "{what} accepted");
    }
}

/// A library with one table of several blocks (the size of the refresh benchmark's,
/// scaled down): the lazy path validates the metadata at once and each block alone.
fn multi_block() -> Vec<u8> {
    let states = layout::BLOCK_LEN * 3 + 100;
    let table: Vec<u8> = (0..2 * states).map(|i| (i % 2) as u8).collect();
    let meta = LibraryMeta {
        mission_hash: 9,
        region: 0,
        epoch: 3,
        mode: LibraryMode::RegionPerActivity,
        qualities: 2,
        dims: vec![states],
    };
    let mut b = LibraryBuilder::new(meta).unwrap();
    b.add_table(TableSpec {
        key: 0,
        activity: 0,
        levels: 1,
        table: &table,
        module_counts: &[2],
    })
    .unwrap();
    b.finish()
}

#[test]
fn lazy_parse_checks_metadata_now_and_each_block_before_use() {
    let blob = multi_block();
    let v = LibraryView::parse_lazy(&blob).unwrap();
    let blocks = v.block_count(0);
    assert_eq!(
        blocks,
        (2 * (layout::BLOCK_LEN * 3 + 100)).div_ceil(layout::BLOCK_LEN)
    );
    for b in 0..blocks {
        v.verify_block(0, b).unwrap();
    }
    assert!(v.verify_block(0, blocks).is_err(), "block past the end");
    assert!(v.verify_block(1, 0).is_err(), "table past the end");
    // Flip one byte in every block in turn: the lazy parse still accepts (it does
    // not read tables), that block's verification refuses, the others pass, and
    // the full parse refuses.
    let t0 = v.table_at(0).unwrap();
    let start = t0.bytes().as_ptr() as usize - blob.as_ptr() as usize;
    for b in 0..blocks {
        let mut bad = blob.clone();
        bad[start + b * layout::BLOCK_LEN + 7] ^= 0x10;
        let lv = LibraryView::parse_lazy(&bad).unwrap();
        for other in 0..blocks {
            let r = lv.verify_block(0, other);
            if other == b {
                assert!(matches!(
                    r,
                    Err(LibraryError::BlockChecksumMismatch { table: 0, block, .. }) if block == b as u64
                ));
            } else {
                assert!(r.is_ok(), "block {other} refused after a flip in block {b}");
            }
        }
        assert!(LibraryView::parse(&bad).is_err());
    }
    // Every flip in the metadata region is refused by the lazy parse itself.
    let meta = v.header().meta_len as usize;
    for byte in 0..meta {
        let mut bad = blob.clone();
        bad[byte] ^= 0x04;
        assert!(
            LibraryView::parse_lazy(&bad).is_err(),
            "metadata byte {byte} flip accepted lazily"
        );
    }
}

#[test]
fn builder_refuses_inconsistent_tables() {
    let meta = LibraryMeta {
        mission_hash: 1,
        region: 0,
        epoch: 0,
        mode: LibraryMode::RegionPerActivity,
        qualities: 2,
        dims: vec![2],
    };
    let mut b = LibraryBuilder::new(meta).unwrap();
    let t = [0u8, 1, 2, 0];
    assert!(b
        .add_table(TableSpec {
            key: 0,
            activity: 0,
            levels: 1,
            table: &t,
            module_counts: &[2]
        })
        .is_err());
    assert!(b
        .add_table(TableSpec {
            key: 0,
            activity: 0,
            levels: 1,
            table: &t[..3],
            module_counts: &[3]
        })
        .is_err());
    b.add_table(TableSpec {
        key: 3,
        activity: 0,
        levels: 1,
        table: &t,
        module_counts: &[3],
    })
    .unwrap();
    assert!(b
        .add_table(TableSpec {
            key: 3,
            activity: 0,
            levels: 1,
            table: &t,
            module_counts: &[3]
        })
        .is_err());
    let blob = b.finish();
    let v = LibraryView::parse(&blob).unwrap();
    // Sparse keys still found (binary search path).
    assert_eq!(v.table_for_activity(3).unwrap().decide(0, 1, 0), Some(2));
    assert!(v.table_for_activity(0).is_none());
}

#[test]
fn file_round_trip_is_atomic_and_validated() {
    let dir = std::env::temp_dir().join(format!("rover-lib-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("lib.bin");
    let (blob, _) = sample(LibraryMode::RegionPerActivity);
    file::save(&path, &blob).unwrap();
    let (meta, loaded) = file::load(&path).unwrap();
    assert_eq!(loaded, blob);
    assert_eq!((meta.region, meta.epoch), (7, 42));
    // The bytes of postcard of the whole `LibraryFile` (the blob is written where it
    // lies, not copied into one).
    let whole = file::LibraryFile {
        meta: meta.clone(),
        blob: blob.clone(),
    };
    let mut want = file::FILE_MAGIC.to_vec();
    want.extend(postcard::to_allocvec(&whole).unwrap());
    assert_eq!(std::fs::read(&path).unwrap(), want);
    // No temp file left behind.
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    // A corrupted file on disk is refused.
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() - 10;
    bytes[mid] ^= 0x10;
    std::fs::write(&path, &bytes).unwrap();
    assert!(file::load(&path).is_err());
    assert!(matches!(
        file::load(&dir.join("missing")),
        Err(LibraryError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Runs `cases` generated inputs through `check` and prints how many ran
/// (the fuzz count is part of what the test states).
fn fuzz<S: Strategy>(
    name: &str,
    cases: u32,
    strategy: S,
    check: impl Fn(S::Value) -> Result<(), TestCaseError>,
) where
    S::Value: std::fmt::Debug,
{
    use proptest::test_runner::{Config, TestRunner};
    let ran = std::cell::Cell::new(0u64);
    let mut runner = TestRunner::new(Config {
        cases,
        ..Config::default()
    });
    runner
        .run(&strategy, |v| {
            ran.set(ran.get() + 1);
            check(v)
        })
        .unwrap();
    eprintln!("library fuzz `{name}`: {} inputs ran", ran.get());
    assert!(ran.get() >= cases as u64);
}

/// Random bytes never panic the loader (and essentially never parse).
#[test]
fn fuzz_random_bytes_never_panic() {
    fuzz(
        "random bytes",
        5000,
        proptest::collection::vec(any::<u8>(), 0..600),
        |bytes| {
            let _ = LibraryView::parse(&bytes);
            let _ = file::decode(std::path::Path::new("fuzz"), &bytes);
            // A random buffer with the right magic and version exercises the later checks.
            let mut forged = bytes.clone();
            if forged.len() >= layout::HEADER_LEN {
                forged[..8].copy_from_slice(&MAGIC);
                layout::wr_u32(&mut forged, layout::H_VERSION, FORMAT_VERSION);
                let n = forged.len() as u64;
                layout::wr_u64(&mut forged, layout::H_TOTAL_LEN, n);
                let forged = resealed(forged, |_| {});
                let _ = LibraryView::parse(&forged);
            }
            Ok(())
        },
    );
}

/// Mutations of a valid library (byte overwrites, truncation), with and without a
/// repaired checksum, never panic; lookups on whatever parses stay in bounds; and
/// without a repaired checksum every real change is refused.
#[test]
fn fuzz_mutations_never_panic() {
    let (blob, _) = sample(LibraryMode::RegionPerActivity);
    let strategy = (
        proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        any::<usize>(),
        any::<bool>(),
    );
    fuzz("mutations", 5000, strategy, |(edits, cut, reseal)| {
        let mut bad = blob.clone();
        for (at, v) in &edits {
            let i = at % bad.len();
            bad[i] = *v;
        }
        if cut % 3 == 0 {
            bad.truncate(cut % (blob.len() + 1));
        }
        if reseal && bad.len() >= layout::HEADER_LEN {
            bad = resealed(bad, |_| {});
        }
        match LibraryView::parse(&bad) {
            Ok(v) => {
                for k in 0..4 {
                    if let Some(t) = v.table_for_activity(k).or(v.table_for_position(k)) {
                        for l in 0..5 {
                            let _ = t.decide(l, l, l * 5);
                        }
                    }
                }
            }
            Err(e) => {
                let _ = e.to_string();
            }
        }
        if !reseal && bad != blob {
            prop_assert!(LibraryView::parse(&bad).is_err());
        }
        Ok(())
    });
}

#[test]
fn tables_filled_while_writing_give_the_same_blob() {
    let (blob, tables) = sample(LibraryMode::RegionPerActivity);
    let counts = [vec![2usize, 3], vec![3usize, 2, 4]];
    let zeros = vec![0u8; tables.iter().map(|t| t.len()).max().unwrap()];
    let meta = LibraryMeta {
        mission_hash: 0xDEAD_BEEF_0123_4567,
        region: 7,
        epoch: 42,
        mode: LibraryMode::RegionPerActivity,
        qualities: 3,
        dims: vec![3, 4],
    };
    let mut b = LibraryBuilder::new(meta).unwrap();
    for (i, (t, c)) in tables.iter().zip(&counts).enumerate() {
        b.add_table(TableSpec {
            key: i as u32,
            activity: [1, 0][i],
            levels: c.len(),
            table: &zeros[..t.len()],
            module_counts: c,
        })
        .unwrap();
    }
    let filled = b
        .finish_with(|i, out| out.copy_from_slice(&tables[i]))
        .unwrap();
    assert!(filled == blob);
    // A filled byte outside its level's module count is refused.
    let bad = b.finish_with(|i, out| {
        out.copy_from_slice(&tables[i]);
        out[0] = 200;
    });
    assert!(matches!(bad, Err(LibraryError::Build(_))));
}

#[test]
fn a_restamped_blob_is_the_blob_built_with_that_epoch() {
    let (mut blob, tables) = sample(LibraryMode::ExactPerPosition);
    // The same library built with epoch 43 from the start.
    let other = {
        let dims = vec![3usize, 4];
        let mut b = LibraryBuilder::new(LibraryMeta {
            mission_hash: 0xDEAD_BEEF_0123_4567,
            region: 7,
            epoch: 43,
            mode: LibraryMode::ExactPerPosition,
            qualities: 3,
            dims,
        })
        .unwrap();
        b.add_table(TableSpec {
            key: 0,
            activity: 1,
            levels: 2,
            table: &tables[0],
            module_counts: &[2, 3],
        })
        .unwrap();
        b.add_table(TableSpec {
            key: 1,
            activity: 0,
            levels: 3,
            table: &tables[1],
            module_counts: &[3, 2, 4],
        })
        .unwrap();
        b.finish()
    };
    assert!(blob != other);
    restamp_epoch(&mut blob, 43).unwrap();
    assert!(blob == other);
    let v = LibraryView::parse(&blob).unwrap();
    assert_eq!(v.header().epoch, 43);
    let mut short = blob[..layout::HEADER_LEN - 1].to_vec();
    assert!(restamp_epoch(&mut short, 1).is_err());
    let mut bad = blob.clone();
    bad[0] ^= 1;
    assert!(matches!(
        restamp_epoch(&mut bad, 1),
        Err(LibraryError::BadMagic { .. })
    ));
}
