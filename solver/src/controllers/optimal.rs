//! The optimal controller: the plan solution's own tables (Theorem 2).

use super::{table_bytes, Controller};
use crate::solve::{PlanSolution, PolicyTable};

pub struct Optimal {
    policies: Vec<PolicyTable>,
    seconds: f64,
}

impl Optimal {
    pub fn new(plan: &PlanSolution) -> Optimal {
        Optimal {
            policies: plan.policies.clone(),
            seconds: plan.seconds,
        }
    }
}

impl Controller for Optimal {
    fn policy_key(&self, _i: usize, _r_start: usize) -> usize {
        0
    }
    fn policy(&self, i: usize, _key: usize) -> &PolicyTable {
        &self.policies[i]
    }
    fn library_bytes(&self) -> Option<usize> {
        Some(table_bytes(&self.policies))
    }
    fn compile_seconds(&self) -> Option<f64> {
        Some(self.seconds)
    }
}
