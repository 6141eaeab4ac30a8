//! What the executive journals: one record per step, written (fsync'd) before the
//! step's effects are relied on, so a restarted executive resumes exactly.

use serde::{Deserialize, Serialize};

/// How a module was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum DecisionSource {
    /// The controller answered within the deadline.
    Controller,
    /// Past the deadline (or a non-Ok answer): the executive's own read-only copy of
    /// the library in force.
    FallbackLibrary,
    /// No library at all: the most conservative admissible module.
    FallbackConservative,
}

/// One journal record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// First record of a run directory.
    Start {
        mission_hash: u64,
        runs: u64,
    },
    EpisodeStart {
        episode: u64,
    },
    /// The plan in force changed (uplink); `plan` is the whole plan, `(activity, weight)`.
    PlanChange {
        episode: u64,
        plan_version: u64,
        update_id: u64,
        at_position: u32,
        plan: Vec<(u32, f64)>,
    },
    /// A command is about to be sent (its id is then never reused).
    Commanded {
        episode: u64,
        position: u32,
        level: u32,
        command_id: u64,
        module: u32,
        quality_in: u32,
        resources_before: Vec<u64>,
        /// How the module was chosen (kept so a resumed step journals it).
        proposed: u32,
        source: DecisionSource,
        epoch: u64,
        decision_ns: u64,
    },
    /// A level completed (module 0 = skip, executed without a command).
    Step(Step),
    /// An activity completed with its final quality.
    ActivityDone {
        episode: u64,
        position: u32,
        activity: u32,
        quality: u32,
        reward: f64,
    },
    EpisodeEnd {
        episode: u64,
        reward: f64,
        resources_left: Vec<u64>,
    },
    /// Extension missions and plan repair (see `crate::ext`). Appended last so
    /// journals written before it decode unchanged (postcard numbers variants in order).
    Ext(crate::ext::ExtRecord),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    pub episode: u64,
    pub position: u32,
    pub activity: u32,
    pub level: u32,
    /// 0 for a skip (no command sent).
    pub command_id: u64,
    pub module: u32,
    /// The module the decision proposed (differs from `module` when it did not fit).
    pub proposed: u32,
    pub source: DecisionSource,
    /// Library epoch the decision came from (0: none).
    pub epoch: u64,
    pub quality_in: u32,
    pub quality_out: u32,
    /// Outcome status (see `rover_transport::msg::OutcomeStatus`).
    pub status: u32,
    pub used: Vec<u64>,
    pub resources_after: Vec<u64>,
    /// Conservative grid budget after the step (grid units).
    pub budget_after: Vec<u64>,
    /// Decision round trip, nanoseconds (controller answers only; 0 otherwise).
    pub decision_ns: u64,
    /// Whole step wall time: decision, command, outcome, journal.
    pub step_ns: u64,
}
