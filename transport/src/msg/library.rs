//! The user header of a published library sample (compiler -> controller, executive).
//!
//! The payload is the library blob of `rover_model::library` (its own header, checksum and
//! tables); this small header says what plan the blob was built for, which the blob
//! itself does not know.

use iceoryx2::prelude::ZeroCopySend;

use super::{MsgError, PROTOCOL_VERSION};

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("rover.LibraryHeader.v1")]
pub struct LibraryHeaderMsg {
    pub version: u32,
    /// 1 = exact per plan position, 2 = region per activity type (as the blob).
    pub mode: u32,
    pub mission_hash: u64,
    pub epoch: u64,
    /// Exact mode: the plan version whose positions the tables are keyed by.
    pub plan_version: u64,
    /// Length of the blob in the payload (the payload may be longer).
    pub blob_len: u64,
    pub region: u32,
    pub reserved: u32,
}

impl LibraryHeaderMsg {
    pub fn new(
        mode: u32,
        mission_hash: u64,
        epoch: u64,
        plan_version: u64,
        blob_len: usize,
        region: u32,
    ) -> Self {
        LibraryHeaderMsg {
            version: PROTOCOL_VERSION,
            mode,
            mission_hash,
            epoch,
            plan_version,
            blob_len: blob_len as u64,
            region,
            reserved: 0,
        }
    }

    /// Header checks before the blob itself is parsed.
    pub fn validate(&self, mission_hash: u64, payload_len: usize) -> Result<(), MsgError> {
        if self.version != PROTOCOL_VERSION {
            return Err(MsgError::Version {
                found: self.version,
                expected: PROTOCOL_VERSION,
            });
        }
        if self.mission_hash != mission_hash {
            return Err(MsgError::MissionHash {
                found: self.mission_hash,
                expected: mission_hash,
            });
        }
        if self.blob_len as usize > payload_len {
            return Err(MsgError::out_of_range(
                "blob length",
                self.blob_len,
                payload_len as u64,
            ));
        }
        if self.mode != 1 && self.mode != 2 {
            return Err(MsgError::bad("library mode", self.mode.to_string()));
        }
        Ok(())
    }
}
