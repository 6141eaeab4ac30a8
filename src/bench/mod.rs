//! The latency harness of `rover bench latency`: the measured paths, their
//! baselines, the load generator, CPU accounting, percentiles, JSON and plots; and
//! the region pieces of `rover bench regions` ([`regions`]).

pub mod child;
pub mod cpu;
pub mod decision;
pub mod exchange;
pub mod fixture;
pub mod harness;
pub mod lane;
pub mod load;
pub mod options;
pub mod output;
pub mod payload;
pub mod peer;
pub mod plot;
pub mod raw_ipc;
pub mod refresh;
pub mod regions;
pub mod report;
pub mod step;
pub mod suite;
pub mod uds;
pub mod wait;
