//! Plans on the wire: the plan in force (inside [`super::Progress`]) and plan updates
//! uplinked by `rover uplink`.

use iceoryx2::prelude::ZeroCopySend;

use super::{Expect, MsgError, PROTOCOL_VERSION};
use rover_model::mission::PlanEntry;

/// Most plan entries a message carries: the plan the process set runs
/// (`rover_model::mission::limits::MAX_RUN_PLAN`).
pub const MAX_PLAN: usize = rover_model::mission::limits::MAX_RUN_PLAN;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rover.PlanEntry.v1")]
pub struct PlanEntryMsg {
    pub activity: u32,
    pub reserved: u32,
    pub weight: f64,
}

/// A plan of up to [`MAX_PLAN`] entries.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rover.Plan.v1")]
pub struct PlanMsg {
    pub len: u32,
    pub reserved: u32,
    pub entries: [PlanEntryMsg; MAX_PLAN],
}

impl PlanMsg {
    pub fn from_plan(plan: &[PlanEntry]) -> Result<PlanMsg, MsgError> {
        if plan.len() > MAX_PLAN {
            return Err(MsgError::out_of_range(
                "plan length",
                plan.len() as u64,
                MAX_PLAN as u64,
            ));
        }
        let mut msg = PlanMsg {
            len: plan.len() as u32,
            reserved: 0,
            entries: [PlanEntryMsg {
                activity: 0,
                reserved: 0,
                weight: 0.0,
            }; MAX_PLAN],
        };
        for (m, e) in msg.entries.iter_mut().zip(plan) {
            m.activity = e.activity as u32;
            m.weight = e.weight;
        }
        Ok(msg)
    }

    /// Validate and convert: length in range, activities exist, weights finite, >= 0.
    pub fn to_plan(&self, ex: &Expect<'_>) -> Result<Vec<PlanEntry>, MsgError> {
        let len = self.len as usize;
        if len > MAX_PLAN {
            return Err(MsgError::out_of_range(
                "plan length",
                len as u64,
                MAX_PLAN as u64,
            ));
        }
        self.entries[..len]
            .iter()
            .map(|e| {
                ex.activity(e.activity)?;
                if !e.weight.is_finite() || e.weight < 0.0 {
                    return Err(MsgError::bad("plan weight", e.weight.to_string()));
                }
                Ok(PlanEntry {
                    activity: e.activity as usize,
                    weight: e.weight,
                })
            })
            .collect()
    }
}

/// A new plan for the rest of the current episode, from the ground (`rover uplink`).
/// The executive applies it between two activities: the activities not yet started
/// are replaced by `plan`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rover.PlanUpdate.v1")]
pub struct PlanUpdate {
    pub version: u32,
    pub reserved: u32,
    pub mission_hash: u64,
    /// Chosen by the sender (unique per update); echoed in `Progress::last_update_id`.
    pub update_id: u64,
    pub plan: PlanMsg,
}

impl PlanUpdate {
    pub fn new(
        mission_hash: u64,
        update_id: u64,
        plan: &[PlanEntry],
    ) -> Result<PlanUpdate, MsgError> {
        Ok(PlanUpdate {
            version: PROTOCOL_VERSION,
            reserved: 0,
            mission_hash,
            update_id,
            plan: PlanMsg::from_plan(plan)?,
        })
    }

    pub fn validate(&self, ex: &Expect<'_>) -> Result<Vec<PlanEntry>, MsgError> {
        ex.header(self.version, self.mission_hash)?;
        if self.update_id == 0 {
            return Err(MsgError::bad("update id", "0 is reserved"));
        }
        self.plan.to_plan(ex)
    }
}
