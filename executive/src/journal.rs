//! The executive's journal: an append-only file of typed records that survives crashes.
//!
//! Layout (little endian):
//!
//! ```text
//! header  : "ROVERJNL" (8 bytes) | format version u32 | crc32 of the previous 12 bytes u32
//! record* : payload length u32 | crc32 of (length bytes ++ payload) u32 | postcard payload
//! ```
//!
//! Every [`Journal::append`] writes one whole record and calls `sync_data` before it
//! returns, so a record that `append` acknowledged is on disk. A crash can only leave a
//! *torn tail* (a partly written last record). [`Journal::open`] keeps every record up to
//! the last good one, truncates whatever follows (a torn tail, or everything from the
//! first record whose checksum or payload is bad) and says so in its [`Recovery`].
//! A file that is not a journal of this format (bad magic, foreign version, damaged
//! header) is refused, never truncated.
//!
//! While a [`Journal`] is open for appending it holds an exclusive lock on the file, so
//! two executives can never interleave records; the kernel drops the lock when the
//! process dies, even by SIGKILL.

use std::fs::{File, OpenOptions};
use std::io::{self, Read};
use std::marker::PhantomData;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use serde::{de::DeserializeOwned, Serialize};

/// First 8 bytes of every journal file.
pub const MAGIC: [u8; 8] = *b"ROVERJNL";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// Size of the file header.
pub const HEADER_LEN: usize = 16;
/// Size of a record's header (length + crc).
pub const RECORD_HEADER_LEN: usize = 8;
/// Largest payload accepted (a larger length field is treated as damage).
pub const MAX_RECORD_LEN: u32 = 1 << 24;

/// Errors of the journal. Damaged *records* are not errors: they are recovered from
/// (see [`Recovery`]); these are the cases where nothing sensible can be recovered.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("journal {path} is locked by another process (another executive is running)")]
    Locked { path: PathBuf },
    #[error("{path} is not a rover journal (bad magic); refusing to touch it")]
    NotAJournal { path: PathBuf },
    #[error("journal {path} has format version {found}; this build reads version {expected}")]
    ForeignVersion {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("journal {path}: header checksum mismatch (damaged header); refusing to touch it")]
    CorruptHeader { path: PathBuf },
    #[error("journal record of {len} bytes exceeds the limit of {max} bytes")]
    RecordTooLarge { len: usize, max: u32 },
    #[error("cannot encode a journal record: {0}")]
    Encode(#[source] postcard::Error),
}

/// What [`Journal::open`] (or [`Journal::read`]) found on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovery<T> {
    /// Every good record, in the order they were appended.
    pub records: Vec<T>,
    /// Bytes after the last good record that were (or, for [`Journal::read`], would be)
    /// truncated: a torn tail or everything from the first damaged record on.
    pub truncated_bytes: u64,
    /// Why bytes were truncated (`None` when the file was clean).
    pub reason: Option<String>,
}

impl<T> Recovery<T> {
    /// True when nothing had to be discarded.
    pub fn is_clean(&self) -> bool {
        self.truncated_bytes == 0
    }
}

