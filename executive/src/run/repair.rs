//! The plan-repair hook of the executive loop (logic in `crate::repair`): checked at
//! an activity boundary after an uplinked plan change or a perturbed outcome; a
//! repair is journaled as one record (`ExtRecord::Repair`, which also applies the new
//! plan), so a resumed executive neither loses nor repeats it.

use tracing::{info, warn};

use super::Exec;
use crate::record::Record;
use crate::record::{ExtRecord, Repair};
use crate::repair::{plan, RepairRule};

impl Exec<'_> {
    /// Repair the rest of the plan if a check is due and it is infeasible (base
    /// missions only: with renewals the worst-case demand says nothing about what
    /// fits). True when repaired; the caller publishes and waits for the library.
    pub(super) fn repair_if_needed(&mut self) -> anyhow::Result<bool> {
        if !std::mem::take(&mut self.repair_check) {
            return Ok(false);
        }
        if self.rm.extended() {
            // Not sound there yet: renewals make the worst-case demand say nothing
            // about what fits, abort lets a module start without its worst case, and
            // the value curves and exact valuation here are the base solver's.
            warn!(
                "executive plan repair refused: an extension mission (renewals, abort, retries or task graphs) is not repaired on board; the plan runs as uplinked"
            );
            return Ok(false);
        }
        let pos = self.state.position;
        let rest = &self.state.plan[pos.min(self.state.plan.len())..];
        let Some(r) = plan(
            self.mission,
            &self.grid,
            rest,
            pos,
            &self.state.resources,
            &self.state.budget,
            self.args.repair_rule,
        ) else {
            return Ok(false);
        };
        let mut whole: Vec<(u32, f64)> = self.state.plan[..pos]
            .iter()
            .map(|e| (e.activity as u32, e.weight))
            .collect();
        whole.extend(r.rest.iter().map(|e| (e.activity as u32, e.weight)));
        let version = self.state.plan_version + 1;
        for d in &r.dropped {
            warn!(
                "executive plan repair: dropped position {}: {}",
                d.position, d.why
            );
        }
        info!(
            "executive plan repair at position {pos} (plan version {version}): {}{}; {} activities remain",
            r.reason,
            if r.reordered {
                match self.args.repair_rule {
                    RepairRule::Curves => "; reordered by marginal value per resource on the value curves",
                    RepairRule::Density => "; reordered by descriptor value per resource",
                }
            } else {
                ""
            },
            r.rest.len()
        );
        let rec = Repair {
            episode: self.state.episode,
            plan_version: version,
            at_position: pos as u32,
            plan: whole,
            before: rest.iter().map(|e| (e.activity as u32, e.weight)).collect(),
            dropped: r.dropped,
            reordered: r.reordered,
            reason: r.reason,
            resources: self.state.resources.clone(),
        };
        self.record(Record::Ext(ExtRecord::Repair(rec)))?;
        Ok(true)
    }

    /// A base outcome the descriptors do not explain (a perturbation or an injected
    /// failure) asks for a repair check at the next boundary.
    pub(super) fn note_perturbation(
        &mut self,
        activity: usize,
        level: usize,
        module: u32,
        q_in: u32,
        q_out: u32,
        used: &[u64],
    ) {
        if module == 0 {
            return;
        }
        let Some(m) = self
            .mission
            .activities
            .get(activity)
            .and_then(|a| a.levels.get(level))
            .and_then(|l| l.modules.get(module as usize - 1))
        else {
            return;
        };
        let explained = m
            .outcomes_from(q_in as usize)
            .any(|row| row.q == q_out as usize && row.use_ == used);
        if !explained {
            self.repair_check = true;
        }
    }
}
