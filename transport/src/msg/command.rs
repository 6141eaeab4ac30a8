//! Executive <-> sim: execute one module; its outcome.
//!
//! Every command carries a unique `command_id`; the sim executes an id at most once
//! and answers a repeat with the recorded outcome, so the executive may re-send a
//! command in flight (after a sim restart, or its own) without running it twice.

use iceoryx2::prelude::ZeroCopySend;

use super::{Expect, MsgError, PROTOCOL_VERSION};
use rover_model::mission::MAX_RESOURCES;

/// Run module `module` of level `level` of activity type `activity` (plan position
/// `plan_position` of episode `episode`) from input quality `quality_in`, with
/// `resources_before` left (base units).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rover.Command.v1")]
pub struct Command {
    pub version: u32,
    pub n_resources: u32,
    pub mission_hash: u64,
    pub command_id: u64,
    pub episode: u64,
    pub plan_position: u32,
    pub activity: u32,
    pub level: u32,
    pub module: u32,
    pub quality_in: u32,
    pub reserved: u32,
    pub resources_before: [u64; MAX_RESOURCES],
}

#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum OutcomeStatus {
    /// The module ran; `quality_out` and `used` are what happened.
    Ok = 0,
    /// An injected module failure: quality 0, resources still used.
    Failed = 1,
    /// The hardware ran out of a resource mid-module: stopped, quality 0, used what
    /// was left.
    Aborted = 2,
    /// The command failed the sim's validation; nothing ran.
    Rejected = 3,
}

impl OutcomeStatus {
    pub fn from_u32(v: u32) -> Option<OutcomeStatus> {
        Some(match v {
            0 => OutcomeStatus::Ok,
            1 => OutcomeStatus::Failed,
            2 => OutcomeStatus::Aborted,
            3 => OutcomeStatus::Rejected,
            _ => return None,
        })
    }
}

/// What executing command `command_id` did.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rover.Outcome.v2")]
pub struct Outcome {
    pub version: u32,
    pub status: u32,
    pub mission_hash: u64,
    pub command_id: u64,
    pub episode: u64,
    pub quality_out: u32,
    pub n_resources: u32,
    pub used: [u64; MAX_RESOURCES],
    /// The sim's hardware clock after the module (microseconds of simulated time).
    pub sim_time_us: u64,
    /// Renewed amounts (extension `renew`; base units, before the capacity
    /// clamp the executive applies); zero for base missions and aborted modules.
    pub renewed: [u64; MAX_RESOURCES],
}

impl Command {
    /// The sim's side.
    pub fn validate(&self, ex: &Expect<'_>) -> Result<(), MsgError> {
        ex.header(self.version, self.mission_hash)?;
        let n = ex.resources(self.n_resources)?;
        ex.module(self.activity, self.level, self.module)?;
        ex.quality(self.quality_in)?;
        if self.plan_position as usize >= super::MAX_PLAN {
            return Err(MsgError::out_of_range(
                "plan position",
                self.plan_position as u64,
                super::MAX_PLAN as u64,
            ));
        }
        ex.amounts(n, &self.resources_before)
    }
}

impl Outcome {
    pub fn new(
        cmd: &Command,
        status: OutcomeStatus,
        quality_out: u32,
        used: &[u64],
        sim_time_us: u64,
    ) -> Outcome {
        Outcome {
            version: PROTOCOL_VERSION,
            status: status as u32,
            mission_hash: cmd.mission_hash,
            command_id: cmd.command_id,
            episode: cmd.episode,
            quality_out,
            n_resources: cmd.n_resources,
            used: super::to_wire(used),
            sim_time_us,
            renewed: [0; MAX_RESOURCES],
        }
    }

    /// The same outcome with the renewal of an extended mission.
    pub fn with_renewed(mut self, renewed: &[u64]) -> Outcome {
        self.renewed = super::to_wire(renewed);
        self
    }

    pub fn status(&self) -> Option<OutcomeStatus> {
        OutcomeStatus::from_u32(self.status)
    }

    /// The executive's side: an answer to `cmd`, quality in range, no resource used
    /// beyond what was left when the command was sent.
    pub fn validate(&self, ex: &Expect<'_>, cmd: &Command) -> Result<OutcomeStatus, MsgError> {
        ex.header(self.version, self.mission_hash)?;
        if self.command_id != cmd.command_id || self.episode != cmd.episode {
            return Err(MsgError::out_of_range(
                "command id",
                self.command_id,
                cmd.command_id,
            ));
        }
        let n = ex.resources(self.n_resources)?;
        ex.quality(self.quality_out)?;
        let status = self
            .status()
            .ok_or_else(|| MsgError::bad("outcome status", self.status.to_string()))?;
        for i in 0..MAX_RESOURCES {
            let limit = if i < n { cmd.resources_before[i] } else { 0 };
            if self.used[i] > limit {
                return Err(MsgError::out_of_range("resource used", self.used[i], limit));
            }
            if i >= n && self.renewed[i] != 0 {
                return Err(MsgError::out_of_range(
                    "resource renewed",
                    self.renewed[i],
                    0,
                ));
            }
        }
        Ok(status)
    }
}
