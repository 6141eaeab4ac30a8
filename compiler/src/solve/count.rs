//! How much work a solve does: outcome backups (one multiply-add of a probability and
//! a next-level value per outcome and state), counted from the PRU and the grid
//! exactly as the kernels visit them.

use rover_model::{Grid, Mission};

use crate::pru::Pru;

/// Backups of one PRU solve: over reachable `(l, q)` and modules `j > 0`, outcomes x
/// admissible states (the skip module is a copy, not counted).
pub fn pru_backups(pru: &Pru, grid: &Grid) -> u64 {
    let mut total = 0u64;
    for (l, level) in pru.levels.iter().enumerate() {
        for q in (0..pru.qualities).filter(|&q| pru.reachable[l][q]) {
            for m in level.modules.iter().skip(1) {
                let b = &m.branches[q];
                let admissible: u64 = grid
                    .dims
                    .iter()
                    .zip(&b.worst)
                    .map(|(&d, &w)| d.saturating_sub(w) as u64)
                    .product();
                total += b.outcomes.len() as u64 * admissible;
            }
        }
    }
    total
}

/// Backups of a whole plan solve.
pub fn plan_backups(mission: &Mission, prus: &[Pru], grid: &Grid) -> u64 {
    mission
        .plan
        .iter()
        .map(|e| pru_backups(&prus[e.activity], grid))
        .sum()
}
