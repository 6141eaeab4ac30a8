//! One level of a task-graph activity (extension `after` / `after_any`).
//!
//! The decision state is the activity's **frontier state** (`State::frontier`: which
//! levels are finished and the output qualities still needed; its decision key is
//! `WireGraph::key`, a wire row and a quality of `rover_model::ext_wire`) and the
//! resources. The controller answers it with a wire
//! **choice** (`rover_model::ext::frontier::Choices`): a ready level and its module.
//! The executive then runs that level like any other (skip: nothing commanded; else
//! the module is commanded from the level's input quality, the minimum (`after`) or
//! maximum (`after_any`) of the outputs it names), and moves to the frontier state the
//! output quality leads to. Every step finishes one level, so an activity of `L` levels
//! takes `L` steps (`State::level` counts them as usual) and ends on its last level,
//! the graph's only sink, whose output is the activity's quality.
//!
//! The executive follows the solver's rules (`rover_solver::ext::graph::solve_graph`
//! with a given controller) where the answer cannot run as it is: a choice naming a
//! level that is not ready (or no choice) skips the first ready level; a module that
//! does not fit (outside an `abort` level) skips its level. That is what makes the
//! Monte-Carlo mean of `rover up` agree with the exact value of the graph policy.
//!
//! Resume: the choice goes on the wire as the command's module and is journaled in
//! `Record::Commanded` (its `module` and `proposed` are wire choices in a graph
//! activity), so a command in flight at a kill is re-sent byte for byte from the same
//! frontier state (which only a journaled `ExtRecord::Graph` moves); the sim answers a
//! repeated id with its recorded outcome, so nothing runs twice.

use std::time::Instant;

use anyhow::Context;
use rover_model::ext_wire::WireGraph;
use rover_model::msg::{Expect, OutcomeStatus};
use rover_model::{heartbeat, testhook, PlanEntry};
use tracing::{info, warn};

use super::ext::Accounted;
use super::Exec;
use crate::admit::{admissible, conservative};
use crate::decide::Query;
use crate::ext::{allotment, ExtRecord, ExtStep, GraphStep};
use crate::record::{Record, Step};

/// A decision made runnable: level `level` with module `module` (0 = skip).
struct Runnable {
    level: usize,
    module: usize,
    /// The real module the answer proposed (0 when it named no ready level).
    proposed: usize,
}

