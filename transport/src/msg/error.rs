//! Why a message was refused.

/// A message that failed validation. Receivers log it (one line) and count it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MsgError {
    #[error("protocol version {found}, expected {expected}")]
    Version { found: u32, expected: u32 },
    #[error("mission hash {found:#018x}, expected {expected:#018x}")]
    MissionHash { found: u64, expected: u64 },
    #[error("{what} {found} out of range (limit {limit})")]
    OutOfRange {
        what: &'static str,
        found: u64,
        limit: u64,
    },
    #[error("bad {what}: {detail}")]
    Bad { what: &'static str, detail: String },
}

impl MsgError {
    pub fn out_of_range(what: &'static str, found: u64, limit: u64) -> MsgError {
        MsgError::OutOfRange { what, found, limit }
    }

    pub fn bad(what: &'static str, detail: impl Into<String>) -> MsgError {
        MsgError::Bad {
            what,
            detail: detail.into(),
        }
    }
}
