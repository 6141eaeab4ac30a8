//! Preparing a run: mission, run directory, namespace, role command lines.

use std::path::PathBuf;

use anyhow::Context;
use rover_model::mission;
use rover_model::Mission;

use super::options::{Resume, RunOptions};
use super::Args;
use crate::cli::user_error;
use crate::supervisor::cgroup::{Budgets, CgroupSet};
use crate::supervisor::RoleSpec;

pub struct Set {
    /// The mission as the file says.
    pub mission: Mission,
    /// Its extensions and wire mission (issue 8; `wire == mission` for a base file).
    pub rm: rover_model::ext_wire::RoleMission,
    /// The wire hash every message carries.
    pub hash: u64,
    pub run_dir: PathBuf,
    pub ns: String,
    pub roles: Vec<RoleSpec>,
    /// Set when this is `--resume`: what the journal scan found.
    pub resume: Option<Resume>,
    /// A partially ordered plan (issue 8): how it runs (the roles read the pair plan
    /// or the fixed order as plan).
    pub order_fix: Option<super::ext::OrderFix>,
    /// Dynamic order: the original partially ordered text (`PARTIAL_FILE`).
    pub partial: Option<String>,
    /// The kernel limits of budgeted roles (`--cpu-budget`, `--mem-budget`); its
    /// groups go when the set does (dropped after the supervisor).
    pub cgroups: CgroupSet,
}

/// The region store built here, before the set starts (on the ground, as `rover
/// compile` would), so the compiler process only loads it: kept in the run directory
/// where the compiler and the summary look for it, and reused when it fits.
fn ground_store(
    m: &Mission,
    n: usize,
    estimator: rover_compiler::estimator::EstimatorKind,
    run_dir: &std::path::Path,
) -> anyhow::Result<PathBuf> {
    use rover_compiler::estimator::EstimatorKind;
    use rover_compiler::library::RegionStore;
    let path = rover_compiler::process::region_store_path(run_dir);
    if let Ok(s) = RegionStore::load(&path, m) {
        if s.region_count() == n
            && (estimator == EstimatorKind::Auto || s.estimator_kind() == estimator)
        {
            return Ok(path);
        }
    }
    let start = std::time::Instant::now();
    tracing::info!("building the region store on the ground ({n} regions); the compiler will only load it");
    let grid = rover_model::Grid::new(m);
    let s = RegionStore::build(m, &grid, n, estimator)
        .with_context(|| format!("building the region store of {}", m.name))?;
    s.save(&path)
        .with_context(|| format!("saving the region store {}", path.display()))?;
    tracing::info!(
        "region store built on the ground in {:.2} s: {}",
        start.elapsed().as_secs_f64(),
        path.display()
    );
    Ok(path)
}

fn default_run_dir() -> PathBuf {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    PathBuf::from("runs").join(format!("{}-{}", now.as_secs(), std::process::id()))
}

