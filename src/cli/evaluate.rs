//! `rover evaluate MISSION --controller C [--json]`: the exact expected value of a
//! controller (docs/solver.md, docs/regions.md, docs/cli.md), by backward pass, never by sampling.
//!
//! `--json` prints exactly `{"controller", "value", "optimal"}`. `--controller all`
//! prints a comparison table of the base controllers followed by the region
//! controllers (`rover_solver::region::standard_names()`); with `--json`:
//! `{"optimal": v, "controllers": [{"controller", "value", "fraction",
//! "library_bytes", "compile_seconds"}, ...]}`.
use crate::outln;
use std::{
    path::{Path, PathBuf},
    process::ExitCode,
};

use anyhow::Context;
use rover_model::{Grid, Mission};
use rover_solver::controllers::{base_controller, Controller, BASE_NAMES};
use rover_solver::evaluate::evaluate_plan;
use rover_solver::solve::{solve_plan, PlanSolution};

/// Exact expected value of a controller on a mission.
#[derive(clap::Args)]
pub struct Args {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Controller: optimal, oc-exact, myopic, greedy, open-loop, a region controller
    /// (e.g. regions:8), or `all` for a comparison table.
    #[arg(long, default_value = "optimal")]
    pub controller: String,
    /// Print JSON instead of human output.
    #[arg(long)]
    pub json: bool,
    /// Directory caching the region stores (keyed by mission model hash and training
    /// parameters; validated on load, written atomically).
    #[arg(long, default_value = "target/region-cache")]
    pub cache: PathBuf,
    /// Build the region stores afresh and do not cache them.
    #[arg(long)]
    pub no_cache: bool,
}

/// Build a controller by name: the base controllers, then the regions' hook.
pub fn build_controller(
    name: &str,
    mission: &Mission,
    grid: &Grid,
    plan: &PlanSolution,
    cache: Option<&Path>,
) -> anyhow::Result<Box<dyn Controller>> {
    if let Some(c) = base_controller(name, mission, grid, plan) {
        return Ok(c);
    }
    match region_controller(name, mission, grid, plan, cache)? {
        Some(c) => Ok(c),
        None => Err(super::user_error(format!(
            "unknown controller `{name}` (known: {}, all)",
            known_names().join(", ")
        ))),
    }
}

/// The regions helper's hook (see TEAM.md); `Ok(None)` if the name is not theirs.
/// A malformed region name (e.g. `regions:x`) is the user's error.
fn region_controller(
    name: &str,
    mission: &Mission,
    grid: &Grid,
    plan: &PlanSolution,
    cache: Option<&Path>,
) -> anyhow::Result<Option<Box<dyn Controller>>> {
    rover_solver::region::controller_by_name_cached(name, mission, grid, plan, cache)
        .map_err(|e| super::user_error(format!("{e:#}")))
}

fn region_names() -> Vec<String> {
    rover_solver::region::standard_names()
}

fn known_names() -> Vec<String> {
    BASE_NAMES
        .iter()
        .map(|s| s.to_string())
        .chain(region_names())
        .collect()
}

struct Row {
    name: String,
    value: f64,
    bytes: Option<usize>,
    seconds: Option<f64>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // Files with extension keys go to the extended solver.
    if let Some(code) = super::solve::evaluate_extended(&args.mission, &args.controller, args.json)?
    {
        return Ok(code);
    }
    let m = super::solve::load_mission(&args.mission)?;
    let grid = Grid::new(&m);
    let plan = solve_plan(&m, &grid);
    let optimal = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
    let names = if args.controller == "all" {
        known_names()
    } else {
        vec![args.controller.clone()]
    };
    // The regions:N:E of one table share their estimator's grids of estimates (the
    // same for every N); one controller alone has nothing to share.
    let _sharing = (names.len() > 1).then(rover_solver::evaluate::share_estimates);
    let mut rows = Vec::new();
    let bar = (names.len() > 1)
        .then(|| crate::progress::Bar::new(names.len() as u64, "controllers", args.json));
    for name in &names {
        if let Some(b) = &bar {
            b.message(name);
        }
        let cache = (!args.no_cache).then_some(args.cache.as_path());
        let c = build_controller(name, &m, &grid, &plan, cache)
            .with_context(|| format!("controller {name}"))?;
        let value = evaluate_plan(&m, &grid, c.as_ref());
        rows.push(Row {
            name: name.clone(),
            value,
            bytes: c.library_bytes(),
            seconds: c.compile_seconds(),
        });
        if let Some(b) = &bar {
            b.inc();
        }
    }
    drop(bar);
    let fraction = |v: f64| if optimal != 0.0 { v / optimal } else { 1.0 };
    if args.json {
        let out = if args.controller == "all" {
            let list: Vec<_> = rows
                .iter()
                .map(|r| {
                    serde_json::json!({
                        "controller": r.name, "value": r.value, "fraction": fraction(r.value),
                        "library_bytes": r.bytes, "compile_seconds": r.seconds,
                    })
                })
                .collect();
            serde_json::json!({ "optimal": optimal, "controllers": list })
        } else {
            serde_json::json!({ "controller": rows[0].name, "value": rows[0].value, "optimal": optimal })
        };
        outln!(
            "{}",
            serde_json::to_string(&out).context("serialising the result")?
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    outln!(
        "mission {} ({}): optimal value {optimal:.6}",
        m.name,
        args.mission.display()
    )?;
    outln!(
        "{:<24} {:>14} {:>10} {:>14} {:>12}",
        "controller",
        "value",
        "fraction",
        "library bytes",
        "compile s"
    )?;
    for r in &rows {
        outln!(
            "{:<24} {:>14.6} {:>9.2}% {:>14} {:>12}",
            r.name,
            r.value,
            100.0 * fraction(r.value),
            r.bytes.map(|b| b.to_string()).unwrap_or_else(|| "-".into()),
            r.seconds
                .map(|s| format!("{s:.4}"))
                .unwrap_or_else(|| "-".into()),
        )?;
    }
    Ok(ExitCode::SUCCESS)
}
