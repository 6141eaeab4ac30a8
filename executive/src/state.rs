//! The executive's state, rebuilt by replaying the journal (`crate::replay`): a
//! restarted executive continues exactly where the last acknowledged record left it.

use rover_model::{Grid, Mission, PlanEntry};

use crate::accounting::initial_budget;

/// A command journaled as sent but whose outcome was not journaled yet.
#[derive(Debug, Clone, PartialEq)]
pub struct InFlight {
    pub command_id: u64,
    pub module: u32,
    pub quality_in: u32,
    pub resources_before: Vec<u64>,
    pub proposed: u32,
    pub source: crate::record::DecisionSource,
    pub epoch: u64,
    pub decision_ns: u64,
}

#[derive(Debug, Clone)]
pub struct State {
    pub runs: u64,
    /// Current (or next) episode.
    pub episode: u64,
    pub episodes_done: u64,
    pub in_episode: bool,
    pub plan: Vec<PlanEntry>,
    pub plan_version: u64,
    pub last_update_id: u64,
    /// Plan position of the activity under way (or next).
    pub position: usize,
    /// Levels done in the activity under way.
    pub level: usize,
    pub quality: usize,
    /// Attempts already made at the level under way (extension `retries`; else 0).
    pub attempt: usize,
    /// Frontier state (`GraphStates` index) of the task-graph activity under way (extension
    /// `after` / `after_any`, see `crate::run::task_graph`; else 0).
    pub frontier: usize,
    /// Resources actually left (base units); never negative.
    pub resources: Vec<u64>,
    /// Conservative grid budget (grid units): what the policies were compiled for.
    pub budget: Vec<u64>,
    /// Reward of the episode so far.
    pub reward: f64,
    pub next_command_id: u64,
    pub in_flight: Option<InFlight>,
    /// Partially ordered plans (`crate::run::order`): entries done or under way, and
    /// whether the next entry is still to be chosen (set at every activity boundary,
    /// cleared by the journaled choice).
    pub order_done: u64,
    pub choose_next: bool,
}

impl State {
    pub fn new(mission: &Mission, grid: &Grid, runs: u64) -> State {
        State {
            runs,
            episode: 0,
            episodes_done: 0,
            in_episode: false,
            plan: mission.plan.clone(),
            plan_version: 1,
            last_update_id: 0,
            position: 0,
            level: 0,
            quality: 0,
            attempt: 0,
            frontier: 0,
            resources: mission.initial(),
            budget: initial_budget(mission, grid),
            reward: 0.0,
            next_command_id: 1,
            in_flight: None,
            order_done: 0,
            choose_next: true,
        }
    }
}
