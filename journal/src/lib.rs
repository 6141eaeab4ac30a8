//! The rover's journal: an append-only file of typed records that survives crashes.
//! The executive journals every step in one ([`Durability::Synced`]); the sim journals
//! the commands it executed in another ([`Durability::Unsynced`]).
//!
//! Layout (little endian):
//!
//! ```text
//! header  : "ROVERJNL" (8 bytes) | format version u32 | crc32 of the previous 12 bytes u32
//! record* : payload length u32 | crc32 of (length bytes ++ payload) u32 | postcard payload
//! ```
//!
//! Every [`Journal::append`] writes one whole record and, in [`Durability::Synced`] mode,
//! calls `sync_data` before it returns, so a record that `append` acknowledged is on
//! disk. In [`Durability::Unsynced`] mode the record is in the page cache when `append`
//! returns: it survives the writer's death (even by SIGKILL), not a power loss. A crash can only leave a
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

/// When an appended record counts as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Durability {
    /// On disk (`sync_data`) before `append` returns: the record of what the mission
    /// did, which a restart resumes from.
    #[default]
    Synced,
    /// In the page cache when `append` returns (no fsync): for a log that another,
    /// synced journal already covers, where an fsync per record would cost more than
    /// the record is worth.
    Unsynced,
}

/// An append-only journal of `T` records.
#[derive(Debug)]
pub struct Journal<T> {
    file: File,
    path: PathBuf,
    durability: Durability,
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
    /// in the [`Recovery`]). Appends are [`Durability::Synced`].
    pub fn open(path: &Path) -> Result<(Journal<T>, Recovery<T>), JournalError> {
        Self::open_with(path, Durability::Synced)
    }

    /// [`Journal::open`] with the given durability of appends (the recovery and the
    /// header are synced either way).
    pub fn open_with(
        path: &Path,
        durability: Durability,
    ) -> Result<(Journal<T>, Recovery<T>), JournalError> {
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
                durability,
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

    /// Append one record, durable as the journal's [`Durability`] says before
    /// returning. On a failed write the file is cut back to the previous end, so a
    /// later append never follows a partial record.
    pub fn append(&mut self, rec: &T) -> Result<(), JournalError> {
        let bytes = encode_record(rec)?;
        let written =
            self.file
                .write_all_at(&bytes, self.end)
                .and_then(|()| match self.durability {
                    Durability::Synced => self.file.sync_data(),
                    Durability::Unsynced => Ok(()),
                });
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
mod tests;
