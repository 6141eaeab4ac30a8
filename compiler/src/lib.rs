//! The policy compiler: solver, exact evaluation, controllers, opportunity-cost
//! estimators, region libraries, and the compiler process.

pub mod process;
pub mod controllers;
pub mod evaluate;
pub mod oc;
pub mod pru;
pub mod solve;
pub mod estimator;
pub mod library;
pub mod region;
pub mod bench;
