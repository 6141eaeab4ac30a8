//! How much work a solve does: outcome backups (one probability times a next-level
//! value per outcome and state: the work of the model, what an explicit MDP solver
//! does per transition), and the multiply-adds the kernels execute, which are fewer
//! because the last level of a PRU sums over distinct costs (`solve::single`) and
//! the other levels mix the rows of a factored branch once (`solve::factor`).

use rover_model::{Grid, Mission};

use super::factor::admissible;
use crate::pru::{Branch, Pru};

/// Backups of one PRU solve: over reachable `(l, q)` and modules `j > 0`, outcomes x
/// admissible states (the skip module is a copy, not counted).
pub fn pru_backups(pru: &Pru, grid: &Grid) -> u64 {
    count(pru, |_, b| b.outcomes.len() as u64 * admissible(b, grid))
}

/// Multiply-adds the kernels execute for one PRU solve of a plan position: as
/// [`pru_backups`], except that the last level sums over the distinct costs of a
/// branch instead of its outcomes (the separable terminal of `solve::single`) and the
/// other levels sum a factored branch as mixed rows ([`super::factor`]).
pub fn pru_fmas(pru: &Pru, grid: &Grid) -> u64 {
    let last = pru.levels.len().saturating_sub(1);
    count(pru, |l, b| {
        let adm = admissible(b, grid);
        if l == last {
            let mut costs: Vec<&[usize]> = b.outcomes.iter().map(|o| &o.cost[..]).collect();
            costs.sort_unstable();
            costs.dedup();
            costs.len() as u64 * adm
        } else if let Some(f) = &b.factors {
            f.fmas(grid.len() as u64, adm)
        } else {
            b.outcomes.len() as u64 * adm
        }
    })
}

/// The sum of `work(l, branch)` over reachable `(l, q)` and modules `j > 0`.
fn count(pru: &Pru, work: impl Fn(usize, &Branch) -> u64) -> u64 {
    let mut total = 0u64;
    for (l, level) in pru.levels.iter().enumerate() {
        for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
            for m in level.modules.iter().skip(1) {
                total += work(l, &m.branches[q]);
            }
        }
    }
    total
}

/// Multiply-adds of a whole plan solve ([`pru_fmas`]).
pub fn plan_fmas(mission: &Mission, prus: &[Pru], grid: &Grid) -> u64 {
    mission
        .plan
        .iter()
        .map(|e| pru_fmas(&prus[e.activity], grid))
        .sum()
}

/// Backups of a whole plan solve.
pub fn plan_backups(mission: &Mission, prus: &[Pru], grid: &Grid) -> u64 {
    mission
        .plan
        .iter()
        .map(|e| pru_backups(&prus[e.activity], grid))
        .sum()
}
