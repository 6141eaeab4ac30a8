//! Plan repair on board: when an uplinked plan change or a perturbation
//! leaves the rest of the plan infeasible, the executive drops the activities that
//! cannot run at all and reorders the others by value per resource, and journals
//! what it did and why ([`crate::record::Repair`]).
//!
//! Infeasible means either
//! - **hopeless**: some remaining activity cannot start even its cheapest module (no
//!   declared module of any level, from any input quality, fits in what is left, worst
//!   case, in base units and in the grid budget): it can only end at quality 0, so it
//!   is dropped (only when its quality-0 reward is not positive, so dropping it never
//!   loses value);
//! - **over budget**: the remaining activities' cheapest modules, worst case, do not
//!   all fit in what is left together: some activity will get nothing, so the most
//!   valuable per resource should go first. The rest is reordered (stable) by
//!   descending value per resource.
//!
//! Two rules rank and drop ([`RepairRule`]): by the activities' **value curves**
//! (the default, [`curves`]: the value of each activity as a function of the
//! resources given to it, from the compiler's exact per-PRU solve), or by the
//! descriptor **density** below, kept for comparison (`--repair-rule density`).
//!
//! Density (value per resource from the mission descriptors): a greedy chain per activity
//! (at each level the module with the best expected reward of its output quality),
//! its expected weighted reward over its expected use, each resource as a fraction of
//! its allocation. The fixed-order optimal policy cannot gain by dropping (skip is
//! free), but it can by order: an activity run first is run on what is actually
//! left, not on a worst-case reserve (`missions/repair-*.toml`, `tests/e2e_repair.rs`).

use crate::admit::worst_case;
use crate::record::Dropped;
use rover_model::{Grid, Mission, PlanEntry};

pub mod curves;

/// How a repair ranks and drops the remaining activities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum RepairRule {
    /// Value curves of the activities on what is left ([`curves`]).
    #[default]
    Curves,
    /// Descriptor expected reward per expected relative use ([`value_per_resource`]).
    Density,
}

/// What [`plan`] decided: the new rest of the plan and the report.
#[derive(Debug, Clone, PartialEq)]
pub struct Repaired {
    pub rest: Vec<PlanEntry>,
    pub dropped: Vec<Dropped>,
    pub reordered: bool,
    pub reason: String,
}

/// Least worst case of any declared module of `activity` (any level, any input
/// quality) that fits `left` and the grid `budget`; `None` when none fits.
fn cheapest_fitting(
    mission: &Mission,
    grid: &Grid,
    activity: usize,
    left: &[u64],
    budget: &[u64],
) -> Option<Vec<u64>> {
    let act = &mission.activities[activity];
    let mut best: Option<(f64, Vec<u64>)> = None;
    for (l, level) in act.levels.iter().enumerate() {
        for j in 1..level.module_count() {
            for q in 0..mission.quality_levels {
                let m = &level.modules[j - 1];
                if m.outcomes_from(q).next().is_none() {
                    continue;
                }
                let w = worst_case(mission, activity, l, j, q);
                let fits = w.iter().zip(left).all(|(a, b)| a <= b)
                    && grid
                        .cost(&w)
                        .iter()
                        .zip(budget)
                        .all(|(&c, &b)| c as u64 <= b);
                if !fits {
                    continue;
                }
                let size = relative(mission, &w);
                if best.as_ref().is_none_or(|(s, _)| size < *s) {
                    best = Some((size, w));
                }
            }
        }
    }
    best.map(|b| b.1)
}

/// Sum over resources of `amounts / allocation`.
fn relative(mission: &Mission, amounts: &[u64]) -> f64 {
    amounts
        .iter()
        .zip(&mission.resources)
        .map(|(&u, r)| u as f64 / r.initial.max(1) as f64)
        .sum()
}

/// Expected weighted reward per unit of relative expected use of `e` (greedy chain of
/// the descriptors, see the module doc).
pub fn value_per_resource(mission: &Mission, e: &PlanEntry) -> f64 {
    let act = &mission.activities[e.activity];
    let nq = mission.quality_levels;
    let mut dist = vec![0.0; nq];
    dist[0] = 1.0;
    let mut used = vec![0.0; mission.resources.len()];
    for level in &act.levels {
        let mut best: Option<(f64, Vec<f64>, Vec<f64>)> = None;
        for m in &level.modules {
            let mut next = vec![0.0; nq];
            let mut u = vec![0.0; used.len()];
            for (q, &pq) in dist.iter().enumerate() {
                for row in m.outcomes_from(q) {
                    next[row.q] += pq * row.p;
                    for (k, &x) in row.use_.iter().enumerate() {
                        u[k] += pq * row.p * x as f64;
                    }
                }
            }
            let reward: f64 = next.iter().zip(&act.reward).map(|(p, r)| p * r).sum();
            if best.as_ref().is_none_or(|(b, _, _)| reward > *b) {
                best = Some((reward, next, u));
            }
        }
        if let Some((_, next, u)) = best {
            dist = next;
            used.iter_mut().zip(u).for_each(|(a, b)| *a += b);
        }
    }
    let value: f64 = dist.iter().zip(&act.reward).map(|(p, r)| p * r).sum();
    let cost: f64 = used
        .iter()
        .zip(&mission.resources)
        .map(|(&u, r)| u / r.initial.max(1) as f64)
        .sum();
    e.weight * value / cost.max(1e-9)
}

