//! `rover compile MISSION --regions N [--estimator E] -o FILE [--json] [--report]`:
//! build the region library store of a mission and write it atomically.
//!
//! The store (see `rover_solver::region::store`) holds the N prototype value-to-go curves,
//! one OC-policy per (region, activity type), the OC estimator and its probe offsets:
//! everything the compiler process needs to publish a region's library blob at run
//! time. It is built from the mission's activity types and random plans drawn from
//! them, never from the exact solution of the mission's plan.
//!
//! `--report` also measures, on the mission's plan: first the exact expected value of
//! the library just built (its N regions and estimator, choosing as on board) and its
//! ratio to the optimum, so the ground knows what the library costs before uplink;
//! then each estimator's error against the exact OC and its timing, and the exact
//! value of `regions:M:E` for M = 1..32 and each estimator as a fraction of the
//! optimum. The plan's exact solution is used only here, to measure: the library never
//! sees it.
use crate::outln;
use std::{path::PathBuf, process::ExitCode, time::Instant};

use anyhow::Context;
use rover_model::{mission, Grid};
use rover_solver::estimator::EstimatorKind;
use rover_solver::evaluate::evaluate_plan;
use rover_solver::region::store::{Training, TrainingConfig};
use rover_solver::region::RegionController;
use rover_solver::region::{report::report, DEFAULT_ESTIMATOR, STANDARD_REGIONS};
use rover_solver::solve::solve_plan;

#[derive(clap::Args)]
pub struct Args {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Number of OC regions (prototype value-to-go curves).
    #[arg(long, default_value_t = 16)]
    pub regions: usize,
    /// OC estimator used to pick the region: curves, lagrange, learned, or auto (the
    /// one whose choice keeps the most value on the training plans).
    #[arg(long, default_value = "curves")]
    pub estimator: String,
    /// Output file of the library store (written atomically).
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// Also measure estimators and region controllers on the mission's plan.
    #[arg(long)]
    pub report: bool,
    /// Print JSON instead of human output.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let m = mission::load(&args.mission).map_err(|e| super::user_error(e.to_string()))?;
    let kind = EstimatorKind::parse(&args.estimator).ok_or_else(|| {
        super::user_error(format!(
            "unknown estimator `{}` (known: {})",
            args.estimator,
            EstimatorKind::ALL.map(|k| k.name()).join(", ") + ", auto"
        ))
    })?;
    if !(1..=256).contains(&args.regions) {
        return Err(super::user_error("--regions must be in 1..=256"));
    }
    if args.output.is_none() && !args.report {
        return Err(super::user_error(
            "nothing to do: give -o FILE and/or --report",
        ));
    }
    if m.activities.is_empty() || m.plan.is_empty() {
        return Err(super::user_error(
            "the mission has no activities or no plan",
        ));
    }
    let grid = Grid::new(&m);
    let quiet = args.json;
    let bar = crate::progress::Bar::spinner("training", args.json);
    let mut progress = |msg: &str| {
        if !quiet {
            crate::progress::suspend(|| crate::errln!("rover compile: {msg}"));
            bar.message(msg);
        }
        tracing::info!("{msg}");
    };
    let start = Instant::now();
    let training = Training::build(&m, &grid, TrainingConfig::for_mission(&m), &mut progress);
    progress(&format!("training done in {:.1} s", training.seconds));
    let store = training.store(&m, args.regions, kind);
    let mut out = serde_json::json!({
        "mission": m.name,
        "regions": store.region_count(),
        "estimator": store.estimator_kind().name(),
        "table_bytes": store.table_bytes(),
        "library_bytes": store.library_len(0),
        "training_value_kept": store.training_value_kept,
        "training_choice_kept": store.training_choice_kept,
        "seconds": start.elapsed().as_secs_f64(),
    });
    if let Some(path) = &args.output {
        store
            .save(path)
            .with_context(|| format!("writing the library store {}", path.display()))?;
        out["output"] = serde_json::json!(path.display().to_string());
        progress(&format!("wrote {}", path.display()));
    }
    if args.report {
        progress("solving the plan exactly (for measurement only)");
        let plan = solve_plan(&m, &grid);
        let optimal = plan.v_star[0][grid.flat(&grid.point(&m.initial()))];
        // The library's own controller: the store just built, the run-time choice rule.
        let value = evaluate_plan(&m, &grid, &RegionController::new(store.clone(), &m));
        let fraction = if optimal > 0.0 { value / optimal } else { 1.0 };
        out["optimal"] = serde_json::json!(optimal);
        out["library_value"] = serde_json::json!(value);
        out["library_fraction"] = serde_json::json!(fraction);
        if !args.json {
            outln!(
                "library regions:{}:{} on the mission's own plan: expected value {value:.4} of the optimum {optimal:.4} ({:.3} %, {:.3} % lost)",
                store.region_count(),
                store.estimator_kind().name(),
                100.0 * fraction,
                100.0 * (1.0 - fraction)
            )?;
        }
        let mut kinds = vec![DEFAULT_ESTIMATOR];
        kinds.extend(
            EstimatorKind::ALL
                .into_iter()
                .filter(|&k| k != DEFAULT_ESTIMATOR),
        );
        let rep = report(
            &m,
            &grid,
            &training,
            &plan,
            &STANDARD_REGIONS,
            &kinds,
            &mut progress,
        );
        if !args.json {
            print_report(&rep)?;
        }
        out["report"] = serde_json::to_value(&rep).context("serialising the report")?;
    }
    if args.json {
        outln!(
            "{}",
            serde_json::to_string(&out).context("serialising the result")?
        )?;
    } else {
        outln!(
            "{}: {} regions, estimator {}, {} table bytes ({} per published library), training value kept {:.4} (oracle choice), {:.4} (estimator choice)",
            m.name,
            store.region_count(),
            store.estimator_kind().name(),
            store.table_bytes(),
            store.library_len(0),
            store.training_value_kept,
            store.training_choice_kept
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

fn print_report(rep: &rover_solver::region::report::Report) -> anyhow::Result<()> {
    outln!(
        "mission {}: optimal {:.4}, myopic {:.4} ({:.2} %)",
        rep.mission,
        rep.optimal,
        rep.myopic,
        100.0 * rep.myopic / rep.optimal
    )?;
    outln!(
        "{:<22} {:>9} {:>12} {:>9} {:>12} {:>10} {:>9} {:>9}",
        "controller",
        "estimator",
        "value",
        "% opt",
        "table bytes",
        "compile s",
        "oracle %",
        "train %"
    )?;
    for c in &rep.controllers {
        outln!(
            "{:<22} {:>9} {:>12.4} {:>9.3} {:>12} {:>10.2} {:>9.3} {:>9.3}",
            c.controller,
            c.estimator,
            c.value,
            100.0 * c.fraction,
            c.library_bytes,
            c.compile_seconds,
            100.0 * c.training_value_kept,
            100.0 * c.training_choice_kept
        )?;
    }
    outln!(
        "{:<10} {:>12} {:>12} {:>12} {:>14} {:>7}",
        "estimator",
        "OC rel err",
        "V rel err",
        "OC est us",
        "region pick us",
        "points"
    )?;
    for e in &rep.estimators {
        outln!(
            "{:<10} {:>12.4} {:>12.4} {:>12.3} {:>14.3} {:>7}",
            e.estimator,
            e.oc_relative_error,
            e.value_relative_error,
            e.oc_estimate_us,
            e.region_choice_us,
            e.points
        )?;
    }
    outln!(
        "policy lookup (table_for_activity + decide in a library blob): {:.1} ns",
        rep.policy_lookup_ns
    )?;
    Ok(())
}
