//! `rover solve MISSION [--json]`: compile the optimal policy of a mission (DESIGN
//! sections 3 and 6).
//!
//! `--json` prints exactly `{"value", "states", "seconds"}`: `value` is `V*(0, r0)` at
//! the initial grid point, `states` the number of decision states `[i, l, q, r]`
//! solved (reachable `(l, q)` rows only: see `PlanSolution::states`), `seconds` the
//! solver's wall time (mission loading excluded).
use std::{path::PathBuf, process::ExitCode};

use anyhow::Context;
use rover_compiler::solve::{solve_plan_policy, RunPolicy};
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
}

/// Load a mission; any problem with the file is a user error (exit 1).
pub fn load_mission(path: &std::path::Path) -> anyhow::Result<Mission> {
    mission::load(path).map_err(|e| super::user_error(e.to_string()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let m = load_mission(&args.mission)?;
    let grid = Grid::new(&m);
    // Only the live value arrays: V*(0, ·) and the policies, not V*(i, ·) of every
    // position (issue 3: memory).
    let sol = solve_plan_policy(&m, &grid);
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
    let dense: usize = sol.policies.iter().map(|p| p.bytes()).sum();
    let runs: Option<(usize, usize)> = sol
        .policies
        .iter()
        .map(|p| RunPolicy::from_table(p).map(|c| (c.bytes(), c.runs())))
        .try_fold((0, 0), |acc, x| x.map(|(b, r)| (acc.0 + b, acc.1 + r)));
    match runs {
        Some((bytes, count)) => println!(
            "policy     {dense} bytes at one byte per state; {bytes} bytes as {count} runs of equal decisions along r"
        ),
        None => println!("policy     {dense} bytes at one byte per state"),
    }
    Ok(ExitCode::SUCCESS)
}
