//! Messages that cross process boundaries between the roles of the process set.
//!
//! Every type here is a plain `#[repr(C)]` value with a stable iceoryx2 type name, so
//! the four processes (and the latency harness) agree on the layout byte for byte. No
//! message is trusted: each has a `validate` that its receiver calls before using a
//! single field (protocol version, mission hash, every index against the mission).
//! A message that fails is logged and counted by the receiver, and dropped.

mod command;
mod decision;
mod error;
#[cfg(any(test, feature = "test-hooks"))]
pub mod forge;
mod library;
mod plan;
mod progress;
mod telemetry;

pub use command::{Command, Outcome, OutcomeStatus};
pub use decision::{DecisionRequest, DecisionResponse, DecisionStatus};
pub use error::MsgError;
pub use library::LibraryHeaderMsg;
pub use plan::{PlanEntryMsg, PlanMsg, PlanUpdate, MAX_PLAN};
pub use progress::{CompilerAck, Progress, RunState};
pub use telemetry::Telemetry;

use rover_model::mission::{Mission, MAX_RESOURCES};

/// Version of the wire protocol; every message carries it and receivers refuse others.
pub const PROTOCOL_VERSION: u32 = 1;

/// What a receiver checks messages against: the mission it runs and its model hash.
#[derive(Debug, Clone, Copy)]
pub struct Expect<'a> {
    pub mission: &'a Mission,
    pub mission_hash: u64,
}

impl<'a> Expect<'a> {
    pub fn new(mission: &'a Mission, mission_hash: u64) -> Expect<'a> {
        Expect {
            mission,
            mission_hash,
        }
    }

    /// The common header checks: protocol version and mission hash.
    pub fn header(&self, version: u32, mission_hash: u64) -> Result<(), MsgError> {
        if version != PROTOCOL_VERSION {
            return Err(MsgError::Version {
                found: version,
                expected: PROTOCOL_VERSION,
            });
        }
        if mission_hash != self.mission_hash {
            return Err(MsgError::MissionHash {
                found: mission_hash,
                expected: self.mission_hash,
            });
        }
        Ok(())
    }

    /// A resource count equal to the mission's.
    pub fn resources(&self, n: u32) -> Result<usize, MsgError> {
        let expected = self.mission.resources.len();
        if n as usize != expected || expected > MAX_RESOURCES {
            return Err(MsgError::out_of_range(
                "resource count",
                n as u64,
                expected as u64,
            ));
        }
        Ok(expected)
    }

    /// An activity type index, returning the number of its levels.
    pub fn activity(&self, activity: u32) -> Result<usize, MsgError> {
        let n = self.mission.activities.len();
        self.mission
            .activities
            .get(activity as usize)
            .map(|a| a.levels.len())
            .ok_or(MsgError::out_of_range(
                "activity",
                activity as u64,
                n as u64,
            ))
    }

    /// A (activity, level, module) triple; returns nothing but checks every index.
    pub fn module(&self, activity: u32, level: u32, module: u32) -> Result<(), MsgError> {
        let levels = self.activity(activity)?;
        if level as usize >= levels {
            return Err(MsgError::out_of_range("level", level as u64, levels as u64));
        }
        let count =
            self.mission.activities[activity as usize].levels[level as usize].module_count();
        if module as usize >= count {
            return Err(MsgError::out_of_range(
                "module",
                module as u64,
                count as u64,
            ));
        }
        Ok(())
    }

    pub fn quality(&self, q: u32) -> Result<(), MsgError> {
        let n = self.mission.quality_levels;
        if q as usize >= n {
            return Err(MsgError::out_of_range("quality", q as u64, n as u64));
        }
        Ok(())
    }

    /// Resource amounts: none above the allocation r0, unused slots zero.
    pub fn amounts(&self, n: usize, amounts: &[u64; MAX_RESOURCES]) -> Result<(), MsgError> {
        for (i, &a) in amounts.iter().enumerate() {
            let limit = self
                .mission
                .resources
                .get(i)
                .map(|r| r.initial)
                .unwrap_or(0);
            if (i < n && a > limit) || (i >= n && a != 0) {
                return Err(MsgError::out_of_range("resource amount", a, limit));
            }
        }
        Ok(())
    }
}

/// Copy a resource vector into the fixed wire array (extra entries are dropped; the
/// mission never has more than [`MAX_RESOURCES`]).
pub fn to_wire(amounts: &[u64]) -> [u64; MAX_RESOURCES] {
    let mut out = [0u64; MAX_RESOURCES];
    for (o, a) in out.iter_mut().zip(amounts) {
        *o = *a;
    }
    out
}

#[cfg(test)]
mod tests;
