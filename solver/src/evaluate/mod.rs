//! Exact evaluation of any controller (docs/solver.md): the backward pass of the
//! solver with the `max` replaced by the controller's decision.
//!
//! **Run-time admission guard.** A decision that is not admissible in the state it is
//! taken in (some applicable row would not fit), or that names a module the level does
//! not have, is not run: the evaluation runs skip instead, as the on-board executive
//! must. Every controller in [`crate::controllers`] already stores only admissible
//! decisions, so the guard only matters for foreign tables (for example a coarse
//! policy evaluated in the fine model).

mod plan;
mod pru;
pub mod reach;
pub mod shared;

pub use plan::{evaluate_plan, evaluate_plan_values};
pub use pru::evaluate_pru;
pub use reach::reachable_starts;
pub use shared::{share_estimates, GridEstimates, SharingScope};

use crate::solve::PolicyTable;

/// A (possibly region-switching) controller of the whole plan.
pub trait Controller {
    /// Which policy plan position `i` uses when it starts with resources `r_start`
    /// (flat); returns a small key; equal keys mean equal policies for that position.
    fn policy_key(&self, i: usize, r_start: usize) -> usize;
    fn policy(&self, i: usize, key: usize) -> &PolicyTable;
    /// Size of the policies the controller carries (for the comparison table).
    fn library_bytes(&self) -> Option<usize> {
        None
    }
    /// Time it took to build the controller's policies.
    fn compile_seconds(&self) -> Option<f64> {
        None
    }
}
