//! Greedy: in every state, the admissible module with the highest expected output
//! quality index (ties: lowest module index, so skip wins against a module whose
//! expected quality is 0). It ignores rewards and the rest of the plan.

use std::time::Instant;

use rover_model::{Grid, Mission};

use super::{table_bytes, Controller};
use crate::pru::{discretise, Pru};
use crate::solve::PolicyTable;

pub struct Greedy {
    /// One table per activity type.
    tables: Vec<PolicyTable>,
    types: Vec<usize>,
    seconds: f64,
}

impl Greedy {
    pub fn new(mission: &Mission, grid: &Grid) -> Greedy {
        let start = Instant::now();
        let tables = discretise(mission, grid)
            .iter()
            .map(|pru| greedy_table(pru, grid))
            .collect();
        Greedy {
            tables,
            types: mission.plan.iter().map(|e| e.activity).collect(),
            seconds: start.elapsed().as_secs_f64(),
        }
    }
}

fn greedy_table(pru: &Pru, grid: &Grid) -> PolicyTable {
    let states = grid.len();
    let mut t = PolicyTable::new(pru.level_count(), pru.qualities, states);
    for (l, level) in pru.levels.iter().enumerate() {
        for q in 0..pru.qualities {
            if !pru.reachable[l][q] {
                continue;
            }
            // Modules in decreasing expected quality, lowest index first among equals.
            let mut order: Vec<(usize, f64)> = level
                .modules
                .iter()
                .enumerate()
                .map(|(j, m)| (j, m.branches[q].expected_quality()))
                .collect();
            order.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let row = t.row_mut(l, q);
            for (r, d) in row.iter_mut().enumerate() {
                let point = grid.unflat(r);
                let best = order
                    .iter()
                    .find(|(j, _)| level.modules[*j].branches[q].admits(&point))
                    .map(|(j, _)| *j)
                    .unwrap_or(0);
                *d = best as u8;
            }
        }
    }
    t
}

impl Controller for Greedy {
    fn policy_key(&self, _i: usize, _r_start: usize) -> usize {
        0
    }
    fn policy(&self, i: usize, _key: usize) -> &PolicyTable {
        &self.tables[self.types[i]]
    }
    fn library_bytes(&self) -> Option<usize> {
        Some(table_bytes(&self.tables))
    }
    fn compile_seconds(&self) -> Option<f64> {
        Some(self.seconds)
    }
}
