//! The journal against torn tails, bit flips and foreign files.

use super::*;
use proptest::prelude::*;
use serde::Deserialize;
use std::sync::atomic::{AtomicU64, Ordering};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Step {
    position: u32,
    module: u8,
    quality: u8,
    left: Vec<i64>,
    note: String,
}

fn step(i: u32) -> Step {
    Step {
        position: i,
        module: (i % 5) as u8,
        quality: (i % 4) as u8,
        left: vec![600 - i as i64 * 7, 40 - i as i64],
        note: "x".repeat(i as usize % 11),
    }
}

struct TempDir(PathBuf);
impl TempDir {
    fn new(tag: &str) -> TempDir {
        static N: AtomicU64 = AtomicU64::new(0);
        let p = std::env::temp_dir().join(format!(
            "rover-journal-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn write_journal(path: &Path, n: u32) -> Vec<u64> {
    let (mut j, rec) = Journal::<Step>::open(path).unwrap();
    assert!(rec.records.is_empty() && rec.is_clean());
    let mut ends = vec![j.byte_len()];
    for i in 0..n {
        j.append(&step(i)).unwrap();
        ends.push(j.byte_len());
    }
    ends
}

#[test]
fn round_trip_and_reopen_appends_after_existing_records() {
    let d = TempDir::new("rt");
    let p = d.file("j");
    write_journal(&p, 20);
    let (mut j, rec) = Journal::<Step>::open(&p).unwrap();
    assert_eq!(rec.records, (0..20).map(step).collect::<Vec<_>>());
    assert_eq!(rec.truncated_bytes, 0);
    assert_eq!(rec.reason, None);
    assert_eq!(j.len(), 20);
    j.append(&step(20)).unwrap();
    drop(j);
    let again = Journal::<Step>::read(&p).unwrap();
    assert_eq!(again.records, (0..21).map(step).collect::<Vec<_>>());
    assert!(again.is_clean());
}

#[test]
fn empty_and_fresh_files_get_a_header() {
    let d = TempDir::new("fresh");
    let p = d.file("j");
    std::fs::write(&p, b"").unwrap();
    let (j, rec) = Journal::<Step>::open(&p).unwrap();
    assert!(rec.records.is_empty());
    assert!(rec.reason.is_none());
    assert_eq!(j.byte_len(), HEADER_LEN as u64);
    drop(j);
    assert_eq!(std::fs::read(&p).unwrap(), header_bytes());
}

#[test]
fn torn_header_is_recovered_as_an_empty_journal() {
    let d = TempDir::new("tornhdr");
    let p = d.file("j");
    for cut in 1..HEADER_LEN {
        std::fs::write(&p, &header_bytes()[..cut]).unwrap();
        let (mut j, rec) = Journal::<Step>::open(&p).unwrap();
        assert!(rec.records.is_empty());
        assert_eq!(rec.truncated_bytes, cut as u64);
        assert!(rec.reason.as_deref().unwrap().contains("torn header"));
        j.append(&step(1)).unwrap();
        drop(j);
        assert_eq!(Journal::<Step>::read(&p).unwrap().records, vec![step(1)]);
    }
}

#[test]
fn torn_tail_at_every_byte_of_the_last_record() {
    let d = TempDir::new("torn");
    let src = d.file("src");
    let ends = write_journal(&src, 6);
    let full = std::fs::read(&src).unwrap();
    let last_start = ends[5] as usize;
    let p = d.file("j");
    for cut in last_start..full.len() {
        std::fs::write(&p, &full[..cut]).unwrap();
        let (mut j, rec) = Journal::<Step>::open(&p).unwrap();
        assert_eq!(
            rec.records,
            (0..5).map(step).collect::<Vec<_>>(),
            "cut {cut}"
        );
        assert_eq!(rec.truncated_bytes, (cut - last_start) as u64);
        if cut > last_start {
            assert!(rec.reason.as_deref().unwrap().contains("torn record 5"));
        } else {
            assert!(rec.reason.is_none());
        }
        // The tail is gone from disk and appending continues cleanly.
        assert_eq!(std::fs::metadata(&p).unwrap().len(), last_start as u64);
        j.append(&step(99)).unwrap();
        drop(j);
        let after = Journal::<Step>::read(&p).unwrap();
        assert!(after.is_clean());
        assert_eq!(after.records.len(), 6);
        assert_eq!(after.records[5], step(99));
    }
}

#[test]
fn a_flipped_bit_in_any_record_stops_recovery_at_that_record() {
    let d = TempDir::new("flip");
    let src = d.file("src");
    let ends = write_journal(&src, 5);
    let full = std::fs::read(&src).unwrap();
    let p = d.file("j");
    for byte in HEADER_LEN..full.len() {
        let rec_index = ends.iter().rposition(|&e| e as usize <= byte).unwrap();
        for bit in [0u8, 3, 7] {
            let mut bytes = full.clone();
            bytes[byte] ^= 1 << bit;
            std::fs::write(&p, &bytes).unwrap();
            let (_, rec) = Journal::<Step>::open(&p).unwrap();
            assert_eq!(
                rec.records,
                (0..rec_index as u32).map(step).collect::<Vec<_>>(),
                "flip byte {byte} bit {bit}"
            );
            assert_eq!(rec.truncated_bytes, full.len() as u64 - ends[rec_index]);
            assert!(rec.reason.is_some());
            assert_eq!(std::fs::metadata(&p).unwrap().len(), ends[rec_index]);
        }
    }
}

#[test]
fn foreign_files_are_refused_and_left_untouched() {
    let d = TempDir::new("foreign");
    let p = d.file("j");
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (
            b"hello, this is not a journal".to_vec(),
            "not a rover journal",
        ),
        (b"xy".to_vec(), "not a rover journal"),
        (
            {
                let mut h = header_bytes().to_vec();
                h[8..12].copy_from_slice(&7u32.to_le_bytes());
                let crc = crc32fast::hash(&h[..12]);
                h[12..16].copy_from_slice(&crc.to_le_bytes());
                h
            },
            "format version 7",
        ),
        (
            {
                let mut h = header_bytes().to_vec();
                h[9] ^= 0x10;
                h
            },
            "header checksum mismatch",
        ),
    ];
    for (bytes, msg) in cases {
        std::fs::write(&p, &bytes).unwrap();
        let err = Journal::<Step>::open(&p).unwrap_err();
        assert!(err.to_string().contains(msg), "{err} vs {msg}");
        assert_eq!(std::fs::read(&p).unwrap(), bytes, "file must be untouched");
    }
}

#[test]
fn a_second_writer_is_locked_out() {
    let d = TempDir::new("lock");
    let p = d.file("j");
    let (_j, _) = Journal::<Step>::open(&p).unwrap();
    assert!(matches!(
        Journal::<Step>::open(&p),
        Err(JournalError::Locked { .. })
    ));
}

#[test]
fn undecodable_payload_with_good_crc_is_treated_as_damage() {
    let d = TempDir::new("undecodable");
    let p = d.file("j");
    write_journal(&p, 2);
    // A record whose checksum is right but whose payload is not a `Step`.
    let junk = [0xffu8; 3];
    let len = (junk.len() as u32).to_le_bytes();
    let crc = record_crc(&len, &junk).to_le_bytes();
    let mut bytes = std::fs::read(&p).unwrap();
    bytes.extend_from_slice(&len);
    bytes.extend_from_slice(&crc);
    bytes.extend_from_slice(&junk);
    std::fs::write(&p, &bytes).unwrap();
    let (_, rec) = Journal::<Step>::open(&p).unwrap();
    assert_eq!(rec.records, vec![step(0), step(1)]);
    assert_eq!(rec.truncated_bytes, 11);
    assert!(rec.reason.unwrap().contains("undecodable record 2"));
}

/// `open` on arbitrary bytes never panics; when it accepts them, the file left on
/// disk is exactly the good prefix, and re-opening it is clean and identical.
#[test]
fn fuzz_open_never_panics() {
    let d = TempDir::new("fuzz");
    let p = d.file("j");
    let valid = {
        let src = d.file("src");
        write_journal(&src, 8);
        std::fs::read(&src).unwrap()
    };
    let inputs = AtomicU64::new(0);
    let accepted = AtomicU64::new(0);
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 3000,
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    // Three shapes: raw random bytes; a valid header followed by random bytes; a
    // valid journal with random byte edits and a random cut.
    let strategy = prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..200),
        proptest::collection::vec(any::<u8>(), 0..200).prop_map(|tail| {
            let mut b = header_bytes().to_vec();
            b.extend(tail);
            b
        }),
        (
            proptest::collection::vec((0..valid.len(), any::<u8>()), 0..4),
            0..=valid.len()
        )
            .prop_map({
                let valid = valid.clone();
                move |(edits, cut)| {
                    let mut b = valid.clone();
                    for (at, v) in edits {
                        b[at] = v;
                    }
                    b.truncate(cut);
                    b
                }
            }),
    ];
    runner
        .run(&strategy, |bytes| {
            inputs.fetch_add(1, Ordering::Relaxed);
            std::fs::write(&p, &bytes).unwrap();
            if let Ok((j, rec)) = Journal::<Step>::open(&p) {
                accepted.fetch_add(1, Ordering::Relaxed);
                let len = std::fs::metadata(&p).unwrap().len();
                prop_assert_eq!(len, j.byte_len());
                if bytes.len() >= HEADER_LEN {
                    prop_assert_eq!(len + rec.truncated_bytes, bytes.len() as u64);
                } else {
                    prop_assert_eq!(len, HEADER_LEN as u64);
                    prop_assert_eq!(rec.truncated_bytes, bytes.len() as u64);
                }
                drop(j);
                let (_, again) = Journal::<Step>::open(&p).unwrap();
                prop_assert!(again.is_clean());
                prop_assert_eq!(again.records, rec.records);
            }
            Ok(())
        })
        .unwrap();
    let n = inputs.load(Ordering::Relaxed);
    eprintln!(
        "journal fuzz: {n} inputs, {} accepted (rest refused with a typed error)",
        accepted.load(Ordering::Relaxed)
    );
    assert!(n >= 3000);
    assert!(accepted.load(Ordering::Relaxed) > 0);
}
