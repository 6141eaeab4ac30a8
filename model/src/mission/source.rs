//! The bytes of a mission file, mapped rather than copied when it is big (issue 3).
//!
//! `std::fs::read` copies the file into a fresh heap buffer: on this project's target
//! VMs every first touch of a fresh anonymous 4 KiB page costs a few microseconds, so
//! copying a 2.7 MB generated file cost about 700 page faults (~2.5 ms) before parsing
//! even began. A read-only mapping of the file reuses the page cache's pages instead.
//!
//! The mapped bytes are handed only to the loader's fast path, which reads them as
//! plain bytes and copies out (and UTF-8-checks) every string it keeps; see the
//! SAFETY comment of [`Map::new`] for what a mapping can and cannot promise. The full
//! loader always gets an owned, validated `String` ([`Source::into_text`]).

use std::fs::File;
use std::io::Read;
use std::os::fd::AsRawFd;
use std::path::Path;

use super::error::{MissionError, Problem};

/// Files smaller than this are read: a mapping costs a few system calls, which is
/// more than copying a few pages.
const MAP_AT_LEAST: u64 = 256 * 1024;

/// The bytes of a file: mapped (big regular files) or read.
pub(crate) enum Source {
    Mapped(Map),
    Read(Vec<u8>),
}

impl Source {
    /// Open `path`; `origin` names it in errors.
    pub(crate) fn open(path: &Path, origin: &str) -> Result<Source, MissionError> {
        let io = |source| MissionError::Io {
            path: origin.to_string(),
            source,
        };
        let mut file = File::open(path).map_err(io)?;
        let meta = file.metadata().map_err(io)?;
        if meta.is_file() {
            super::limits::check_file_size(meta.len(), origin)?;
        }
        if meta.is_file() && meta.len() >= MAP_AT_LEAST {
            if let Some(map) = usize::try_from(meta.len())
                .ok()
                .and_then(|len| Map::new(&file, len))
            {
                return Ok(Source::Mapped(map));
            }
        }
        // Small files, pipes and anything that cannot be mapped: read it (a pipe no
        // further than the size limit).
        let mut bytes = Vec::new();
        (&mut file)
            .take(super::limits::MAX_MISSION_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        super::limits::check_file_size(bytes.len() as u64, origin)?;
        Ok(Source::Read(bytes))
    }

    pub(crate) fn bytes(&self) -> &[u8] {
        match self {
            Source::Mapped(m) => m.bytes(),
            Source::Read(v) => v,
        }
    }

    /// The text as an owned, UTF-8-checked `String` (for the full loader), or the
    /// problem naming the first invalid byte.
    pub(crate) fn into_text(self, origin: &str) -> Result<String, MissionError> {
        let bytes = match self {
            Source::Mapped(m) => m.bytes().to_vec(),
            Source::Read(v) => v,
        };
        String::from_utf8(bytes).map_err(|e| {
            MissionError::Invalid(vec![Problem {
                origin: origin.to_string(),
                line: None,
                entry: String::new(),
                message: format!(
                    "not UTF-8 text (invalid byte at offset {})",
                    e.utf8_error().valid_up_to()
                ),
            }])
        })
    }
}

/// A private read-only mapping of a whole file, unmapped on drop.
pub(crate) struct Map {
    ptr: *mut libc::c_void,
    len: usize,
}

impl Map {
    /// Map the first `len > 0` bytes of `file`; `None` if the system refuses (the
    /// caller then reads the file).
    fn new(file: &File, len: usize) -> Option<Map> {
        if len == 0 {
            return None;
        }
        // SAFETY: a fresh mapping (address chosen by the kernel, so no existing memory
        // is replaced) of an open file descriptor, read-only and private; the result
        // is checked against MAP_FAILED. No MAP_POPULATE: mapping every page at once
        // is one thread's work before the parse can start (0.16 ms for figure2-unit2's
        // 1.5 MB on the 2-core VM, against 0.02 ms without), while faults map 16 pages
        // each and happen in the parse's threads, each on its own chunk (the parse was
        // no slower: medians of 40 runs).
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ,
                libc::MAP_PRIVATE,
                file.as_raw_fd(),
                0,
            )
        };
        (ptr != libc::MAP_FAILED).then_some(Map { ptr, len })
    }

    fn bytes(&self) -> &[u8] {
        // SAFETY: `ptr..ptr + len` is a live read-only mapping owned by `self` (unmapped
        // only in `drop`), so the slice is in bounds and nothing in this process writes
        // to it. What a mapping cannot promise is that *other* processes leave the file
        // alone: a concurrent writer may change bytes under the slice, and truncating
        // the file makes access past the new end fault (SIGBUS), as for every mapped
        // file (memmap2 documents the same caveat). Replacing a mission file
        // atomically (write a new file, rename it over; what `rover` and editors do)
        // leaves this mapping on the old inode and is safe. Changed bytes cannot break
        // memory safety here: the only reader is the fast path, which treats them as
        // plain bytes (every index bounds-checked, no `str` made from them in place),
        // copies each string and number it keeps before checking it is UTF-8, and at
        // worst gives up or returns a mission that passed every validation rule on
        // the bytes it saw.
        unsafe { std::slice::from_raw_parts(self.ptr as *const u8, self.len) }
    }
}

impl Drop for Map {
    fn drop(&mut self) {
        // SAFETY: unmaps exactly the mapping made in `new`; no slice from `bytes`
        // outlives `self` (it borrows it).
        unsafe {
            libc::munmap(self.ptr, self.len);
        }
    }
}
