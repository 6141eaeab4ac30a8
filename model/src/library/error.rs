//! Why a library blob or file was refused: one variant per reason, so a log line and a
//! test can say exactly what was wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    #[error("library truncated: needs at least {needed} bytes, has {found}")]
    Truncated { needed: u64, found: u64 },
    #[error("library length mismatch: header says {header} bytes, buffer has {found}")]
    LengthMismatch { header: u64, found: u64 },
    #[error("not a policy library (bad magic {found:02x?})")]
    BadMagic { found: [u8; 8] },
    #[error("unsupported library format version {found} (this build reads version {supported})")]
    UnsupportedVersion { found: u32, supported: u32 },
    #[error("library checksum mismatch: stored {stored:#018x}, computed {computed:#018x}")]
    ChecksumMismatch { stored: u64, computed: u64 },
    #[error("library table {table}, block {block}: checksum mismatch: stored {stored:#018x}, computed {computed:#018x}")]
    BlockChecksumMismatch {
        table: u32,
        block: u64,
        stored: u64,
        computed: u64,
    },
    #[error("library padding byte at {offset} is not zero")]
    PaddingNotZero { offset: u64 },
    #[error("library built for mission {found:#018x}, expected mission {expected:#018x}")]
    MissionMismatch { expected: u64, found: u64 },
    #[error("unknown library mode {0}")]
    UnknownMode(u32),
    #[error("library header field `{field}` has invalid value {value}")]
    BadHeaderField { field: &'static str, value: u64 },
    #[error("table directory at {offset} (+{len} bytes) lies outside the {total}-byte library")]
    DirectoryOutOfBounds { offset: u64, len: u64, total: u64 },
    #[error(
        "table {table}: {what} at {offset} (+{len} bytes) lies outside the {total}-byte library"
    )]
    TableOutOfBounds {
        table: u32,
        what: &'static str,
        offset: u64,
        len: u64,
        total: u64,
    },
    #[error("table {table}: offset {offset} is not {align}-byte aligned")]
    Misaligned { table: u32, offset: u64, align: u64 },
    #[error("table {table}: field `{field}` is {found}, expected {expected}")]
    TableDims {
        table: u32,
        field: &'static str,
        found: u64,
        expected: u64,
    },
    #[error("table {table}: key {key} does not follow key {previous} (keys must increase)")]
    KeysNotIncreasing { table: u32, key: u32, previous: u32 },
    #[error("table {table}, level {level}: module index {found} exceeds the level's largest module {max}")]
    ModuleOutOfRange {
        table: u32,
        level: u32,
        found: u8,
        max: u8,
    },
    #[error("library {what}: needed {needed}, got {found}")]
    BufferSize {
        what: &'static str,
        needed: u64,
        found: u64,
    },
    #[error("library builder: {0}")]
    Build(String),
    #[error("library file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("library file {path}: {reason}")]
    FileFormat { path: PathBuf, reason: String },
}
