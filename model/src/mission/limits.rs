//! Limits on what a mission file may ask of the machine, checked before anything the
//! size of its state space is allocated (`docs/mission-format.md`, "Limits"). A file
//! past one is refused with the limit named; without them a 200 MB file, or a small
//! one with a huge resource grid, grew `rover up` past 8 GB before failing.

use super::error::{MissionError, Problem};
use super::Mission;

/// Largest mission file read, in bytes (the largest generated benchmark mission is
/// under 3 MB).
pub const MAX_MISSION_BYTES: u64 = 64 << 20;
/// Most decision states of one activity level: resource grid points
/// (`prod(floor(initial/step) + 1)`) times quality levels. A policy table row holds
/// one byte per state.
pub const MAX_LEVEL_STATES: u64 = 1 << 27;
/// Most values of a plan solve: resource grid points times (plan entries + 1), the
/// `V*(i, r)` table the compiler keeps (8 bytes each: 1 GiB at the limit).
pub const MAX_PLAN_VALUES: u64 = 1 << 27;
/// Most plan entries the process set runs: its plan travels in fixed-size messages
/// (a week of ~100 activities a day is 700). `rover check` and `rover up` refuse a
/// longer plan; `rover solve` and `rover evaluate` work on it offline.
pub const MAX_RUN_PLAN: usize = 1024;

fn problem(origin: &str, entry: &str, message: String) -> MissionError {
    MissionError::Invalid(vec![Problem {
        origin: origin.to_string(),
        line: None,
        entry: entry.to_string(),
        message,
    }])
}

/// A file of `len` bytes may be read.
pub fn check_file_size(len: u64, origin: &str) -> Result<(), MissionError> {
    if len > MAX_MISSION_BYTES {
        return Err(problem(
            origin,
            "",
            format!(
                "the file is {len} bytes, more than the {MAX_MISSION_BYTES} bytes a mission file may have"
            ),
        ));
    }
    Ok(())
}

/// The resource grid's points, saturating (a grid past `u64` is past every limit).
fn grid_points(m: &Mission) -> u64 {
    m.resources
        .iter()
        .map(|r| (r.initial / r.step.max(1)).saturating_add(1))
        .fold(1u64, |a, d| a.saturating_mul(d))
}

/// The mission's state space is within [`MAX_LEVEL_STATES`] and [`MAX_PLAN_VALUES`].
pub fn check_state_space(m: &Mission, origin: &str) -> Result<(), MissionError> {
    let grid = grid_points(m);
    let dims: Vec<String> = m
        .resources
        .iter()
        .map(|r| format!("{}", (r.initial / r.step.max(1)).saturating_add(1)))
        .collect();
    let level = grid.saturating_mul(m.quality_levels as u64);
    if level > MAX_LEVEL_STATES {
        return Err(problem(
            origin,
            "resource",
            format!(
                "the resource grid ({} points) times {} quality levels is {level} states per level, more than the limit of {MAX_LEVEL_STATES}; use a larger `step`",
                dims.join(" x "),
                m.quality_levels
            ),
        ));
    }
    let values = grid.saturating_mul(m.plan.len() as u64 + 1);
    if values > MAX_PLAN_VALUES {
        return Err(problem(
            origin,
            "plan",
            format!(
                "{} plan entries over a resource grid of {grid} points is {values} values to solve, more than the limit of {MAX_PLAN_VALUES}; use a larger `step` or a shorter plan",
                m.plan.len()
            ),
        ));
    }
    Ok(())
}

/// The process set can run the mission's plan (at most [`MAX_RUN_PLAN`] entries).
pub fn check_runnable(m: &Mission, origin: &str) -> Result<(), MissionError> {
    if m.plan.len() > MAX_RUN_PLAN {
        return Err(problem(
            origin,
            "plan",
            format!(
                "{} entries, more than the {MAX_RUN_PLAN} the process set runs (`rover solve` and `rover evaluate` take it)",
                m.plan.len()
            ),
        ));
    }
    Ok(())
}
