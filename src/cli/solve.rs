//! `rover solve MISSION [--json]`: compile the optimal policy of a mission (docs/solver.md,
//! docs/cli.md).
//!
//! `--json` prints exactly `{"value", "states", "seconds"}`: `value` is `V*(0, r0)` at
//! the initial grid point, `states` the number of decision states `[i, l, q, r]`
//! solved (reachable `(l, q)` rows only: see `PlanSolution::states`), `seconds` the
//! solver's wall time (mission loading excluded).
//!
//! A file that uses extension keys is solved by `rover_solver::extended`
//! instead: the same three keys (`states` counts that solver's decision states),
//! plus `extensions` and, for task graphs / partial orders, `method`.
use crate::outln;
use std::{path::PathBuf, process::ExitCode};

use anyhow::Context;
use rover_model::{mission, Grid, Mission};
use rover_solver::extended as ext;
use rover_solver::mission::{solve_mission, MissionSolution, PolicyForm, Solver};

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

/// Load a mission; any problem with the file is a user error (exit 1).
pub fn load_mission(path: &std::path::Path) -> anyhow::Result<Mission> {
    mission::load(path).map_err(|e| super::user_error(e.to_string()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // Keep freed memory, and back a big file's parse and solve with huge pages
    // (see `crate::oneshot`).
    oneshot::keep_freed_memory();
    let bytes = std::fs::metadata(&args.mission).map_or(0, |f| f.len());
    if bytes >= oneshot::HUGE_FILE_BYTES {
        oneshot::huge_page_heap();
    }
    let m = load_mission(&args.mission)?;
    if m.extensions.is_none() {
        tune_for_base_solve(&m);
    }
    let form = if args.keep_all_values {
        PolicyForm::DenseAllValues
    } else if args.dense_policy {
        PolicyForm::Dense
    } else {
        PolicyForm::Runs
    };
    let sol = solve_mission(&m, form)?;
    tracing::info!(
        states = sol.states,
        seconds = sol.seconds,
        "solved {}{}",
        m.name,
        if m.extensions.is_some() {
            " (extended)"
        } else {
            ""
        }
    );
    let keys = m.extensions.as_ref().map(|e| e.keys_used());
    if args.json {
        let mut out = serde_json::json!({
            "value": sol.value, "states": sol.states, "seconds": sol.seconds,
        });
        if let Some(keys) = &keys {
            out["extensions"] = serde_json::json!(keys);
        }
        if let Solver::Structured { method, .. } = sol.solver {
            out["method"] = serde_json::json!(method);
        }
        outln!(
            "{}",
            serde_json::to_string(&out).context("serialising the result")?
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    outln!("mission    {} ({})", m.name, args.mission.display())?;
    match &keys {
        Some(keys) => print_extended(&sol, keys)?,
        None => print_base(&m, &sol)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// Huge pages and the solver's thread pool, sized by the base solve's value arrays
/// (see `crate::oneshot`).
fn tune_for_base_solve(m: &Mission) {
    let values = Grid::new(m).len().saturating_mul(m.quality_levels);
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
}

/// The human report of a base solve.
fn print_base(m: &Mission, sol: &MissionSolution) -> anyhow::Result<()> {
    let grid = Grid::new(m);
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
    outln!(
        "value      {:.6}  (optimal expected total reward from the initial allocation)",
        sol.value
    )?;
    outln!(
        "states     {}  (decision states [activity, level, quality, resources] solved)",
        sol.states
    )?;
    outln!("time       {:.3} ms", sol.seconds * 1e3)?;
    match sol.solver {
        Solver::Base {
            dense_bytes,
            runs: Some((bytes, count)),
        } => outln!(
            "policy     {dense_bytes} bytes at one byte per state; held as {count} runs of equal decisions along r: {bytes} bytes"
        )?,
        Solver::Base { dense_bytes, .. } => {
            outln!("policy     {dense_bytes} bytes at one byte per state (held dense)")?
        }
        Solver::Extended { policy_bytes } | Solver::Structured { policy_bytes, .. } => {
            outln!("policy     {policy_bytes} bytes")?
        }
    }
    Ok(())
}

/// The human report of a solve of a file with extension keys.
fn print_extended(sol: &MissionSolution, keys: &[&str]) -> anyhow::Result<()> {
    outln!("extensions {}", keys.join(", "))?;
    outln!(
        "value      {:.6}  (optimal expected total reward of the extended model)",
        sol.value
    )?;
    let bytes = match sol.solver {
        Solver::Structured {
            method,
            policy_bytes,
        } => {
            outln!("method     {method}")?;
            policy_bytes
        }
        Solver::Extended { policy_bytes } => policy_bytes,
        Solver::Base { dense_bytes, .. } => dense_bytes,
    };
    outln!(
        "states     {}  (decision states of the extended solver)",
        sol.states
    )?;
    outln!("policy     {bytes} bytes")?;
    outln!("time       {:.3} ms", sol.seconds * 1e3)?;
    Ok(())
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
    let m = load_mission(path)?;
    let Some(e) = &m.extensions else {
        return Ok(None);
    };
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
