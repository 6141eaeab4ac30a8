//! The shared crate of the rover system: the mission model (PRUs, levels, modules,
//! descriptors), the mission file, the resource grid, the policy library layout and the
//! message types that cross process boundaries.
//!
//! Every process links this crate, so every type that two processes must agree on
//! lives here and nowhere else.

pub mod grid;
pub mod heap;
pub mod heartbeat;
pub mod library;
pub mod mission;
pub mod order_table;
pub mod testhook;
pub mod wire;

pub use grid::Grid;
pub use mission::{
    ActivityType, Extensions, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource,
    Use, MAX_MODULES_PER_LEVEL, MAX_QUALITY_LEVELS, MAX_RESOURCES, SKIP,
};
