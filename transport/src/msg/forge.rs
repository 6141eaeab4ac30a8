//! Messages built to fail their receiver's validation in exactly one field, for the
//! fault tests (`rover fault-inject` publishes them into a running set; the fuzz
//! tests start from the valid ones). Test build only: the `test-hooks` feature.
//!
//! No forged message may be accepted (a forged valid command would be executed), so
//! each variant breaks one check: the `k`-th message of a kind cycles through them.

use super::{Command, DecisionRequest, MsgError, Outcome, OutcomeStatus, Progress, RunState};
use super::{MAX_PLAN, PROTOCOL_VERSION};
use rover_model::mission::{Mission, MAX_RESOURCES};

/// A valid command: the first module of the first level of the plan's first
/// activity, from the initial resources.
pub fn command(m: &Mission, hash: u64, command_id: u64) -> Command {
    Command {
        version: PROTOCOL_VERSION,
        n_resources: m.resources.len() as u32,
        mission_hash: hash,
        command_id,
        episode: 0,
        plan_position: 0,
        activity: 0,
        level: 0,
        module: 1,
        quality_in: 0,
        reserved: 0,
        resources_before: super::to_wire(&m.initial()),
    }
}

/// Variants of [`bad_command`] (version, hash, activity, level, module, quality,
/// resources above the allocation, resource count, plan position).
pub const BAD_COMMANDS: u64 = 9;

/// The `k`-th bad command to the sim, with an id far above any the executive issues.
pub fn bad_command(m: &Mission, hash: u64, k: u64) -> Command {
    let n = m.resources.len();
    let mut c = command(m, hash, u64::MAX - k);
    match k % BAD_COMMANDS {
        0 => c.version = PROTOCOL_VERSION + 6,
        1 => c.mission_hash ^= 1,
        2 => c.activity = 999,
        3 => c.level = 999,
        4 => c.module = 999,
        5 => c.quality_in = 999,
        6 => c.resources_before[0] = m.resources[0].initial + 1,
        7 => c.n_resources = (n + 1) as u32,
        _ => c.plan_position = MAX_PLAN as u32 + 5,
    }
    c
}

/// Variants of [`bad_outcome`] (quality, status, resources used, episode, version,
/// hash).
pub const BAD_OUTCOMES: u64 = 6;

/// The `k`-th forged answer to a real command.
pub fn bad_outcome(cmd: &Command, k: u64) -> Outcome {
    let n = cmd.n_resources as usize;
    let mut o = Outcome::new(cmd, OutcomeStatus::Ok, 0, &vec![0; n.min(MAX_RESOURCES)], 0);
    match k % BAD_OUTCOMES {
        0 => o.quality_out = 999,
        1 => o.status = 99,
        2 => o.used[0] = cmd.resources_before[0] + 1,
        3 => o.episode = o.episode.wrapping_add(1),
        4 => o.version = PROTOCOL_VERSION + 6,
        _ => o.mission_hash ^= 1,
    }
    o
}

/// Variants of [`bad_progress`] (version, hash, state, resource count, resources
/// above the allocation, plan entry).
pub const BAD_PROGRESS: u64 = 6;

/// The `k`-th forged "all runs done" progress (a valid one would end the runs early).
pub fn bad_progress(m: &Mission, hash: u64, k: u64) -> Result<Progress, MsgError> {
    let initial = m.initial();
    let mut p = Progress::new(
        hash,
        RunState::Done,
        1_000_000,
        1_000_000,
        1_000_000,
        1,
        0,
        0,
        &initial,
        &vec![0; initial.len()],
        &m.plan,
    )?;
    match k % BAD_PROGRESS {
        0 => p.version = PROTOCOL_VERSION + 6,
        1 => p.mission_hash ^= 1,
        2 => p.state = 99,
        3 => p.n_resources += 1,
        4 => p.resources[0] = m.resources[0].initial + 1,
        _ => p.plan.entries[0].activity = 999,
    }
    Ok(p)
}

/// Variants of [`bad_request`] (version, hash, activity, level, quality, resources
/// above the allocation).
pub const BAD_REQUESTS: u64 = 6;

/// The `k`-th bad decision request to the controller.
pub fn bad_request(m: &Mission, hash: u64, k: u64) -> DecisionRequest {
    let mut r = DecisionRequest::new(hash, 1 << 40 | k, 1, 0, 0, 0, 0, &m.initial());
    match k % BAD_REQUESTS {
        0 => r.version = PROTOCOL_VERSION + 6,
        1 => r.mission_hash ^= 1,
        2 => r.activity = 999,
        3 => r.level = 999,
        4 => r.quality = 999,
        _ => r.resources[0] = m.resources[0].initial + 1,
    }
    r
}

#[cfg(test)]
mod tests {
    use super::super::Expect;
    use super::*;

    /// Every variant is refused by the receiver's own validation, and the valid
    /// message each starts from is accepted (so the refusal is the variant's doing).
    #[test]
    fn every_forged_message_is_refused() {
        let m = rover_model::mission::parse_str(rover_model::mission::DEFAULT_MISSION, "default")
            .unwrap();
        let hash = m.model_hash();
        let ex = Expect::new(&m, hash);
        let cmd = command(&m, hash, 5);
        assert_eq!(cmd.validate(&ex), Ok(()));
        let ok = Outcome::new(&cmd, OutcomeStatus::Ok, 0, &vec![0; m.resources.len()], 0);
        assert!(ok.validate(&ex, &cmd).is_ok());
        let req = DecisionRequest::new(hash, 1, 1, 0, 0, 0, 0, &m.initial());
        assert_eq!(req.validate(&ex), Ok(()));
        for k in 0..BAD_COMMANDS {
            assert!(
                bad_command(&m, hash, k).validate(&ex).is_err(),
                "command {k}"
            );
        }
        for k in 0..BAD_OUTCOMES {
            assert!(
                bad_outcome(&cmd, k).validate(&ex, &cmd).is_err(),
                "outcome {k}"
            );
        }
        for k in 0..BAD_PROGRESS {
            let p = bad_progress(&m, hash, k).unwrap();
            assert!(p.validate(&ex).is_err(), "progress {k}");
        }
        for k in 0..BAD_REQUESTS {
            assert!(
                bad_request(&m, hash, k).validate(&ex).is_err(),
                "request {k}"
            );
        }
    }
}
