//! The rule of a task-graph level (extension `after` / `after_any`) in the executive's
//! step (`super::step`).
//!
//! The decision state is the activity's **frontier state** (`State::frontier`: which
//! levels are finished and the output qualities still needed; its decision key is
//! `WireGraph::key`, a wire row and a quality of `rover_model::wire`) and the
//! resources. The controller answers it with a wire
//! **choice** (`rover_model::mission::task_graph::Choices`): a ready level and its module.
//! The executive then runs that level like any other (skip: nothing commanded; else
//! the module is commanded from the level's input quality, the minimum (`after`) or
//! maximum (`after_any`) of the outputs it names), and moves to the frontier state the
//! output quality leads to. Every step finishes one level, so an activity of `L` levels
//! takes `L` steps (`State::level` counts them as usual) and ends on its last level,
//! the graph's only sink, whose output is the activity's quality.
//!
//! The executive follows the solver's rules (`rover_solver::extended::task_graph::solve_graph`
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

use anyhow::Context;
use rover_model::wire::WireGraph;
use tracing::warn;

use super::step::Runnable;
use super::Exec;
use crate::record::Step;

impl Exec<'_> {
    /// The first ready level of frontier state `s`: where a skip goes.
    pub(super) fn first_ready(
        &self,
        g: &WireGraph,
        activity: usize,
        s: usize,
    ) -> anyhow::Result<usize> {
        (0..g.states.levels())
            .find(|&l| s < g.states.len() && g.states.ready(s, l))
            .with_context(|| {
                format!(
                    "frontier state {s} of task graph `{}` has no ready level",
                    self.mission.activities[activity].name
                )
            })
    }

    /// The ready level and module the answer `choice` names in frontier state `s`
    /// (`None`, logged, when it names no ready level: the first ready one is skipped).
    /// Whether the module fits is checked by the step, as for any level.
    pub(super) fn graph_choice(
        &self,
        g: &WireGraph,
        activity: usize,
        s: usize,
        first_ready: usize,
        choice: u32,
    ) -> Option<Runnable> {
        let Some((level, j)) = g
            .choices
            .decode(choice as usize)
            .filter(|&(l, _)| g.states.ready(s, l))
        else {
            warn!(
                "executive: choice {choice} names no ready level of {} in frontier state {s}; skipping level {first_ready}",
                self.mission.activities[activity].name
            );
            return None;
        };
        Some(Runnable {
            level,
            module: j,
            proposed: j,
            quality_in: g.states.input(s, level),
        })
    }

    /// The frontier state the finished level `step` of state `s` leads to.
    pub(super) fn frontier_after(
        &self,
        g: &WireGraph,
        s: usize,
        step: &Step,
    ) -> anyhow::Result<usize> {
        let nq = self.mission.quality_levels;
        g.states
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
            })
    }
}
