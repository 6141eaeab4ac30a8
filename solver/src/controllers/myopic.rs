//! Myopic: each activity optimised alone (OC = 0): terminal `weight_i * U_i(q)`.

use std::time::Instant;

use rover_model::{Grid, Mission};

use super::{table_bytes, Controller};
use crate::pru::discretise;
use crate::solve::{solve_position, PolicyTable};

pub struct Myopic {
    /// One table per distinct (activity type, weight) of the plan.
    tables: Vec<PolicyTable>,
    /// `which[i]`: the table of plan position `i`.
    which: Vec<usize>,
    seconds: f64,
}

impl Myopic {
    pub fn new(mission: &Mission, grid: &Grid) -> Myopic {
        let start = Instant::now();
        let prus = discretise(mission, grid);
        let zero = vec![0.0; grid.len()];
        let mut seen: Vec<(usize, u64)> = Vec::new();
        let mut tables = Vec::new();
        let mut which = Vec::new();
        for e in &mission.plan {
            let key = (e.activity, e.weight.to_bits());
            let idx = match seen.iter().position(|k| *k == key) {
                Some(idx) => idx,
                None => {
                    let pru = &prus[e.activity];
                    tables.push(solve_position(pru, grid, e.weight, &zero).policy);
                    seen.push(key);
                    tables.len() - 1
                }
            };
            which.push(idx);
        }
        Myopic {
            tables,
            which,
            seconds: start.elapsed().as_secs_f64(),
        }
    }
}

impl Controller for Myopic {
    fn policy_key(&self, _i: usize, _r_start: usize) -> usize {
        0
    }
    fn policy(&self, i: usize, _key: usize) -> &PolicyTable {
        &self.tables[self.which[i]]
    }
    fn library_bytes(&self) -> Option<usize> {
        Some(table_bytes(&self.tables))
    }
    fn compile_seconds(&self) -> Option<f64> {
        Some(self.seconds)
    }
}
