//! The rover's pure algorithms: the solver, exact evaluation, controllers,
//! opportunity-cost estimators, region libraries and the extended solver. No
//! transport, no process code, no plots: the compiler process, the executive's plan
//! repair, the command line and the benchmarks all link it.

pub mod controllers;
pub mod estimator;
pub mod evaluate;
pub mod extended;
pub mod mdp_export;
pub mod mission;
pub mod oc;
pub mod pru;
pub mod region;
pub mod solve;