/// An append-only journal of `T` records.
#[derive(Debug)]
pub struct Journal<T> {
    file: File,
    path: PathBuf,
    /// Offset of the end of the last good record (where the next one goes).
    end: u64,
    records: u64,
    _record: PhantomData<fn(T) -> T>,
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> JournalError + '_ {
    move |source| JournalError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn header_bytes() -> [u8; HEADER_LEN] {
    let mut h = [0u8; HEADER_LEN];
    h[..8].copy_from_slice(&MAGIC);
    h[8..12].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    let crc = crc32fast::hash(&h[..12]);
    h[12..16].copy_from_slice(&crc.to_le_bytes());
    h
}

fn record_crc(len_bytes: &[u8; 4], payload: &[u8]) -> u32 {
    let mut hasher = crc32fast::Hasher::new();
    hasher.update(len_bytes);
    hasher.update(payload);
    hasher.finalize()
}

/// Encode one record (header + payload) into bytes, as `append` writes it.
pub fn encode_record<T: Serialize>(rec: &T) -> Result<Vec<u8>, JournalError> {
    let payload = postcard::to_allocvec(rec).map_err(JournalError::Encode)?;
    if payload.len() > MAX_RECORD_LEN as usize {
        return Err(JournalError::RecordTooLarge {
            len: payload.len(),
            max: MAX_RECORD_LEN,
        });
    }
    let len_bytes = (payload.len() as u32).to_le_bytes();
    let crc = record_crc(&len_bytes, &payload);
    let mut out = Vec::with_capacity(RECORD_HEADER_LEN + payload.len());
    out.extend_from_slice(&len_bytes);
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Result of scanning a file's bytes.
struct Scan<T> {
    records: Vec<T>,
    /// End of the last good record (or of the header).
    good_end: u64,
    reason: Option<String>,
    /// The header itself must be (re)written (empty file or torn header).
    needs_header: bool,
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&bytes[at..at + 4]);
    u32::from_le_bytes(b)
}

fn scan<T: DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<Scan<T>, JournalError> {
    let expected = header_bytes();
    if bytes.len() < HEADER_LEN {
        // An empty file, or a header torn while the journal was being created.
        if expected.starts_with(bytes) {
            return Ok(Scan {
                records: Vec::new(),
                good_end: 0,
                reason: (!bytes.is_empty())
                    .then(|| format!("torn header ({} of {HEADER_LEN} bytes)", bytes.len())),
                needs_header: true,
            });
        }
        if bytes.len() >= 8 && bytes[..8] == MAGIC {
            return Err(JournalError::CorruptHeader {
                path: path.to_path_buf(),
            });
        }
        return Err(JournalError::NotAJournal {
            path: path.to_path_buf(),
        });
    }
    if bytes[..8] != MAGIC {
        return Err(JournalError::NotAJournal {
            path: path.to_path_buf(),
        });
    }
    if crc32fast::hash(&bytes[..12]) != u32_at(bytes, 12) {
        return Err(JournalError::CorruptHeader {
            path: path.to_path_buf(),
        });
    }
    let version = u32_at(bytes, 8);
    if version != FORMAT_VERSION {
        return Err(JournalError::ForeignVersion {
            path: path.to_path_buf(),
            found: version,
            expected: FORMAT_VERSION,
        });
    }

    let mut records = Vec::new();
    let mut at = HEADER_LEN;
    let mut reason = None;
    while at < bytes.len() {
        let index = records.len();
        let left = bytes.len() - at;
        if left < RECORD_HEADER_LEN {
            reason = Some(format!(
                "torn record {index} at offset {at}: {left} of {RECORD_HEADER_LEN} header bytes"
            ));
            break;
        }
        let len = u32_at(bytes, at);
        let crc = u32_at(bytes, at + 4);
        if len > MAX_RECORD_LEN {
            reason = Some(format!(
                "damaged record {index} at offset {at}: length {len} exceeds the limit {MAX_RECORD_LEN}"
            ));
            break;
        }
        let payload_at = at + RECORD_HEADER_LEN;
        let len = len as usize;
        if bytes.len() - payload_at < len {
            reason = Some(format!(
                "torn record {index} at offset {at}: {} of {len} payload bytes",
                bytes.len() - payload_at
            ));
            break;
        }
        let payload = &bytes[payload_at..payload_at + len];
        let len_bytes = (len as u32).to_le_bytes();
        if record_crc(&len_bytes, payload) != crc {
            reason = Some(format!(
                "damaged record {index} at offset {at}: checksum mismatch"
            ));
            break;
        }
        match postcard::from_bytes::<T>(payload) {
            Ok(rec) => records.push(rec),
            Err(e) => {
                reason = Some(format!("undecodable record {index} at offset {at}: {e}"));
                break;
            }
        }
        at = payload_at + len;
    }
    if let Some(r) = reason.as_mut() {
        r.push_str(&format!(
            "; {} byte(s) from there on discarded",
            bytes.len() - at
        ));
    }
    Ok(Scan {
        records,
        good_end: at as u64,
        reason,
        needs_header: false,
    })
}

fn read_all(path: &Path, file: &mut File) -> Result<Vec<u8>, JournalError> {
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes).map_err(io_err(path))?;
    Ok(bytes)
}

