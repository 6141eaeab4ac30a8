//! The compiler process: follows the executive's progress and publishes the policy
//! libraries the controller serves. The algorithms are `rover-solver`'s.

// The process's modules name the solver's modules from the crate root.
use rover_solver::{estimator, extended, region, solve};

pub mod process;
