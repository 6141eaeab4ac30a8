//! Executive <-> controller: one decision, request/response.

use iceoryx2::prelude::ZeroCopySend;

use super::{Expect, MsgError, PROTOCOL_VERSION};
use rover_model::mission::MAX_RESOURCES;

/// "Which module next?" for plan position `plan_position` (activity type `activity`),
/// `level` levels done, current quality `quality`, resources actually left
/// `resources` (base units). `seq` is echoed in the answer.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rover.DecisionRequest.v1")]
pub struct DecisionRequest {
    pub version: u32,
    pub n_resources: u32,
    pub mission_hash: u64,
    pub seq: u64,
    pub plan_version: u64,
    pub plan_position: u32,
    pub activity: u32,
    pub level: u32,
    pub quality: u32,
    pub resources: [u64; MAX_RESOURCES],
}

/// Outcome of a decision request.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecisionStatus {
    /// `module` is the library's decision.
    Ok = 0,
    /// The controller holds no valid library yet.
    NoLibrary = 1,
    /// The request failed validation.
    Rejected = 2,
    /// The library in force has no table for this plan position / activity.
    NoTable = 3,
    /// The library in force was built for another plan version (exact mode).
    StalePlan = 4,
}

impl DecisionStatus {
    pub fn from_u32(v: u32) -> Option<DecisionStatus> {
        Some(match v {
            0 => DecisionStatus::Ok,
            1 => DecisionStatus::NoLibrary,
            2 => DecisionStatus::Rejected,
            3 => DecisionStatus::NoTable,
            4 => DecisionStatus::StalePlan,
            _ => return None,
        })
    }
}

/// The controller's answer: `module` (0 = skip) from the library of epoch `epoch`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rover.DecisionResponse.v1")]
pub struct DecisionResponse {
    pub version: u32,
    pub status: u32,
    pub mission_hash: u64,
    pub seq: u64,
    pub epoch: u64,
    pub region: u32,
    pub module: u32,
}

impl DecisionRequest {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mission_hash: u64,
        seq: u64,
        plan_version: u64,
        plan_position: u32,
        activity: u32,
        level: u32,
        quality: u32,
        resources: &[u64],
    ) -> DecisionRequest {
        DecisionRequest {
            version: PROTOCOL_VERSION,
            n_resources: resources.len().min(MAX_RESOURCES) as u32,
            mission_hash,
            seq,
            plan_version,
            plan_position,
            activity,
            level,
            quality,
            resources: super::to_wire(resources),
        }
    }

    /// Every field against the mission (the controller's side).
    pub fn validate(&self, ex: &Expect<'_>) -> Result<(), MsgError> {
        ex.header(self.version, self.mission_hash)?;
        let n = ex.resources(self.n_resources)?;
        let levels = ex.activity(self.activity)?;
        if self.level as usize >= levels {
            return Err(MsgError::out_of_range(
                "level",
                self.level as u64,
                levels as u64,
            ));
        }
        ex.quality(self.quality)?;
        ex.amounts(n, &self.resources)
    }
}

impl DecisionResponse {
    pub fn new(
        req: &DecisionRequest,
        status: DecisionStatus,
        epoch: u64,
        region: u32,
        module: u32,
    ) -> Self {
        DecisionResponse {
            version: PROTOCOL_VERSION,
            status: status as u32,
            mission_hash: req.mission_hash,
            seq: req.seq,
            epoch,
            region,
            module,
        }
    }

    pub fn status(&self) -> Option<DecisionStatus> {
        DecisionStatus::from_u32(self.status)
    }

    /// The executive's side: the answer to `req`, with a module admissible-by-index
    /// for the request's level. Returns the status (module checked only when `Ok`).
    pub fn validate(
        &self,
        ex: &Expect<'_>,
        req: &DecisionRequest,
    ) -> Result<DecisionStatus, MsgError> {
        ex.header(self.version, self.mission_hash)?;
        if self.seq != req.seq {
            return Err(MsgError::out_of_range("seq", self.seq, req.seq));
        }
        let status = self
            .status()
            .ok_or_else(|| MsgError::bad("decision status", self.status.to_string()))?;
        if status == DecisionStatus::Ok {
            ex.module(req.activity, req.level, self.module)?;
        }
        Ok(status)
    }
}
