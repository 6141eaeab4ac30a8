//! One step of the executive: re-send the command in flight or decide, journal the
//! command, wait for its outcome, account for it, journal the step. One loop for
//! every kind of level; what differs between a level of a sequence (with or without
//! renewals, aborts and retries) and a level of a task graph is the small rule of
//! [`Level`]: the decision key and fallback, how an answer is made runnable, the wire
//! row and the record.

use std::time::Instant;

use anyhow::Context;
use rover_model::wire::WireGraph;
use rover_model::{heartbeat, testhook, PlanEntry};
use rover_transport::msg::{Expect, Outcome, OutcomeStatus};
use tracing::{info, warn};

use super::Exec;
use crate::accounting::{allotment, budget_after, left_after};
use crate::admit::{admissible, conservative};
use crate::decide::{Decision, Query};
use crate::record::{ExtRecord, ExtStep, GraphStep, Record, Step};
use crate::state::InFlight;

/// The level under way and the rule that runs it.
pub(super) enum Level<'m> {
    /// The next level of a sequence, attempt `attempt` (0 unless the level retries).
    Sequence { level: usize, attempt: usize },
    /// Frontier state `state` of a task graph: any ready level may run next
    /// (`super::task_graph`).
    Graph {
        g: &'m WireGraph,
        state: usize,
        first_ready: usize,
    },
}

/// A decision made runnable: level `level` with module `module` (0 = skip).
pub(super) struct Runnable {
    pub level: usize,
    pub module: usize,
    /// The real module the answer proposed.
    pub proposed: usize,
    /// The level's input quality.
    pub quality_in: usize,
}

/// What an outcome did to the resources.
struct Accounted {
    used: Vec<u64>,
    /// Renewals of renewable resources; none unless the module completed.
    renewed: Vec<u64>,
    /// Resources left: use first, then renewal, capped at capacity.
    after: Vec<u64>,
    /// The grid budget after.
    budget: Vec<u64>,
}

impl<'m> Exec<'m> {
    pub(super) fn step(&mut self, entry: &PlanEntry) -> anyhow::Result<()> {
        let t0 = Instant::now();
        heartbeat::beat();
        self.decider
            .refresh_library(&self.rm.wire, self.hash, &self.grid)?;
        let activity = entry.activity;
        let at = self.level_under_way(activity)?;
        let flight = match self.state.in_flight.clone() {
            Some(f) => {
                info!(
                    "executive: re-sending command {} in flight at resume",
                    f.command_id
                );
                f
            }
            None => match self.decide_and_journal(activity, &at, t0)? {
                Some(f) => f,
                None => return Ok(()), // the level was skipped and journaled
            },
        };
        let (level, module, proposed) = self.commanded(&at, &flight)?;
        let row = match &at {
            Level::Sequence { level, attempt } => self.rm.row(activity, *level, *attempt),
            Level::Graph { g, state, .. } => g.key(*state).0,
        };
        // The wire row (a retry row or a frontier state on extension missions): the sim
        // draws from the same descriptor.
        let cmd = self.command(&flight, activity, row);
        let Some(out) = self.execute(&cmd)? else {
            return Ok(()); // stopped; the command stays in flight in the journal
        };
        testhook::point("outcome");
        let Accounted {
            used,
            renewed,
            after,
            budget,
        } = self.account(&out);
        let aborted = out.status() == Some(OutcomeStatus::Aborted);
        // An aborted module outputs quality 0 whatever the outcome says.
        let quality_out = if aborted {
            0
        } else {
            out.quality_out
                .min(self.mission.quality_levels.saturating_sub(1) as u32)
        };
        let retry = match &at {
            Level::Sequence { level, attempt } => {
                module != 0
                    && quality_out == 0
                    && self
                        .rm
                        .ext
                        .level(activity, *level)
                        .may_retry(*attempt as u32)
            }
            Level::Graph { .. } => false,
        };
        if aborted {
            info!(
                "executive: module {module} of level {level} of {} aborted (resources exhausted), used {used:?}{}",
                self.mission.activities[activity].name,
                if retry { "; retrying the level" } else { "" }
            );
        }
        if !self.rm.extended() {
            self.note_perturbation(
                activity,
                level,
                flight.module,
                flight.quality_in,
                quality_out,
                &used,
            );
        }
        let step = Step {
            episode: self.state.episode,
            position: self.state.position as u32,
            activity: activity as u32,
            level: level as u32,
            command_id: flight.command_id,
            module: module as u32,
            proposed: proposed as u32,
            source: flight.source,
            epoch: flight.epoch,
            quality_in: flight.quality_in,
            quality_out,
            status: out.status,
            used,
            resources_after: after,
            budget_after: budget,
            decision_ns: flight.decision_ns,
            step_ns: t0.elapsed().as_nanos() as u64,
        };
        self.record_level(&at, step, flight.module, renewed, retry)
    }

