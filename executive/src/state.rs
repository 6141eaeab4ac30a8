//! The executive's state, rebuilt by replaying the journal: a restarted executive
//! continues exactly where the last acknowledged record left it.

use rover_model::{Grid, Mission, PlanEntry};

use crate::record::{Record, Step};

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
    /// `after` / `after_any`, see `crate::run::graph`; else 0).
    pub frontier: usize,
    /// Resources actually left (base units); never negative.
    pub resources: Vec<u64>,
    /// Conservative grid budget (grid units): what the policies were compiled for.
    pub budget: Vec<u64>,
    /// Reward of the episode so far.
    pub reward: f64,
    pub next_command_id: u64,
    pub in_flight: Option<InFlight>,
    /// Partially ordered plans (`crate::order`): entries done or under way, and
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

    pub fn apply(&mut self, mission: &Mission, grid: &Grid, rec: &Record) {
        match rec {
            Record::Start { runs, .. } => self.runs = *runs,
            Record::EpisodeStart { episode } => {
                self.episode = *episode;
                self.in_episode = true;
                if self.plan != mission.plan {
                    self.plan = mission.plan.clone();
                    self.plan_version += 1;
                }
                self.position = 0;
                self.level = 0;
                self.quality = 0;
                self.attempt = 0;
                self.frontier = 0;
                self.resources = mission.initial();
                self.budget = initial_budget(mission, grid);
                self.reward = 0.0;
                self.in_flight = None;
                self.order_done = 0;
                self.choose_next = true;
            }
            Record::PlanChange {
                plan_version,
                update_id,
                plan,
                ..
            } => {
                self.plan = plan
                    .iter()
                    .map(|&(activity, weight)| PlanEntry {
                        activity: activity as usize,
                        weight,
                    })
                    .collect();
                self.plan_version = *plan_version;
                self.last_update_id = *update_id;
            }
            Record::Commanded {
                command_id,
                module,
                quality_in,
                resources_before,
                proposed,
                source,
                epoch,
                decision_ns,
                ..
            } => {
                self.next_command_id = self.next_command_id.max(command_id + 1);
                self.in_flight = Some(InFlight {
                    command_id: *command_id,
                    module: *module,
                    quality_in: *quality_in,
                    resources_before: resources_before.clone(),
                    proposed: *proposed,
                    source: *source,
                    epoch: *epoch,
                    decision_ns: *decision_ns,
                });
            }
            Record::Step(Step {
                quality_out,
                resources_after,
                budget_after,
                command_id,
                ..
            }) => {
                self.next_command_id = self.next_command_id.max(command_id + 1);
                self.in_flight = None;
                self.resources = resources_after.clone();
                self.budget = budget_after.clone();
                self.quality = *quality_out as usize;
                self.level += 1;
                self.attempt = 0;
            }
            Record::ActivityDone { reward, .. } => {
                self.reward += reward;
                self.position += 1;
                self.choose_next = true;
                self.level = 0;
                self.quality = 0;
                self.attempt = 0;
                self.frontier = 0;
            }
            Record::EpisodeEnd { .. } => {
                self.in_episode = false;
                self.episodes_done += 1;
                self.episode += 1;
            }
            Record::Ext(e) => crate::ext::apply(self, e),
        }
    }
}

/// The grid point of the allocation: the top of the grid for a base mission; below it
/// when the grid reaches up to a renewable resource's capacity (extensions).
pub fn initial_budget(mission: &Mission, grid: &Grid) -> Vec<u64> {
    grid.point(&mission.initial())
        .into_iter()
        .map(|p| p as u64)
        .collect()
}

/// The budget after using `used`: the grid model's `g - ceil(use/step)`, never above
/// the grid point of what is actually left (both conservative; never negative).
pub fn budget_after(grid: &Grid, budget: &[u64], used: &[u64], left: &[u64]) -> Vec<u64> {
    let cost = grid.cost(used);
    let point = grid.point(left);
    budget
        .iter()
        .zip(cost)
        .zip(point)
        .map(|((&b, c), p)| b.saturating_sub(c as u64).min(p as u64))
        .collect()
}
