//! Where the pieces are measured: the start states the rover actually meets, i.e.
//! the most likely resources left at the start of each plan position under the
//! optimal policy (forward occupancy from the initial resources). The exact solution
//! only chooses the inputs here; it never enters what is measured.

use rover_model::{Grid, Mission};
use rover_solver::pru::Pru;
use rover_solver::region::occupancy::forward;
use rover_solver::solve::PlanSolution;

/// One activity start: plan position and flat resources left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Query {
    pub position: usize,
    pub r_flat: usize,
}

/// The `per_position` most likely start states of every plan position, position by
/// position (so consecutive queries move along the plan as the rover does).
pub fn likely_starts(
    mission: &Mission,
    grid: &Grid,
    prus: &[Pru],
    plan: &PlanSolution,
    per_position: usize,
) -> Vec<Query> {
    let mut occ: Vec<f64> = vec![0.0; grid.len()];
    occ[grid.flat(&grid.point(&mission.initial()))] = 1.0;
    let mut out = Vec::new();
    for (i, e) in mission.plan.iter().enumerate() {
        let mut idx: Vec<usize> = (0..occ.len()).filter(|&r| occ[r] > 1e-12).collect();
        // Most likely first; the flat index breaks ties so the set is reproducible.
        idx.sort_by(|&a, &b| occ[b].total_cmp(&occ[a]).then(a.cmp(&b)));
        idx.truncate(per_position);
        out.extend(idx.into_iter().map(|r_flat| Query {
            position: i,
            r_flat,
        }));
        occ = forward(&prus[e.activity], grid, &plan.policies[i], &occ);
    }
    out
}
