//! Reading a journal while an executive appends to it: only the bytes added since the
//! last call are read and decoded, whole records only (the framing of
//! `rover_journal`: a 16-byte header, then per record a u32 length, a
//! crc32 of the length bytes and payload, a postcard payload). A record not finished
//! yet, or one that fails its checksum (a torn tail the next executive will cut), is
//! read again later. A file that shrinks (a torn tail cut on a restart) is read again
//! from the start, and [`JournalTail::poll`] says so.

use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

use rover_executive::record::Record;
use rover_journal::{HEADER_LEN, MAGIC, MAX_RECORD_LEN, RECORD_HEADER_LEN};

pub struct JournalTail {
    path: PathBuf,
    /// End of the last whole record decoded.
    offset: u64,
}

/// What one poll found.
pub struct Polled {
    /// The file was read again from the start: forget what earlier polls returned.
    pub restarted: bool,
    pub records: Vec<Record>,
}

impl JournalTail {
    pub fn new(path: PathBuf) -> JournalTail {
        JournalTail { path, offset: 0 }
    }

    pub fn poll(&mut self) -> Polled {
        let mut out = Polled {
            restarted: false,
            records: Vec::new(),
        };
        let Ok(mut f) = std::fs::File::open(&self.path) else {
            return out;
        };
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        if len < self.offset {
            self.offset = 0;
            out.restarted = true;
        }
        if self.offset == 0 {
            let mut h = [0u8; HEADER_LEN];
            if len < HEADER_LEN as u64 || f.read_exact(&mut h).is_err() || h[..8] != MAGIC {
                return out;
            }
            self.offset = HEADER_LEN as u64;
        }
        let mut buf = Vec::new();
        if f.seek(SeekFrom::Start(self.offset)).is_err() || f.read_to_end(&mut buf).is_err() {
            return out;
        }
        let mut at = 0usize;
        while buf.len() - at >= RECORD_HEADER_LEN {
            let n = u32::from_le_bytes(buf[at..at + 4].try_into().expect("4 bytes"));
            let crc = u32::from_le_bytes(buf[at + 4..at + 8].try_into().expect("4 bytes"));
            if n > MAX_RECORD_LEN {
                break;
            }
            let start = at + RECORD_HEADER_LEN;
            let Some(payload) = buf.get(start..start + n as usize) else {
                break;
            };
            let mut h = crc32fast::Hasher::new();
            h.update(&n.to_le_bytes());
            h.update(payload);
            if h.finalize() != crc {
                break;
            }
            let Ok(rec) = postcard::from_bytes::<Record>(payload) else {
                break;
            };
            out.records.push(rec);
            at = start + n as usize;
        }
        self.offset += at as u64;
        out
    }
}
