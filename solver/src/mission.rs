//! The one entry point that solves a whole mission exactly: a base mission (no
//! extension key) by the fast base solver of [`crate::solve`], a mission with
//! renewable resources, aborts or retries by the extended solver, one with task
//! graphs or a partially ordered plan by the structured solver (both in
//! [`crate::extended`]). The caller never picks: the mission's own parts say which applies.

use rover_model::{Grid, Mission};

use crate::extended::{self, ExtError};
use crate::solve::{solve_plan, solve_plan_policy, solve_plan_runs, PolicyTable};

/// How the base solver holds the policy tables while it solves (the extension
/// solvers hold theirs whole).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PolicyForm {
    /// As runs of equal decisions along r, made as each table is solved (memory).
    #[default]
    Runs,
    /// One byte per state.
    Dense,
    /// One byte per state, and `V*(i, ·)` of every plan position kept (what the
    /// controllers need; only to measure what keeping just the live arrays saves).
    DenseAllValues,
}

/// Which solver answered and what its policy takes.
#[derive(Debug, Clone, PartialEq)]
pub enum Solver {
    /// The base solver; the policy's size at one byte per state, and its runs' bytes
    /// and count when held as runs.
    Base {
        dense_bytes: usize,
        runs: Option<(usize, usize)>,
    },
    /// The extended solver (renewals, aborts, retries); the policy's bytes.
    Extended { policy_bytes: usize },
    /// The structured solver (task graphs, partial orders) and its method.
    Structured {
        policy_bytes: usize,
        method: &'static str,
    },
}

/// The exact solution of a mission, as reported.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionSolution {
    /// Optimal expected total reward from the initial allocation.
    pub value: f64,
    /// Decision states solved (each solver counts its own).
    pub states: usize,
    /// Solver wall time (loading excluded).
    pub seconds: f64,
    pub solver: Solver,
}

/// Why a mission could not be solved.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SolveMissionError {
    #[error("solving the extended model")]
    Extended(#[source] ExtError),
    #[error("solving the structured model")]
    Structured(#[source] ExtError),
}

/// Solve `m` exactly with the solver its parts call for.
pub fn solve_mission(m: &Mission, form: PolicyForm) -> Result<MissionSolution, SolveMissionError> {
    let Some(e) = &m.extensions else {
        return Ok(solve_base(m, form));
    };
    if e.is_structured() {
        let sol = extended::solve_structured(m, e).map_err(SolveMissionError::Structured)?;
        return Ok(MissionSolution {
            value: sol.value,
            states: sol.states,
            seconds: sol.seconds,
            solver: Solver::Structured {
                policy_bytes: sol.policy_bytes,
                method: sol.method.name(),
            },
        });
    }
    let sol = extended::solve(m, e).map_err(SolveMissionError::Extended)?;
    Ok(MissionSolution {
        value: sol.value,
        states: sol.states,
        seconds: sol.seconds,
        solver: Solver::Extended {
            policy_bytes: sol.policy_bytes,
        },
    })
}

/// The base fast path: backward induction keeping only the live value arrays
/// (`V*(0, ·)` and the policies) unless asked for all of them.
fn solve_base(m: &Mission, form: PolicyForm) -> MissionSolution {
    let grid = Grid::new(m);
    let r0 = grid.flat(&grid.point(&m.initial()));
    let dense = |value0: &[f64], policies: &[PolicyTable], states, seconds| MissionSolution {
        value: value0[r0],
        states,
        seconds,
        solver: Solver::Base {
            dense_bytes: policies.iter().map(|p| p.bytes()).sum(),
            runs: None,
        },
    };
    match form {
        PolicyForm::DenseAllValues => {
            let full = solve_plan(m, &grid);
            dense(&full.v_star[0], &full.policies, full.states, full.seconds)
        }
        PolicyForm::Runs => match solve_plan_runs(m, &grid) {
            Some(sol) => MissionSolution {
                value: sol.value0[r0],
                states: sol.states,
                seconds: sol.seconds,
                solver: Solver::Base {
                    dense_bytes: sol
                        .policies
                        .iter()
                        .map(|p| p.levels * p.qualities * p.states)
                        .sum(),
                    runs: Some((
                        sol.policies.iter().map(|p| p.bytes()).sum(),
                        sol.policies.iter().map(|p| p.runs()).sum(),
                    )),
                },
            },
            None => solve_base(m, PolicyForm::Dense),
        },
        PolicyForm::Dense => {
            let sol = solve_plan_policy(m, &grid);
            dense(&sol.value0, &sol.policies, sol.states, sol.seconds)
        }
    }
}
