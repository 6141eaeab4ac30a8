//! Libraries on disk: a small file magic, then postcard of [`LibraryFile`] (metadata +
//! the blob). The metadata repeats the blob's identity so a file can be listed without
//! validating it, and loading checks that both agree. Writes are atomic (temp file in
//! the same directory, fsync, rename, fsync of the directory), so a crash never leaves
//! a half-written library where the controller's fallback would read it.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::LibraryError;
use super::view::{LibraryMode, LibraryView};

/// First bytes of a library file (distinct from the blob magic: a file is not a blob).
pub const FILE_MAGIC: [u8; 8] = *b"ROVLIBF1";

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LibraryFileMeta {
    pub format_version: u32,
    pub mission_hash: u64,
    pub region: u32,
    pub epoch: u64,
    pub mode: LibraryMode,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LibraryFile {
    pub meta: LibraryFileMeta,
    pub blob: Vec<u8>,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> LibraryError + '_ {
    move |source| LibraryError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn format_err(path: &Path, reason: impl Into<String>) -> LibraryError {
    LibraryError::FileFormat {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Write `bytes` to `path` atomically: readers see the old file or the new one, never
/// a mix, even across a crash or power loss.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_parts(path, &[bytes])
}

/// [`write_atomic`] of the concatenation of `parts`.
pub fn write_atomic_parts(path: &Path, parts: &[&[u8]]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("path has no file name"))?;
    let tmp = dir.join(format!(
        ".{}.tmp.{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        for part in parts {
            f.write_all(part)?;
        }
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        // The rename is durable only once the directory entry is.
        fs::File::open(&dir)?.sync_all()
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// Validate `blob` and save it as a library file.
pub fn save(path: &Path, blob: &[u8]) -> Result<(), LibraryError> {
    let view = LibraryView::parse(blob)?;
    let h = view.header();
    let meta = LibraryFileMeta {
        format_version: h.format_version,
        mission_hash: h.mission_hash,
        region: h.region,
        epoch: h.epoch,
        mode: h.mode,
    };
    // Postcard of a `LibraryFile` is its fields in order, the blob as its length
    // (varint) then its bytes: the head is encoded here and the blob written where it
    // lies (an exact library is tens of MB; copying it twice doubled the compiler's
    // memory for every refresh).
    let mut head = FILE_MAGIC.to_vec();
    head.extend(
        postcard::to_allocvec(&(&meta, blob.len())).map_err(|e| format_err(path, e.to_string()))?,
    );
    write_atomic_parts(path, &[&head, blob]).map_err(io_err(path))
}

/// Load a library file; the blob is fully validated (checksum, bounds) and must agree
/// with the file's metadata. Returns the blob, ready for [`LibraryView::parse`].
pub fn load(path: &Path) -> Result<(LibraryFileMeta, Vec<u8>), LibraryError> {
    let bytes = fs::read(path).map_err(io_err(path))?;
    decode(path, &bytes)
}

/// [`load`] on bytes already read (`path` only names them in errors).
pub fn decode(path: &Path, bytes: &[u8]) -> Result<(LibraryFileMeta, Vec<u8>), LibraryError> {
    if bytes.len() < FILE_MAGIC.len() || bytes[..FILE_MAGIC.len()] != FILE_MAGIC {
        return Err(format_err(path, "not a library file (bad file magic)"));
    }
    let (file, rest): (LibraryFile, &[u8]) = postcard::take_from_bytes(&bytes[FILE_MAGIC.len()..])
        .map_err(|e| format_err(path, format!("bad metadata: {e}")))?;
    if !rest.is_empty() {
        return Err(format_err(path, format!("{} trailing bytes", rest.len())));
    }
    let view = LibraryView::parse(&file.blob)?;
    let h = view.header();
    let m = &file.meta;
    if m.format_version != h.format_version
        || m.mission_hash != h.mission_hash
        || m.region != h.region
        || m.epoch != h.epoch
        || m.mode != h.mode
    {
        return Err(format_err(
            path,
            "metadata disagrees with the library header",
        ));
    }
    Ok((file.meta, file.blob))
}
