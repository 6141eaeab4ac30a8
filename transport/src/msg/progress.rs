//! Executive -> compiler (and `rover up`): where the executive is in the plan.

use iceoryx2::prelude::ZeroCopySend;

use super::{Expect, MsgError, PlanMsg, PROTOCOL_VERSION};
use rover_model::mission::{PlanEntry, MAX_RESOURCES};

#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    /// Waiting for the controller and the sim.
    Starting = 0,
    /// Executing episode `episode`.
    Running = 1,
    /// All `runs` episodes are complete.
    Done = 2,
}

/// Published at each activity boundary and after each plan change: plan position of
/// the next activity, the resources left, the plan in force and its version.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rover.Progress.v1")]
pub struct Progress {
    pub version: u32,
    pub state: u32,
    pub mission_hash: u64,
    pub episode: u64,
    pub episodes_done: u64,
    pub runs: u64,
    /// Increases with every plan change (episode start, plan update).
    pub plan_version: u64,
    /// The last plan update applied (0: none).
    pub last_update_id: u64,
    /// Plan position of the next activity (== plan length at the end of an episode).
    pub plan_position: u32,
    pub n_resources: u32,
    /// Resources actually left (base units).
    pub resources: [u64; MAX_RESOURCES],
    /// The conservative budget the policies see (base units, <= `resources`): what
    /// the compiler estimates the OC from.
    pub budget: [u64; MAX_RESOURCES],
    pub plan: PlanMsg,
}

impl Progress {
    pub fn run_state(&self) -> Option<RunState> {
        Some(match self.state {
            0 => RunState::Starting,
            1 => RunState::Running,
            2 => RunState::Done,
            _ => return None,
        })
    }

    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mission_hash: u64,
        state: RunState,
        episode: u64,
        episodes_done: u64,
        runs: u64,
        plan_version: u64,
        last_update_id: u64,
        plan_position: usize,
        resources: &[u64],
        budget: &[u64],
        plan: &[PlanEntry],
    ) -> Result<Progress, MsgError> {
        Ok(Progress {
            version: PROTOCOL_VERSION,
            state: state as u32,
            mission_hash,
            episode,
            episodes_done,
            runs,
            plan_version,
            last_update_id,
            plan_position: plan_position as u32,
            n_resources: resources.len().min(MAX_RESOURCES) as u32,
            resources: super::to_wire(resources),
            budget: super::to_wire(budget),
            plan: PlanMsg::from_plan(plan)?,
        })
    }

    /// Returns the plan in force after checking every field.
    pub fn validate(&self, ex: &Expect<'_>) -> Result<Vec<PlanEntry>, MsgError> {
        ex.header(self.version, self.mission_hash)?;
        self.run_state()
            .ok_or_else(|| MsgError::bad("run state", self.state.to_string()))?;
        let n = ex.resources(self.n_resources)?;
        ex.amounts(n, &self.resources)?;
        ex.amounts(n, &self.budget)?;
        let plan = self.plan.to_plan(ex)?;
        if self.plan_position as usize > plan.len() {
            return Err(MsgError::out_of_range(
                "plan position",
                self.plan_position as u64,
                plan.len() as u64,
            ));
        }
        if self.episodes_done > self.runs {
            return Err(MsgError::out_of_range(
                "episodes done",
                self.episodes_done,
                self.runs,
            ));
        }
        Ok(plan)
    }
}

/// Compiler -> executive: "I have seen your progress for (episode, plan version,
/// position), and the library for it is epoch `epoch`". In regions mode the
/// executive waits for it at each activity boundary, so every activity runs the
/// policy of its own region (the library is always published before the ack).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rover.CompilerAck.v1")]
pub struct CompilerAck {
    pub version: u32,
    pub region: u32,
    pub mission_hash: u64,
    pub episode: u64,
    pub plan_version: u64,
    pub epoch: u64,
    pub position: u32,
    pub reserved: u32,
}

impl CompilerAck {
    pub fn new(
        mission_hash: u64,
        episode: u64,
        plan_version: u64,
        position: u32,
        epoch: u64,
        region: u32,
    ) -> Self {
        CompilerAck {
            version: PROTOCOL_VERSION,
            region,
            mission_hash,
            episode,
            plan_version,
            epoch,
            position,
            reserved: 0,
        }
    }

    pub fn validate(&self, ex: &Expect<'_>) -> Result<(), MsgError> {
        ex.header(self.version, self.mission_hash)?;
        if self.position as usize > super::MAX_PLAN {
            return Err(MsgError::out_of_range(
                "position",
                self.position as u64,
                super::MAX_PLAN as u64,
            ));
        }
        Ok(())
    }
}
