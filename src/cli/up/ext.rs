//! `rover up` on extension missions and with plan repair (issue 8): the policy
//! check, the exact extended value, and the summary's extra keys (`extensions`,
//! `repairs`), read from the executive's `Record::Ext` journal records.

use rover_compiler::process::Policy;
use rover_executive::ext::{ExtRecord, ExtStep};
use rover_executive::repair::Repair;
use rover_model::ext_wire::RoleMission;
use rover_model::msg::OutcomeStatus;
use rover_model::{Grid, Mission, PlanEntry};
use serde::Serialize;

use crate::cli::user_error;

/// `--policy regions:N` is refused on an extension file (region libraries are built
/// for the base model only).
pub fn check_policy(rm: &RoleMission, policy: Policy) -> anyhow::Result<()> {
    match policy {
        Policy::Regions { .. } if rm.extended() => {
            Err(user_error(rover_compiler::process::ext::REGIONS_REFUSED))
        }
        _ => Ok(()),
    }
}

/// `V*(r0)` of the extended model (`rover_compiler::ext::solve`).
pub fn expected_value(rm: &RoleMission) -> Option<f64> {
    rover_compiler::ext::solve(&rm.mission, &rm.ext)
        .ok()
        .map(|s| s.value)
}

/// What the extensions did over all runs.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ExtSummary {
    /// Extension keys the mission uses.
    pub keys: Vec<&'static str>,
    /// Level attempts journaled (every decision of an extension mission).
    pub attempts: u64,
    /// Attempts after the first at a level (`retries`).
    pub retries: u64,
    /// Modules cut short by an exhausted resource (`abort`).
    pub aborted: u64,
    /// Outcomes that renewed something, and the total renewed per resource (base
    /// units, before the capacity clamp).
    pub renewals: u64,
    pub renewed: Vec<u64>,
}

/// One plan repair, with the exact values of the rest of the plan from the resources
/// at the repair, repaired and as uplinked (the optimal policy of each plan).
#[derive(Debug, Clone, Serialize)]
pub struct RepairLine {
    pub episode: u64,
    pub at_position: u32,
    pub plan_version: u64,
    pub reason: String,
    pub reordered: bool,
    pub dropped: Vec<DroppedLine>,
    pub before: Vec<String>,
    pub after: Vec<String>,
    pub resources: Vec<u64>,
    pub value_unrepaired: f64,
    pub value_repaired: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct DroppedLine {
    pub position: u32,
    pub activity: String,
    pub why: String,
}

impl ExtSummary {
    pub fn new(rm: &RoleMission) -> Option<ExtSummary> {
        rm.extended().then(|| ExtSummary {
            keys: rm.ext.keys_used(),
            renewed: vec![0; rm.mission.resources.len()],
            ..ExtSummary::default()
        })
    }

    pub fn absorb(&mut self, e: &ExtStep) {
        self.attempts += 1;
        if e.attempt > 0 {
            self.retries += 1;
        }
        if e.step.status == OutcomeStatus::Aborted as u32 {
            self.aborted += 1;
        }
        if e.renewed.iter().any(|&x| x > 0) {
            self.renewals += 1;
        }
        for (t, &x) in self.renewed.iter_mut().zip(&e.renewed) {
            *t = t.saturating_add(x);
        }
    }
}

/// The step of an extension record, if it is one (the summary counts it as a step).
pub fn step_of(e: &ExtRecord) -> Option<&ExtStep> {
    match e {
        ExtRecord::Step(s) => Some(s),
        ExtRecord::Repair(_) => None,
    }
}

fn entries(plan: &[(u32, f64)]) -> Vec<PlanEntry> {
    plan.iter()
        .map(|&(a, w)| PlanEntry {
            activity: a as usize,
            weight: w,
        })
        .collect()
}

/// `V*` of `rest` from `left` (exact, base solver on the allocation `left`).
fn rest_value(m: &Mission, rest: &[PlanEntry], left: &[u64]) -> f64 {
    if rest.is_empty() {
        return 0.0;
    }
    let mut sub = m.clone();
    sub.plan = rest.to_vec();
    for (r, &l) in sub.resources.iter_mut().zip(left) {
        r.initial = l;
    }
    let grid = Grid::new(&sub);
    let r0 = grid.flat(&grid.point(&sub.initial()));
    let sol = rover_compiler::solve::solve_plan(&sub, &grid);
    sol.v_star
        .first()
        .and_then(|v| v.get(r0))
        .copied()
        .unwrap_or(0.0)
}

pub fn repair_line(m: &Mission, r: &Repair) -> RepairLine {
    let name = |a: u32| {
        m.activities
            .get(a as usize)
            .map_or_else(|| format!("#{a}"), |x| x.name.clone())
    };
    let before = entries(&r.before);
    let after = entries(r.plan.get(r.at_position as usize..).unwrap_or_default());
    RepairLine {
        episode: r.episode,
        at_position: r.at_position,
        plan_version: r.plan_version,
        reason: r.reason.clone(),
        reordered: r.reordered,
        dropped: r
            .dropped
            .iter()
            .map(|d| DroppedLine {
                position: d.position,
                activity: name(d.activity),
                why: d.why.clone(),
            })
            .collect(),
        before: before.iter().map(|e| name(e.activity as u32)).collect(),
        after: after.iter().map(|e| name(e.activity as u32)).collect(),
        resources: r.resources.clone(),
        value_unrepaired: rest_value(m, &before, &r.resources),
        value_repaired: rest_value(m, &after, &r.resources),
    }
}

/// The human lines of the extra keys.
pub fn print(ext: Option<&ExtSummary>, repairs: &[RepairLine]) {
    if let Some(e) = ext {
        println!(
            "  extensions       {} — {} attempts, {} retries, {} aborted, {} renewals (renewed {:?})",
            e.keys.join(", "),
            e.attempts,
            e.retries,
            e.aborted,
            e.renewals,
            e.renewed
        );
    }
    for r in repairs {
        println!(
            "  plan repair      episode {} position {}: {}{}",
            r.episode,
            r.at_position,
            r.reason,
            if r.reordered {
                "; reordered by value per resource"
            } else {
                ""
            }
        );
        for d in &r.dropped {
            println!(
                "                   dropped {} (position {}): {}",
                d.activity, d.position, d.why
            );
        }
        println!(
            "                   [{}] -> [{}]; exact value of the rest {:.4} unrepaired, {:.4} repaired",
            r.before.join(", "),
            r.after.join(", "),
            r.value_unrepaired,
            r.value_repaired
        );
    }
}
