//! One level attempt of an extension mission (semantics in `crate::ext`).
//! A child of `run` so it shares the executive's loop state; the base `step` hands
//! over here when the mission uses extension keys.

use std::time::Instant;

use rover_model::{heartbeat, PlanEntry};
use rover_transport::msg::{Expect, OutcomeStatus};
use tracing::{info, warn};

use super::Exec;
use crate::admit::{admissible, conservative};
use crate::decide::Query;
use crate::ext::{allotment, budget_after, left_after, ExtRecord, ExtStep};
use crate::record::{Record, Step};
use rover_transport::msg::Outcome;

/// What an outcome did to the resources of an extension mission.
pub(super) struct Accounted {
    pub used: Vec<u64>,
    /// Renewals of renewable resources; none unless the module completed.
    pub renewed: Vec<u64>,
    /// Resources left: use first, then renewal, capped at capacity.
    pub after: Vec<u64>,
    /// The grid budget after, as `budget_after` tracks it.
    pub budget: Vec<u64>,
}

impl Exec<'_> {
    /// The resource accounting shared by sequence levels and task-graph levels.
    pub(super) fn account(&self, out: &Outcome) -> Accounted {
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

    pub(super) fn ext_step(&mut self, entry: &PlanEntry) -> anyhow::Result<()> {
        if let Some(g) = self.rm.graph(entry.activity) {
            return self.graph_step(entry, g);
        }
        let t0 = Instant::now();
        heartbeat::beat();
        let rm = self.rm;
        self.decider
            .refresh_library(&rm.wire, self.hash, &self.grid)?;
        let (activity, level, quality) = (entry.activity, self.state.level, self.state.quality);
        let attempt = self.state.attempt;
        let le = rm.ext.level(activity, level);
        let row = rm.row(activity, level, attempt);
        let n = self.mission.resources.len();
        let flight = match self.state.in_flight.clone() {
            Some(f) => {
                info!(
                    "executive: re-sending command {} in flight at resume",
                    f.command_id
                );
                f
            }
            None => {
                let budget = self.budget_base();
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
                let ex = Expect::new(&rm.wire, self.hash);
                let d = self.decider.decide(&ex, &q, || {
                    conservative(mission, grid, activity, level, quality, &left, &gb)
                })?;
                let j = d.module as usize;
                // An abort level admits any declared module (its worst case need not fit).
                let ok = j == 0
                    || (j < mission.activities[activity].levels[level].module_count()
                        && (le.abort
                            || admissible(mission, grid, activity, level, j, quality, &left, &gb)));
                let module = if ok {
                    d.module
                } else {
                    warn!(
                        "executive: module {} of level {level} of {} does not fit {:?}; skipping",
                        d.module, mission.activities[activity].name, left
                    );
                    0
                };
                if module == 0 {
                    let step = self.skip_step(activity, level, quality, &d, t0);
                    return self.record(Record::Ext(ExtRecord::Step(ExtStep {
                        step,
                        attempt: attempt as u32,
                        renewed: vec![0; n],
                        retry: false,
                    })));
                }
                // What the module is given: the hardware stops it there (abort).
                let given = allotment(&self.grid, &self.state.resources, &self.state.budget);
                self.journal_command(level, module, quality, given, &d)?
            }
        };
        // The wire row of (level, attempt): the sim draws from the same descriptor.
        let cmd = self.command(&flight, activity, row);
        let Some(out) = self.execute(&cmd)? else {
            return Ok(()); // stopped; the command stays in flight in the journal
        };
        let Accounted {
            used,
            renewed,
            after,
            budget,
        } = self.account(&out);
        let retry = flight.module != 0 && out.quality_out == 0 && le.may_retry(attempt as u32);
        if out.status() == Some(OutcomeStatus::Aborted) {
            info!(
                "executive: module {} of {} aborted (resources exhausted), used {used:?}{}",
                flight.module,
                self.mission.activities[activity].name,
                if retry { "; retrying the level" } else { "" }
            );
        }
        let step = Step {
            episode: self.state.episode,
            position: self.state.position as u32,
            activity: activity as u32,
            level: level as u32,
            command_id: flight.command_id,
            module: flight.module,
            proposed: flight.proposed,
            source: flight.source,
            epoch: flight.epoch,
            quality_in: flight.quality_in,
            quality_out: out.quality_out,
            status: out.status,
            used,
            resources_after: after,
            budget_after: budget,
            decision_ns: flight.decision_ns,
            step_ns: t0.elapsed().as_nanos() as u64,
        };
        self.record(Record::Ext(ExtRecord::Step(ExtStep {
            step,
            attempt: attempt as u32,
            renewed,
            retry,
        })))
    }
}