impl<T: Serialize + DeserializeOwned> Journal<T> {
    /// Open (or create) the journal at `path` for appending, recovering every good
    /// record and truncating a torn or damaged tail (logged as a warning and reported
    /// in the [`Recovery`]).
    pub fn open(path: &Path) -> Result<(Journal<T>, Recovery<T>), JournalError> {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io_err(path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(JournalError::Locked {
                    path: path.to_path_buf(),
                })
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_err(path)(e)),
        }
        let bytes = read_all(path, &mut file)?;
        let scan = scan::<T>(path, &bytes)?;
        let truncated_bytes = bytes.len() as u64 - scan.good_end;
        let mut end = scan.good_end;
        if truncated_bytes > 0 {
            file.set_len(scan.good_end).map_err(io_err(path))?;
        }
        if scan.needs_header {
            file.write_all_at(&header_bytes(), 0)
                .map_err(io_err(path))?;
            end = HEADER_LEN as u64;
        }
        if truncated_bytes > 0 || scan.needs_header {
            file.sync_data().map_err(io_err(path))?;
        }
        if let Some(reason) = &scan.reason {
            tracing::warn!(
                journal = %path.display(),
                records = scan.records.len(),
                truncated_bytes,
                "journal recovered up to the last good record: {reason}"
            );
        }
        let records = scan.records.len() as u64;
        Ok((
            Journal {
                file,
                path: path.to_path_buf(),
                end,
                records,
                _record: PhantomData,
            },
            Recovery {
                records: scan.records,
                truncated_bytes,
                reason: scan.reason,
            },
        ))
    }

    /// Read the journal at `path` without modifying or locking it (for tests, reports
    /// and resume planning). A missing file is an `Io` error; a damaged tail is
    /// reported in `truncated_bytes`/`reason` but left in place.
    pub fn read(path: &Path) -> Result<Recovery<T>, JournalError> {
        let mut file = File::open(path).map_err(io_err(path))?;
        let bytes = read_all(path, &mut file)?;
        Self::read_bytes(path, &bytes)
    }

    /// Scan journal bytes already in memory (`origin` names them in errors).
    pub fn read_bytes(origin: &Path, bytes: &[u8]) -> Result<Recovery<T>, JournalError> {
        let scan = scan::<T>(origin, bytes)?;
        Ok(Recovery {
            truncated_bytes: bytes.len() as u64 - scan.good_end,
            records: scan.records,
            reason: scan.reason,
        })
    }

    /// Append one record and make it durable (`sync_data`) before returning. On a
    /// failed write the file is cut back to the previous end, so a later append never
    /// follows a partial record.
    pub fn append(&mut self, rec: &T) -> Result<(), JournalError> {
        let bytes = encode_record(rec)?;
        let written = self
            .file
            .write_all_at(&bytes, self.end)
            .and_then(|()| self.file.sync_data());
        if let Err(e) = written {
            let _ = self.file.set_len(self.end);
            return Err(io_err(&self.path)(e));
        }
        self.end += bytes.len() as u64;
        self.records += 1;
        Ok(())
    }

    /// Number of good records in the journal (recovered + appended).
    pub fn len(&self) -> u64 {
        self.records
    }

    /// True when the journal holds no record.
    pub fn is_empty(&self) -> bool {
        self.records == 0
    }

    /// The journal's file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Size of the journal in bytes (header included).
    pub fn byte_len(&self) -> u64 {
        self.end
    }
}

#[cfg(test)]
mod tests {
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
}