pub fn prepare(args: &Args, resume: Option<Resume>) -> anyhow::Result<Set> {
    let budgets = Budgets::parse(args.cpu_budget.as_deref(), args.mem_budget.as_deref())
        .map_err(|e| user_error(e.to_string()))?;
    let (mut text, origin) = match &args.mission {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| user_error(format!("cannot read mission {}: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (
            mission::DEFAULT_MISSION.to_string(),
            mission::DEFAULT_MISSION_ORIGIN.to_string(),
        ),
    };
    // A resumed dynamic-order run: its mission.toml is the pair plan; the partial
    // order it came from is in the run directory.
    if resume.is_some() {
        if let Some(p) = args
            .run_dir
            .as_ref()
            .map(|d| d.join(super::ext::PARTIAL_FILE))
        {
            if p.is_file() {
                text = std::fs::read_to_string(&p)
                    .with_context(|| format!("reading {}", p.display()))?;
            }
        }
    }
    // A partially ordered plan (issue 8): the pair plan with the order chosen on
    // board (`--order dynamic`), or one fixed order chosen here.
    let (text, order_fix, partial) =
        match super::ext::plan_order(&text, &origin, args.order == "dynamic")? {
            Some(run) => (run.text, Some(run.fix), run.partial),
            None => (text, None, None),
        };
    if partial.is_some() && args.policy != "exact" {
        return Err(user_error(rover_compiler::process::ORDER_REGIONS_REFUSED));
    }
    let rm =
        rover_model::ext_wire::parse(&text, &origin).map_err(|e| user_error(format!("{e}")))?;
    let m = rm.mission.clone();
    let policy = rover_compiler::process::Policy::parse(&args.policy)
        .map_err(|e| user_error(format!("{e:#}")))?;
    super::ext::check_policy(&rm, policy)?;
    if args.runs == 0 {
        return Err(user_error("--runs must be at least 1"));
    }
    for (what, p) in [("scenario", &args.scenario), ("store", &args.store)] {
        if let Some(p) = p {
            if !p.is_file() {
                return Err(user_error(format!(
                    "{what} file {} does not exist",
                    p.display()
                )));
            }
        }
    }
    let run_dir = args.run_dir.clone().unwrap_or_else(default_run_dir);
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let run_dir = run_dir.canonicalize().unwrap_or(run_dir);
    // Before anything starts: a budget that cannot be enforced stops the run here.
    let cgroups =
        CgroupSet::create(&run_dir, &budgets).map_err(|e| user_error(e.to_string()))?;
    let mission_file = run_dir.join("mission.toml");
    let partial_file = run_dir.join(super::ext::PARTIAL_FILE);
    if resume.is_none() {
        std::fs::write(&mission_file, &text)
            .with_context(|| format!("writing {}", mission_file.display()))?;
        if let Some(p) = &partial {
            std::fs::write(&partial_file, p)
                .with_context(|| format!("writing {}", partial_file.display()))?;
        }
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let ns = format!(
        "up-{}-{}",
        std::process::id(),
        now.as_millis() % 1_000_000_000
    );

    let common = |v: &mut Vec<String>| {
        v.extend([
            "--mission".into(),
            mission_file.display().to_string(),
            "--ns".into(),
            ns.clone(),
            "--run-dir".into(),
            run_dir.display().to_string(),
            "--wait".into(),
            args.wait.to_string(),
            "--spin-us".into(),
            args.spin_us.to_string(),
        ])
    };
    let abs = |p: &PathBuf| {
        p.canonicalize()
            .unwrap_or_else(|_| p.clone())
            .display()
            .to_string()
    };
    let mut controller = Vec::new();
    common(&mut controller);
    let mut compiler = Vec::new();
    common(&mut compiler);
    compiler.extend(["--policy".into(), args.policy.clone()]);
    let ground = match (policy.regions(), &args.store, args.train_on_board) {
        (Some((n, estimator)), None, false) => Some(ground_store(&m, n, estimator, &run_dir)?),
        _ => None,
    };
    if let Some(s) = args.store.as_ref().or(ground.as_ref()) {
        compiler.extend(["--store".into(), abs(s)]);
    }
    if partial.is_some() {
        compiler.extend(["--partial-order".into(), partial_file.display().to_string()]);
    }
    let mut sim = Vec::new();
    common(&mut sim);
    sim.extend([
        "--seed".into(),
        args.seed.to_string(),
        "--speed".into(),
        args.speed.to_string(),
    ]);
    if let Some(s) = &args.scenario {
        sim.extend(["--scenario".into(), abs(s)]);
    }
    let mut executive = Vec::new();
    common(&mut executive);
    executive.extend([
        "--runs".into(),
        args.runs.to_string(),
        "--deadline-us".into(),
        args.deadline_us.to_string(),
    ]);
    if matches!(policy, rover_compiler::process::Policy::Anytime { .. }) {
        // Anytime: no decision waits for the compiler (its OC re-estimate and its
        // libraries are taken when they arrive).
        executive.extend([
            "--region-sync-ms".into(),
            "0".into(),
            "--plan-sync-ms".into(),
            "0".into(),
        ]);
    }
    if partial.is_some() {
        executive.extend([
            "--order-table".into(),
            run_dir
                .join(rover_model::order_table::ORDER_TABLE)
                .display()
                .to_string(),
        ]);
    }
    let roles = vec![
        RoleSpec::new("compiler", compiler),
        RoleSpec::new("controller", controller),
        RoleSpec::new("sim", sim),
        RoleSpec::new("executive", executive),
    ];
    let set_json = serde_json::json!({
        "ns": ns,
        "mission": mission_file,
        "runs": args.runs,
        "seed": args.seed,
        "policy": args.policy,
        "cpu_budget": budgets.cpu,
        "mem_budget": budgets.mem,
        "args": roles.iter().map(|r| (r.role.to_string(), serde_json::json!(r.args))).collect::<serde_json::Map<_, _>>(),
    });
    std::fs::write(
        run_dir.join("set.json"),
        serde_json::to_string_pretty(&set_json)?,
    )
    .context("writing set.json")?;
    let hash = rm.hash;
    if resume.is_none() {
        // What `--resume` reproduces (paths absolute, as the roles got them).
        let mut recorded = args.clone();
        recorded.scenario = args.scenario.as_ref().map(|p| abs(p).into());
        recorded.store = args.store.as_ref().map(|p| abs(p).into());
        RunOptions::of(&recorded, &m.name, hash).write(&run_dir)?;
    }
    Ok(Set {
        mission: m,
        rm,
        hash,
        run_dir,
        ns,
        roles,
        resume,
        order_fix,
        partial,
        cgroups,
    })
}
