//! The policy compiler: solver, exact evaluation, controllers, opportunity-cost
//! estimators, region libraries, and the compiler process.

pub mod bench;
pub mod controllers;
pub mod estimator;
pub mod evaluate;
pub mod ext;
pub mod library;
pub mod oc;
pub mod process;
pub mod pru;
pub mod region;
pub mod solve;
