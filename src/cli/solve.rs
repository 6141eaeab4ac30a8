//! `rover solve MISSION [--json]`: compile the optimal policy of a mission (DESIGN
//! sections 3 and 6).
//!
//! `--json` prints exactly `{"value", "states", "seconds"}`: `value` is `V*(0, r0)` at
//! the initial grid point, `states` the number of decision states `[i, l, q, r]`
//! solved (reachable `(l, q)` rows only: see `PlanSolution::states`), `seconds` the
//! solver's wall time (mission loading excluded).
use std::{path::PathBuf, process::ExitCode};

use anyhow::Context;
use rover_compiler::solve::{solve_plan, solve_plan_policy, solve_plan_runs, PolicyTable};
use rover_model::{mission, Grid, Mission};

/// Compile the optimal policy of a mission (backward induction over the whole plan)
/// and print its expected value, the number of states solved and the time taken.
#[derive(clap::Args)]
pub struct Args {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Print `{"value", "states", "seconds"}` on stdout instead of human output.
    #[arg(long)]
    pub json: bool,
    /// Keep V*(i, ·) of every plan position while solving, as the controllers need
    /// (only to measure what keeping just the live arrays saves).
    #[arg(long, hide = true)]
    pub keep_all_values: bool,
    /// Hold the policy tables at one byte per state instead of as runs of equal
    /// decisions along r.
    #[arg(long)]
    pub dense_policy: bool,
}

/// What `run` reports of a solve.
struct Solved {
    value0: Vec<f64>,
    states: usize,
    seconds: f64,
    /// Size of the policy at one byte per state.
    dense_bytes: usize,
    /// Bytes and count of the runs, when the policy is held as runs.
    runs: Option<(usize, usize)>,
}

fn dense_solved(value0: Vec<f64>, policies: &[PolicyTable], states: usize, seconds: f64) -> Solved {
    Solved {
        value0,
        states,
        seconds,
        dense_bytes: policies.iter().map(|p| p.bytes()).sum(),
        runs: None,
    }
}

/// Backward induction keeping only the live value arrays (`V*(0, ·)` and the
/// policies, not `V*(i, ·)` of every position) and, by default, each policy table as
/// runs along r as soon as it is made (issue 3: memory).
fn solve(m: &Mission, grid: &Grid, args: &Args) -> Solved {
    if args.keep_all_values {
        let full = solve_plan(m, grid);
        let v0 = full.v_star[0].clone();
        return dense_solved(v0, &full.policies, full.states, full.seconds);
    }
    if !args.dense_policy {
        if let Some(sol) = solve_plan_runs(m, grid) {
            return Solved {
                dense_bytes: sol
                    .policies
                    .iter()
                    .map(|p| p.levels * p.qualities * p.states)
                    .sum(),
                runs: Some((
                    sol.policies.iter().map(|p| p.bytes()).sum(),
                    sol.policies.iter().map(|p| p.runs()).sum(),
                )),
                value0: sol.value0,
                states: sol.states,
                seconds: sol.seconds,
            };
        }
    }
    let sol = solve_plan_policy(m, grid);
    dense_solved(sol.value0, &sol.policies, sol.states, sol.seconds)
}

/// Load a mission; any problem with the file is a user error (exit 1).
pub fn load_mission(path: &std::path::Path) -> anyhow::Result<Mission> {
    mission::load(path).map_err(|e| super::user_error(e.to_string()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let m = load_mission(&args.mission)?;
    let grid = Grid::new(&m);
    let sol = solve(&m, &grid, &args);
    let r0 = grid.flat(&grid.point(&m.initial()));
    let value = sol.value0[r0];
    tracing::info!(
        states = sol.states,
        seconds = sol.seconds,
        "solved {}",
        m.name
    );
    if args.json {
        let out =
            serde_json::json!({ "value": value, "states": sol.states, "seconds": sol.seconds });
        println!(
            "{}",
            serde_json::to_string(&out).context("serialising the result")?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!("mission    {} ({})", m.name, args.mission.display());
    println!(
        "plan       {} activities, {} activity types, {} quality levels",
        m.plan.len(),
        m.activities.len(),
        m.quality_levels
    );
    let dims: Vec<String> = m
        .resources
        .iter()
        .zip(&grid.dims)
        .map(|(r, d)| {
            format!(
                "{} {} {} (step {}, {} grid points)",
                r.name, r.initial, r.unit, r.step, d
            )
        })
        .collect();
    println!("resources  {}", dims.join(", "));
    println!("value      {value:.6}  (optimal expected total reward from the initial allocation)");
    println!(
        "states     {}  (decision states [activity, level, quality, resources] solved)",
        sol.states
    );
    println!("time       {:.3} ms", sol.seconds * 1e3);
    match sol.runs {
        Some((bytes, count)) => println!(
            "policy     {} bytes at one byte per state; held as {count} runs of equal decisions along r: {bytes} bytes",
            sol.dense_bytes
        ),
        None => println!(
            "policy     {} bytes at one byte per state (held dense)",
            sol.dense_bytes
        ),
    }
    Ok(ExitCode::SUCCESS)
}
