//! Plan repairs in the summary of `rover up`: each repair the executive journaled,
//! with the exact value of the rest of the plan repaired and as uplinked.

use rover_executive::record::{plan_entries, Repair};
use rover_model::{Grid, Mission, PlanEntry};
use serde::Serialize;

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
    let sol = rover_solver::solve::solve_plan(&sub, &grid);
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
    let before = plan_entries(&r.before);
    let after = plan_entries(r.plan.get(r.at_position as usize..).unwrap_or_default());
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
