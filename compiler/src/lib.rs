//! The policy compiler: solver, exact evaluation, controllers, opportunity-cost
//! estimators, region libraries, and the compiler process.

pub mod process;
