//! Admission (docs/mission-format.md): a module is admissible only if every applicable
//! outcome row fits, worst case, in what is left, both in base units and in the
//! conservative grid budget.

use rover_model::{Grid, Mission};

/// Worst-case use of each resource by module `module` (>= 1) from quality `q`.
pub fn worst_case(
    mission: &Mission,
    activity: usize,
    level: usize,
    module: usize,
    q: usize,
) -> Vec<u64> {
    let n = mission.resources.len();
    let mut worst = vec![0u64; n];
    if module == 0 {
        return worst;
    }
    let m = &mission.activities[activity].levels[level].modules[module - 1];
    for row in m.outcomes_from(q) {
        for (w, &u) in worst.iter_mut().zip(&row.use_) {
            *w = (*w).max(u);
        }
    }
    worst
}

#[allow(clippy::too_many_arguments)]
pub fn admissible(
    mission: &Mission,
    grid: &Grid,
    activity: usize,
    level: usize,
    module: usize,
    q: usize,
    left: &[u64],
    budget: &[u64],
) -> bool {
    if module == 0 {
        return true;
    }
    let worst = worst_case(mission, activity, level, module, q);
    let cost = grid.cost(&worst);
    worst.iter().zip(left).all(|(w, l)| w <= l)
        && cost.iter().zip(budget).all(|(&c, &b)| c as u64 <= b)
}

/// The most conservative admissible module: the least worst-case use relative to
/// the allocation; skip when none fits.
pub fn conservative(
    mission: &Mission,
    grid: &Grid,
    activity: usize,
    level: usize,
    q: usize,
    left: &[u64],
    budget: &[u64],
) -> u32 {
    let lv = &mission.activities[activity].levels[level];
    let mut best: Option<(f64, u32)> = None;
    for j in 1..lv.module_count() {
        if !admissible(mission, grid, activity, level, j, q, left, budget) {
            continue;
        }
        let w = worst_case(mission, activity, level, j, q);
        let cost: f64 = w
            .iter()
            .zip(&mission.resources)
            .map(|(&u, r)| u as f64 / r.initial.max(1) as f64)
            .sum();
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, j as u32));
        }
    }
    best.map(|b| b.1).unwrap_or(0)
}