    /// Decide the level under way and journal the command that carries the decision
    /// (it becomes the command in flight), or journal the skip (`None`).
    fn decide_and_journal(
        &mut self,
        activity: usize,
        at: &Level<'m>,
        t0: Instant,
    ) -> anyhow::Result<Option<InFlight>> {
        testhook::point("before-decision");
        let d = self.decide_level(activity, at)?;
        let run = self.runnable(activity, at, d.module);
        if run.module == 0 {
            let mut step = self.skip_step(activity, run.level, run.quality_in, &d, t0);
            step.proposed = run.proposed as u32;
            let none = vec![0; self.mission.resources.len()];
            self.record_level(at, step, 0, none, false)?;
            return Ok(None);
        }
        let wire_module = match at {
            Level::Sequence { .. } => run.module as u32,
            Level::Graph { g, .. } => {
                g.choices
                    .encode(run.level, run.module)
                    .context("a runnable module has a wire choice")? as u32
            }
        };
        // What the module is given: on an extension mission the hardware stops it at
        // its allotment (abort); a base module always fits what is left.
        let given = if self.rm.extended() {
            allotment(&self.grid, &self.state.resources, &self.state.budget)
        } else {
            self.state.resources.clone()
        };
        let f = self.journal_command(run.level, wire_module, run.quality_in, given, &d)?;
        Ok(Some(f))
    }