/// The repair of `rest` (the activities not started yet) with `left` resources and
/// grid `budget`, or `None` when the rest is feasible or already in repaired form.
/// `first_position` is the plan position of `rest[0]` (for the report).
pub fn plan(
    mission: &Mission,
    grid: &Grid,
    rest: &[PlanEntry],
    first_position: usize,
    left: &[u64],
    budget: &[u64],
    rule: RepairRule,
) -> Option<Repaired> {
    // The curves are solved only when a curve rule needs them (one PRU solve per type).
    let curves = match rule {
        RepairRule::Curves => Some(curves::Curves::new(mission, left)),
        RepairRule::Density => None,
    };
    let mut keep = Vec::new();
    let mut dropped = Vec::new();
    let mut demand = vec![0u64; left.len()];
    for (i, e) in rest.iter().enumerate() {
        let Some(act) = mission.activities.get(e.activity) else {
            continue;
        };
        let cheapest = cheapest_fitting(mission, grid, e.activity, left, budget);
        let nothing_at_zero = e.weight * act.reward.first().copied().unwrap_or(0.0) <= 0.0;
        let flat = curves.as_ref().is_some_and(|c| c.flat(e));
        match cheapest {
            None if nothing_at_zero => {
                dropped.push(Dropped {
                    position: (first_position + i) as u32,
                    activity: e.activity as u32,
                    why: format!(
                        "{} cannot start even its cheapest module with {:?} left (worst case): it could only end at quality 0",
                        act.name, left
                    ),
                });
            }
            Some(w) if flat && nothing_at_zero => {
                // Counted in the demand all the same, so both rules see the same
                // trigger (the uplinked rest, not what is kept, is over budget).
                for (d, w) in demand.iter_mut().zip(w) {
                    *d = d.saturating_add(w);
                }
                dropped.push(Dropped {
                    position: (first_position + i) as u32,
                    activity: e.activity as u32,
                    why: format!(
                        "{}'s value curve is flat on {:?} left: no module it can start gains anything in expectation",
                        act.name, left
                    ),
                });
            }
            found => {
                for (d, w) in demand.iter_mut().zip(found.unwrap_or_default()) {
                    *d = d.saturating_add(w);
                }
                keep.push(e.clone());
            }
        }
    }
    let over = demand.iter().zip(left).any(|(d, l)| d > l);
    let mut reasons = Vec::new();
    if !dropped.is_empty() {
        reasons.push(format!(
            "{} activity(ies) cannot start at all",
            dropped.len()
        ));
    }
    let mut reordered = false;
    if over {
        reasons.push(format!(
            "the remaining activities' cheapest modules need {demand:?} worst case, {left:?} left"
        ));
        let density = || {
            let mut scored: Vec<(f64, PlanEntry)> = keep
                .iter()
                .map(|e| (value_per_resource(mission, e), e.clone()))
                .collect();
            // Stable: equal densities keep their uplinked order.
            scored.sort_by(|a, b| b.0.total_cmp(&a.0));
            scored.into_iter().map(|s| s.1).collect::<Vec<_>>()
        };
        let sorted = match &curves {
            Some(c) => c.best_order(mission, &keep, left, density()),
            None => density(),
        };
        reordered = sorted != keep;
        keep = sorted;
    }
    if dropped.is_empty() && !reordered {
        return None;
    }
    Some(Repaired {
        rest: keep,
        dropped,
        reordered,
        reason: reasons.join("; "),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const REPAIR: &str = include_str!("../../missions/repair-order.toml");

    #[test]
    fn drops_hopeless_and_reorders_by_density() {
        let m = rover_model::mission::parse_str(REPAIR, "repair").unwrap();
        let grid = Grid::new(&m);
        let idx = |n: &str| m.activities.iter().position(|a| a.name == n).unwrap();
        let rest: Vec<PlanEntry> = ["filler", "long-traverse", "prime-target"]
            .iter()
            .map(|n| PlanEntry {
                activity: idx(n),
                weight: 1.0,
            })
            .collect();
        let left = vec![120];
        let budget: Vec<u64> = grid.point(&left).iter().map(|&p| p as u64).collect();
        for rule in [RepairRule::Curves, RepairRule::Density] {
            let r = plan(&m, &grid, &rest, 0, &left, &budget, rule).unwrap();
            assert_eq!(r.dropped.len(), 1, "{rule:?}");
            assert_eq!(r.dropped[0].activity as usize, idx("long-traverse"));
            assert!(r.reordered);
            assert_eq!(r.rest[0].activity, idx("prime-target"));
            // Already repaired: nothing more to do.
            assert_eq!(plan(&m, &grid, &r.rest, 0, &left, &budget, rule), None);
        }
    }
}
