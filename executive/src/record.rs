//! What the executive journals: one record per step, written (fsync'd) before the
//! step's effects are relied on, so a restarted executive resumes exactly. Every
//! record type is here; their replay is `crate::replay`.
//!
//! The journal is postcard, which numbers enum variants in order: new variants go
//! last so that journals written before them decode unchanged.

use rover_model::PlanEntry;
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
    /// Renewals, aborts and retries, task graphs, partial orders and plan repair
    /// (appended last, so base journals decode unchanged).
    Ext(ExtRecord),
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

/// Journal records of extension missions and of plan repair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ExtRecord {
    /// One attempt of a level of an extension mission.
    Step(ExtStep),
    /// The executive repaired the plan (`crate::repair`); replaces the plan.
    Repair(Repair),
    /// One level of a task-graph activity finished (run or skipped; see
    /// `crate::run::task_graph`). New variants go last so earlier journals decode unchanged.
    Graph(GraphStep),
    /// The executive chose the next entry of a partially ordered plan
    /// (`crate::run::order`); moves to the chosen pair's position.
    Order(OrderChoice),
}

impl ExtRecord {
    /// The level step this record journals, if it is one (an attempt of a sequence
    /// level, or a level of a task graph).
    pub fn step(&self) -> Option<&ExtStep> {
        match self {
            ExtRecord::Step(s) => Some(s),
            ExtRecord::Graph(g) => Some(&g.ext),
            ExtRecord::Repair(_) | ExtRecord::Order(_) => None,
        }
    }
}

/// One level of a task-graph activity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphStep {
    /// `step.level` / `step.module` / `step.proposed` are the real level and modules
    /// (not wire choices); `attempt` is 0 and `retry` false (no retries in a graph).
    pub ext: ExtStep,
    /// Frontier state (`rover_model::mission::task_graph::GraphStates` index) the level was
    /// chosen in, and the one it led to.
    pub frontier: u32,
    pub frontier_after: u32,
    /// The wire choice commanded (`rover_model::mission::task_graph::Choices`); 0 when the
    /// level was skipped (nothing commanded).
    pub choice: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtStep {
    /// As a base step; `level` is the real level, `resources_after` includes the
    /// renewal, `status` says whether the module was aborted.
    pub step: Step,
    /// Attempt number at this level (0 = first).
    pub attempt: u32,
    /// What the outcome renewed (base units, before the capacity clamp).
    pub renewed: Vec<u64>,
    /// The level stays open for another attempt.
    pub retry: bool,
}

/// One journaled choice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderChoice {
    pub episode: u64,
    /// Entries of the partial order done before this choice (bitmask).
    pub done: u64,
    /// The chosen entry (`None`: every entry is done, the episode ends).
    pub entry: Option<u32>,
    /// Its pair-plan position (the plan length when `entry` is `None`).
    pub position: u32,
    /// Flat grid index of the conservative budget the table was read at.
    pub r: u32,
    /// The table answered (false: the entry was the first ready one, see the log).
    pub from_table: bool,
    /// Wall time of the lookup, nanoseconds.
    pub ns: u64,
}

/// A repair, as journaled (`ExtRecord::Repair`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Repair {
    pub episode: u64,
    /// Plan version after the repair.
    pub plan_version: u64,
    pub at_position: u32,
    /// The whole plan after the repair, `(activity, weight)`.
    pub plan: Vec<(u32, f64)>,
    /// The activities not started yet, before the repair (for the summary's exact
    /// comparison of repairing against not repairing).
    pub before: Vec<(u32, f64)>,
    pub dropped: Vec<Dropped>,
    /// The remaining activities were reordered by value per resource.
    pub reordered: bool,
    /// Why the plan was infeasible.
    pub reason: String,
    /// Resources left (base units) when it was repaired.
    pub resources: Vec<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dropped {
    /// Position in the plan before the repair.
    pub position: u32,
    pub activity: u32,
    pub why: String,
}

/// A plan as the journal holds it, `(activity, weight)` per entry, as plan entries.
pub fn plan_entries(plan: &[(u32, f64)]) -> Vec<PlanEntry> {
    plan.iter()
        .map(|&(activity, weight)| PlanEntry {
            activity: activity as usize,
            weight,
        })
        .collect()
}