    fn level_under_way(&self, activity: usize) -> anyhow::Result<Level<'m>> {
        let rm: &'m rover_model::wire::RoleMission = self.rm;
        Ok(match rm.graph(activity) {
            None => Level::Sequence {
                level: self.state.level,
                attempt: self.state.attempt,
            },
            Some(g) => {
                let state = self.state.frontier;
                Level::Graph {
                    g,
                    state,
                    first_ready: self.first_ready(g, activity, state)?,
                }
            }
        })
    }

    /// Ask for the decision of the level under way: its key on the wire, and the
    /// most conservative admissible module should no library answer.
    fn decide_level(&mut self, activity: usize, at: &Level<'m>) -> anyhow::Result<Decision> {
        let budget = self.budget_base();
        let (row, quality) = match at {
            Level::Sequence { level, attempt } => {
                (self.rm.row(activity, *level, *attempt), self.state.quality)
            }
            Level::Graph { g, state, .. } => g.key(*state),
        };
        let q = Query {
            plan_version: self.state.plan_version,
            position: self.state.position,
            activity,
            level: row,
            quality,
            resources: &budget,
        };
        let (mission, grid) = (self.mission, &self.grid);
        let (left, gb) = (self.state.resources.clone(), self.state.budget.clone());
        let ex = Expect::new(&self.rm.wire, self.hash);
        let d = self.decider.decide(&ex, &q, || match at {
            Level::Sequence { level, .. } => {
                conservative(mission, grid, activity, *level, quality, &left, &gb)
            }
            Level::Graph {
                g,
                state,
                first_ready,
            } => {
                // The cheapest module of the first ready level.
                let qin = g.states.input(*state, *first_ready);
                let j = conservative(mission, grid, activity, *first_ready, qin, &left, &gb);
                g.choices
                    .encode(*first_ready, j as usize)
                    .map_or(0, |c| c as u32)
            }
        })?;
        Ok(d)
    }

    /// What the answer `module` runs: a module that does not fit (outside an `abort`
    /// level, where any module may start) skips the level.
    fn runnable(&self, activity: usize, at: &Level<'m>, module: u32) -> Runnable {
        let run = match at {
            Level::Sequence { level, .. } => Runnable {
                level: *level,
                module: module as usize,
                proposed: module as usize,
                quality_in: self.state.quality,
            },
            Level::Graph {
                g,
                state,
                first_ready,
            } => match self.graph_choice(g, activity, *state, *first_ready, module) {
                Some(run) => run,
                None => {
                    return Runnable {
                        level: *first_ready,
                        module: 0,
                        proposed: 0,
                        quality_in: g.states.input(*state, *first_ready),
                    }
                }
            },
        };
        let j = run.module;
        let (left, gb) = (&self.state.resources, &self.state.budget);
        let abort = self.rm.ext.level(activity, run.level).abort;
        let declared = self.mission.activities[activity].levels[run.level].module_count();
        let fits = j == 0
            || (j < declared
                && (abort
                    || admissible(
                        self.mission,
                        &self.grid,
                        activity,
                        run.level,
                        j,
                        run.quality_in,
                        left,
                        gb,
                    )));
        if !fits {
            warn!(
                "executive: module {j} of level {} of {} does not fit {left:?}; skipping",
                run.level, self.mission.activities[activity].name
            );
        }
        Runnable {
            module: if fits { j } else { 0 },
            ..run
        }
    }

    /// The real level, module and proposed module of the command in flight (on a
    /// task graph the wire carries a choice).
    fn commanded(&self, at: &Level<'m>, f: &InFlight) -> anyhow::Result<(usize, usize, usize)> {
        match at {
            Level::Sequence { level, .. } => Ok((*level, f.module as usize, f.proposed as usize)),
            Level::Graph { g, state, .. } => {
                let (level, module) = g
                    .choices
                    .decode(f.module as usize)
                    .filter(|&(l, j)| j > 0 && g.states.ready(*state, l))
                    .with_context(|| {
                        format!(
                            "command {} in flight carries choice {}, not a ready level's module in frontier state {state}",
                            f.command_id, f.module
                        )
                    })?;
                let proposed = g.choices.decode(f.proposed as usize).map_or(0, |(_, j)| j);
                Ok((level, module, proposed))
            }
        }
    }

    /// The resource accounting of an outcome (`crate::accounting`).
    fn account(&self, out: &Outcome) -> Accounted {
        let rm = self.rm;
        let n = self.mission.resources.len();
        let used = out.used[..n].to_vec();
        let renewed: Vec<u64> = if out.status() == Some(OutcomeStatus::Ok) {
            out.renewed[..n]
                .iter()
                .zip(&rm.ext.renewable)
                .map(|(&x, &r)| if r { x } else { 0 })
                .collect()
        } else {
            vec![0; n]
        };
        let after = left_after(&self.state.resources, &used, &renewed, &rm.ext.capacity);
        let budget = budget_after(&self.grid, &self.state.budget, &used, &renewed, &after);
        Accounted {
            used,
            renewed,
            after,
            budget,
        }
    }

    /// Journal a finished level (or attempt): a base step on a base mission (so base
    /// journals stay as they were), else the extension record with what it renewed,
    /// and on a task graph the frontier state it led to.
    fn record_level(
        &mut self,
        at: &Level<'m>,
        step: Step,
        wire_module: u32,
        renewed: Vec<u64>,
        retry: bool,
    ) -> anyhow::Result<()> {
        if !self.rm.extended() {
            return self.record(Record::Step(step));
        }
        let rec = match at {
            Level::Sequence { attempt, .. } => ExtRecord::Step(ExtStep {
                step,
                attempt: *attempt as u32,
                renewed,
                retry,
            }),
            Level::Graph { g, state, .. } => {
                let next = self.frontier_after(g, *state, &step)?;
                ExtRecord::Graph(GraphStep {
                    ext: ExtStep {
                        step,
                        attempt: 0,
                        renewed,
                        retry: false,
                    },
                    frontier: *state as u32,
                    frontier_after: next as u32,
                    choice: wire_module,
                })
            }
        };
        self.record(Record::Ext(rec))
    }
}
