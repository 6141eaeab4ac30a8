//! Replay of the journal: how each record moves the executive's state, so that a
//! restarted executive continues exactly where the last acknowledged record left it.
//! The records themselves are `crate::record`.

use rover_model::{Grid, Mission};

use crate::accounting::initial_budget;
use crate::record::{plan_entries, ExtRecord, OrderChoice, Record, Step};
use crate::state::{InFlight, State};

impl State {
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
                self.plan = plan_entries(plan);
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
            Record::Ext(e) => apply_ext(self, e),
        }
    }
}

/// Replay of an [`ExtRecord`].
fn apply_ext(s: &mut State, rec: &ExtRecord) {
    match rec {
        ExtRecord::Step(e) => {
            let st = &e.step;
            s.next_command_id = s.next_command_id.max(st.command_id + 1);
            s.in_flight = None;
            s.resources = st.resources_after.clone();
            s.budget = st.budget_after.clone();
            if e.retry {
                s.attempt = e.attempt as usize + 1;
            } else {
                s.quality = st.quality_out as usize;
                s.level += 1;
                s.attempt = 0;
            }
        }
        ExtRecord::Graph(g) => {
            // A graph step finishes one level; the activity's quality is the output of
            // its last level, which is always the last to finish (the only sink).
            apply_ext(s, &ExtRecord::Step(g.ext.clone()));
            s.frontier = g.frontier_after as usize;
        }
        ExtRecord::Order(c) => apply_order(s, c),
        ExtRecord::Repair(r) => {
            s.plan = plan_entries(&r.plan);
            s.plan_version = r.plan_version;
        }
    }
}

/// Replay of a choice of the next entry of a partially ordered plan.
fn apply_order(s: &mut State, c: &OrderChoice) {
    s.position = c.position as usize;
    s.order_done = c.done | c.entry.map_or(0, |e| 1u64 << e);
    s.choose_next = false;
    s.level = 0;
    s.quality = 0;
    s.attempt = 0;
}
