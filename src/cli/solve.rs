//! `rover solve MISSION [--json]`: compile the optimal policy of a mission (docs/solver.md,
//! docs/cli.md).
//!
//! `--json` prints exactly `{"value", "states", "seconds"}`: `value` is `V*(0, r0)` at
//! the initial grid point, `states` the number of decision states `[i, l, q, r]`
//! solved (reachable `(l, q)` rows only: see `PlanSolution::states`), `seconds` the
//! solver's wall time (mission loading excluded).
//!
//! A file that uses extension keys is solved by `rover_solver::ext`
//! instead: the same three keys (`states` counts that solver's decision states),
//! plus `extensions` and, for task graphs / partial orders, `method`.
use crate::outln;
use std::{path::PathBuf, process::ExitCode};

use anyhow::Context;
use rover_model::ext::Extensions;
use rover_model::{mission, Grid, Mission};
use rover_solver::ext;
use rover_solver::solve::{solve_plan, solve_plan_policy, solve_plan_runs, PolicyTable};

use crate::oneshot;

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
/// runs along r as soon as it is made (memory).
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

/// Load a mission that may use extension keys; problems are user errors (exit 1).
pub fn load_extended_mission(path: &std::path::Path) -> anyhow::Result<(Mission, Extensions)> {
    mission::load_extended(path).map_err(|e| super::user_error(e.to_string()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // Keep freed memory, and back a big file's parse and solve with huge pages
    // (see `crate::oneshot`).
    oneshot::keep_freed_memory();
    let bytes = std::fs::metadata(&args.mission).map_or(0, |f| f.len());
    if bytes >= oneshot::HUGE_FILE_BYTES {
        oneshot::huge_page_heap();
    }
    // A file the base loader accepts means exactly its base model (the extended loader
    // gives it the neutral extensions), so a base file is solved without building them:
    // one allocation per outcome row less on big generated files. Anything else,
    // extension files and every error report, goes through the extended loader.
    if let Ok(m) = mission::load(&args.mission) {
        return run_base(&args, &m);
    }
    let (m, extensions) = load_extended_mission(&args.mission)?;
    if extensions.is_none() {
        return run_base(&args, &m);
    }
    run_extended(&args, &m, &extensions)
}

/// `rover solve` on a base file.
fn run_base(args: &Args, m: &Mission) -> anyhow::Result<ExitCode> {
    let grid = Grid::new(m);
    let values = grid.len().saturating_mul(m.quality_levels);
    if values.saturating_mul(std::mem::size_of::<f64>()) >= oneshot::HUGE_VALUE_BYTES {
        oneshot::huge_page_heap();
    }
    if values >= oneshot::PARALLEL_STATES {
        oneshot::solver_pool(if values >= oneshot::THREADED_VALUES {
            0
        } else {
            1
        });
    }
    let sol = solve(m, &grid, args);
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
        outln!(
            "{}",
            serde_json::to_string(&out).context("serialising the result")?
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    outln!("mission    {} ({})", m.name, args.mission.display())?;
    outln!(
        "plan       {} activities, {} activity types, {} quality levels",
        m.plan.len(),
        m.activities.len(),
        m.quality_levels
    )?;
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
    outln!("resources  {}", dims.join(", "))?;
    outln!("value      {value:.6}  (optimal expected total reward from the initial allocation)")?;
    outln!(
        "states     {}  (decision states [activity, level, quality, resources] solved)",
        sol.states
    )?;
    outln!("time       {:.3} ms", sol.seconds * 1e3)?;
    match sol.runs {
        Some((bytes, count)) => outln!(
            "policy     {} bytes at one byte per state; held as {count} runs of equal decisions along r: {bytes} bytes",
            sol.dense_bytes
        )?,
        None => outln!(
            "policy     {} bytes at one byte per state (held dense)",
            sol.dense_bytes
        )?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `rover solve` on a file with extension keys.
fn run_extended(args: &Args, m: &Mission, e: &Extensions) -> anyhow::Result<ExitCode> {
    let (value, states, seconds, bytes, method) = if e.is_structured() {
        let sol = ext::solve_structured(m, e).context("solving the structured model")?;
        (
            sol.value,
            sol.states,
            sol.seconds,
            sol.policy_bytes,
            Some(sol.method.name()),
        )
    } else {
        let sol = ext::solve(m, e).context("solving the extended model")?;
        (sol.value, sol.states, sol.seconds, sol.policy_bytes, None)
    };
    tracing::info!(states, seconds, "solved {} (extended)", m.name);
    if args.json {
        let mut out = serde_json::json!({
            "value": value, "states": states, "seconds": seconds,
            "extensions": e.keys_used(),
        });
        if let Some(method) = method {
            out["method"] = serde_json::json!(method);
        }
        outln!(
            "{}",
            serde_json::to_string(&out).context("serialising the result")?
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    outln!("mission    {} ({})", m.name, args.mission.display())?;
    outln!("extensions {}", e.keys_used().join(", "))?;
    outln!("value      {value:.6}  (optimal expected total reward of the extended model)")?;
    if let Some(method) = method {
        outln!("method     {method}")?;
    }
    outln!("states     {states}  (decision states of the extended solver)")?;
    outln!("policy     {bytes} bytes")?;
    outln!("time       {:.3} ms", seconds * 1e3)?;
    Ok(ExitCode::SUCCESS)
}

/// Controllers `rover evaluate` knows on extension files.
const EXT_CONTROLLERS: &[&str] = &[
    "optimal",
    "base",
    "file-order",
    "greedy-order",
    "best-fixed-order",
];

/// `rover evaluate` on a file with extension keys: `Ok(None)` for a base file (the
/// caller goes on with the base controllers). Controllers: `optimal` (the extended
/// optimum), `base` (the base model's optimal policy, or for task graphs / partial
/// orders the linearised mission's, run in the extended world), and for partially
/// ordered plans `file-order`, `greedy-order`, `best-fixed-order` (fixed orders solved
/// exactly); `all` lists those that apply.
pub fn evaluate_extended(
    path: &std::path::Path,
    controller: &str,
    json: bool,
) -> anyhow::Result<Option<ExitCode>> {
    let (m, e) = load_extended_mission(path)?;
    if e.is_none() {
        return Ok(None);
    }
    let report = ext::solve_report(&m, &e).context("solving the extended model")?;
    let mut rows: Vec<(&str, f64)> = vec![
        ("optimal", report.ext_value),
        ("base", report.base_in_ext_value),
    ];
    if let Some(o) = &report.orders {
        rows.push(("file-order", o.file_order_value));
        rows.push(("greedy-order", o.greedy_value));
        if let Some(b) = o.best_fixed_value {
            rows.push(("best-fixed-order", b));
        }
    }
    let optimal = report.ext_value;
    let chosen: Vec<(&str, f64)> = if controller == "all" {
        rows
    } else {
        match rows.iter().find(|(n, _)| *n == controller) {
            Some(&r) => vec![r],
            None => {
                return Err(super::user_error(format!(
                    "controller `{controller}` is not available on this extension mission (known: {}, all)",
                    EXT_CONTROLLERS.join(", ")
                )))
            }
        }
    };
    let fraction = |v: f64| if optimal != 0.0 { v / optimal } else { 1.0 };
    if json {
        let out = if controller == "all" {
            let list: Vec<_> = chosen
                .iter()
                .map(|(n, v)| serde_json::json!({"controller": n, "value": v, "fraction": fraction(*v)}))
                .collect();
            serde_json::json!({ "optimal": optimal, "controllers": list, "extensions": report.extensions })
        } else {
            serde_json::json!({ "controller": chosen[0].0, "value": chosen[0].1, "optimal": optimal })
        };
        outln!(
            "{}",
            serde_json::to_string(&out).context("serialising the result")?
        )?;
        return Ok(Some(ExitCode::SUCCESS));
    }
    outln!(
        "mission {} ({}; extensions: {}): optimal value {optimal:.6}",
        m.name,
        path.display(),
        report.extensions.join(", ")
    )?;
    outln!("{:<24} {:>14} {:>10}", "controller", "value", "fraction")?;
    for (n, v) in &chosen {
        outln!("{n:<24} {v:>14.6} {:>9.2}%", 100.0 * fraction(*v))?;
    }
    Ok(Some(ExitCode::SUCCESS))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mission(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("missions")
            .join(name)
    }

    #[test]
    fn evaluate_dispatches_only_extension_files() {
        // A base file goes on to the base controllers.
        let base = evaluate_extended(&mission("picture-demo.toml"), "optimal", true);
        assert!(matches!(base, Ok(None)));
        // An extension file is answered here; an unknown controller is a user error.
        let ext = evaluate_extended(&mission("ext-partial.toml"), "file-order", true);
        assert!(matches!(ext, Ok(Some(_))));
        let bad = evaluate_extended(&mission("ext-graph.toml"), "regions:8", true);
        assert!(bad.is_err());
    }
}
