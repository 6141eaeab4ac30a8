//! An exact solver for the extended model of `rover_model::mission::extensions` (renewable resources,
//! abort, bounded and unbounded retries, task graphs, partially ordered plans; issue
//! 8), separate from the fast base solver in
//! [`crate::solve`] and written plainly: it is the reference for the extensions, and
//! with [`rover_model::mission::Extensions::none`] it gives the base solver's values
//! (checked by `solver/tests/ext_base.rs`).
//!
//! - [`solve`]: optimal values `V*(i, r)` and policies per (level, attempt, quality, r);
//! - [`evaluate`]: the exact value of any [`ExtController`] in the extended world, e.g.
//!   [`BaseInExt`], the base model's optimal policy run where renewals, aborts and
//!   retries really happen — the yardstick for "the value an extension adds";
//! - [`solve_file`]: both on a mission file, with timings and policy sizes.
//! - `retries = "unbounded"`: a fixed point per level (`unbounded`, tolerance
//!   [`FIXED_POINT_TOLERANCE`]), inside [`solve`] and [`evaluate`];
//! - task graphs and partially ordered plans need another controller state (set of
//!   finished levels, set of done plan entries): [`solve`] refuses them
//!   ([`ExtError::Structured`]) and [`solve_structured`] solves them ([`graph`],
//!   [`structured`]: exact subset DP, fixed orders, the greedy approximation).

mod evaluate;
pub mod export;
mod model;
pub mod partial_order;
mod report;
mod solve;
pub mod structured;
pub mod task_graph;
mod unbounded_retry;

pub use evaluate::{evaluate, evaluate_values, BaseInExt, ExtController};
pub use model::{discretise, ext_grid, step, ExtBranch, ExtLevel, ExtOutcome, ExtPru, Step};
pub use report::{solve_file, solve_report, ExtReport};
pub use solve::{solve, ExtPolicy, ExtSolution};
pub use structured::{solve_structured, StructuredSolution};
pub use unbounded_retry::{FIXED_POINT_TOLERANCE, MAX_SWEEPS, SELF_LOOP_LIMIT};

/// Why the extended model cannot be solved.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExtError {
    #[error("the extensions do not match the mission (resource count or descriptor shape)")]
    Mismatch,
    #[error("the resource grid up to the capacities is too large to index")]
    TooLarge,
    #[error("the mission uses task graphs or a partially ordered plan: solve it with `extended::solve_structured`")]
    Structured,
    #[error("the fixed point of an unbounded-retry level did not converge in {0} sweeps")]
    NoConvergence(usize),
    #[error("the exact solver's state space is too large ({0}); use an approximation")]
    TooManyStates(String),
}