impl Exec<'_> {
    pub(super) fn graph_step(&mut self, entry: &PlanEntry, g: &WireGraph) -> anyhow::Result<()> {
        let t0 = Instant::now();
        heartbeat::beat();
        let rm = self.rm;
        self.decider
            .refresh_library(&rm.wire, self.hash, &self.grid)?;
        let activity = entry.activity;
        let s = self.state.frontier;
        let first_ready = (0..g.states.levels())
            .find(|&l| s < g.states.len() && g.states.ready(s, l))
            .with_context(|| {
                format!(
                    "frontier state {s} of task graph `{}` has no ready level",
                    self.mission.activities[activity].name
                )
            })?;
        let nq = self.mission.quality_levels;
        let n = self.mission.resources.len();
        let flight = match self.state.in_flight.clone() {
            Some(f) => {
                info!(
                    "executive: re-sending command {} in flight at resume (frontier state {s})",
                    f.command_id
                );
                f
            }
            None => {
                let budget = self.budget_base();
                // The frontier state's decision key: (wire row, quality).
                let (row, key_q) = g.key(s);
                let q = Query {
                    plan_version: self.state.plan_version,
                    position: self.state.position,
                    activity,
                    level: row,
                    quality: key_q,
                    resources: &budget,
                };
                let (mission, grid) = (self.mission, &self.grid);
                let (left, gb) = (self.state.resources.clone(), self.state.budget.clone());
                let ex = Expect::new(&rm.wire, self.hash);
                testhook::point("before-decision");
                let d = self.decider.decide(&ex, &q, || {
                    // No library at all: the cheapest module of the first ready level.
                    let qin = g.states.input(s, first_ready);
                    let j = conservative(mission, grid, activity, first_ready, qin, &left, &gb);
                    g.choices
                        .encode(first_ready, j as usize)
                        .map_or(0, |c| c as u32)
                })?;
                let run = self.runnable(g, activity, s, first_ready, d.module);
                let qin = g.states.input(s, run.level);
                if run.module == 0 {
                    let mut step = self.skip_step(activity, run.level, qin, &d, t0);
                    step.proposed = run.proposed as u32;
                    return self.graph_record(g, s, step, 0, vec![0; n]);
                }
                let choice =
                    g.choices
                        .encode(run.level, run.module)
                        .context("a runnable module has a wire choice")? as u32;
                // What the module is given: the hardware stops it there (abort).
                let given = allotment(&self.grid, &self.state.resources, &self.state.budget);
                self.journal_command(run.level, choice, qin, given, &d)?
            }
        };
        let (level, module) = g
            .choices
            .decode(flight.module as usize)
            .filter(|&(l, j)| j > 0 && g.states.ready(s, l))
            .with_context(|| {
                format!(
                    "command {} in flight carries choice {}, not a ready level's module in frontier state {s}",
                    flight.command_id, flight.module
                )
            })?;
        // A wire row and the choice: the sim draws from the real module's descriptor
        // (every row of the graph lists every choice) at the real input quality.
        let cmd = self.command(&flight, activity, g.key(s).0);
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
        // An aborted module outputs quality 0 whatever the outcome says.
        let quality_out = if out.status() == Some(OutcomeStatus::Aborted) {
            info!(
                "executive: module {module} of level {level} of {} aborted (resources exhausted), used {used:?}",
                self.mission.activities[activity].name
            );
            0
        } else {
            out.quality_out.min(nq.saturating_sub(1) as u32)
        };
        let step = Step {
            episode: self.state.episode,
            position: self.state.position as u32,
            activity: activity as u32,
            level: level as u32,
            command_id: flight.command_id,
            module: module as u32,
            proposed: g
                .choices
                .decode(flight.proposed as usize)
                .map_or(0, |(_, j)| j as u32),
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
        self.graph_record(g, s, step, flight.module, renewed)
    }

    /// What the answer `choice` runs in frontier state `s` (see the module doc).
    fn runnable(
        &self,
        g: &WireGraph,
        activity: usize,
        s: usize,
        first_ready: usize,
        choice: u32,
    ) -> Runnable {
        let Some((level, j)) = g
            .choices
            .decode(choice as usize)
            .filter(|&(l, _)| g.states.ready(s, l))
        else {
            warn!(
                "executive: choice {choice} names no ready level of {} in frontier state {s}; skipping level {first_ready}",
                self.mission.activities[activity].name
            );
            return Runnable {
                level: first_ready,
                module: 0,
                proposed: 0,
            };
        };
        let q = g.states.input(s, level);
        let (left, gb) = (&self.state.resources, &self.state.budget);
        let abort = self.rm.ext.level(activity, level).abort;
        let fits = j == 0
            || abort
            || admissible(self.mission, &self.grid, activity, level, j, q, left, gb);
        if !fits {
            warn!(
                "executive: module {j} of level {level} of {} does not fit {left:?}; skipping",
                self.mission.activities[activity].name
            );
        }
        Runnable {
            level,
            module: if fits { j } else { 0 },
            proposed: j,
        }
    }

    /// Journal the finished level `step` of frontier state `s`, and with it the
    /// frontier state its output quality leads to.
    fn graph_record(
        &mut self,
        g: &WireGraph,
        s: usize,
        step: Step,
        choice: u32,
        renewed: Vec<u64>,
    ) -> anyhow::Result<()> {
        let nq = self.mission.quality_levels;
        let next = g
            .states
            .succ
            .get(s)
            .and_then(|row| row.get(step.level as usize * nq + step.quality_out as usize))
            .copied()
            .filter(|&t| t != usize::MAX)
            .with_context(|| {
                format!(
                    "no frontier state after level {} (quality {}) in state {s}",
                    step.level, step.quality_out
                )
            })?;
        self.record(Record::Ext(ExtRecord::Graph(GraphStep {
            ext: ExtStep {
                step,
                attempt: 0,
                renewed,
                retry: false,
            },
            frontier: s as u32,
            frontier_after: next as u32,
            choice,
        })))
    }
}
