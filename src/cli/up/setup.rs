//! Preparing a run: mission, run directory, namespace, role command lines.

use std::path::{Path, PathBuf};

use anyhow::Context;
use rover_model::mission;
use rover_model::Mission;
use rover_transport::{RoleArgs, RoleCommandLine, WaitMode};

use super::options::{Resume, RunOptions};
use super::Args;
use crate::cli::user_error;
use crate::supervisor::cgroup::{Budgets, CgroupSet};
use crate::supervisor::RoleSpec;

pub struct Set {
    /// The mission as the file says.
    pub mission: Mission,
    /// Its renewals, aborts, retries or task graph and its wire mission
    /// (`wire == mission` for a file that uses none).
    pub rm: rover_model::wire::RoleMission,
    /// The wire hash every message carries.
    pub hash: u64,
    pub run_dir: PathBuf,
    pub ns: String,
    pub roles: Vec<RoleSpec>,
    /// Set when this is `--resume`: what the journal scan found.
    pub resume: Option<Resume>,
    /// A partially ordered plan: how it runs (the roles read the pair plan or the
    /// fixed order as plan).
    pub order_fix: Option<super::partial_order::OrderFix>,
    /// Dynamic order: the original partially ordered text (`PARTIAL_FILE`).
    pub partial: Option<String>,
    /// The kernel limits of budgeted roles (`--cpu-budget`, `--mem-budget`); its
    /// groups go when the set does (dropped after the supervisor).
    pub cgroups: CgroupSet,
}

/// The mission a run executes, once its plan order is settled.
struct Planned {
    /// The text the roles read (`RUN_DIR/mission.toml`).
    text: String,
    rm: rover_model::wire::RoleMission,
    order_fix: Option<super::partial_order::OrderFix>,
    partial: Option<String>,
}

/// Where a run's files are.
struct RunFiles {
    run_dir: PathBuf,
    mission: PathBuf,
    partial: PathBuf,
}

pub fn prepare(args: &Args, resume: Option<Resume>) -> anyhow::Result<Set> {
    let budgets = Budgets::parse(args.cpu_budget.as_deref(), args.mem_budget.as_deref())
        .map_err(|e| user_error(e.to_string()))?;
    let (text, origin) = mission_text(args, resume.is_some())?;
    let planned = plan(args, text, &origin)?;
    check_options(args)?;
    check_role_inputs(args, &planned, &origin)?;
    let files = run_files(args)?;
    // Before anything starts: a budget that cannot be enforced stops the run here.
    let cgroups =
        CgroupSet::create(&files.run_dir, &budgets).map_err(|e| user_error(e.to_string()))?;
    if resume.is_none() {
        write_mission(&files, &planned)?;
    }
    let ns = namespace();
    let ground = ground_store_if_needed(args, &planned.rm.mission, &files)?;
    let roles = role_specs(
        args,
        &files,
        &ns,
        planned.partial.is_some(),
        ground,
        &budgets.cpu,
    );
    write_set_json(args, &files, &ns, &roles)?;
    let m = planned.rm.mission.clone();
    let hash = planned.rm.hash;
    if resume.is_none() {
        // What `--resume` reproduces (paths absolute, as the roles got them).
        let mut recorded = args.clone();
        recorded.scenario = args.scenario.as_deref().map(absolute);
        recorded.store = args.store.as_deref().map(absolute);
        RunOptions::of(&recorded, &m.name, hash).write(&files.run_dir)?;
    }
    Ok(Set {
        mission: m,
        rm: planned.rm,
        hash,
        run_dir: files.run_dir,
        ns,
        roles,
        resume,
        order_fix: planned.order_fix,
        partial: planned.partial,
        cgroups,
    })
}

/// Regions and anytime modes without `--store` (and without `--train-on-board`):
/// the region store built here, before the set starts (on the ground, as `rover
/// compile` would), so the compiler process only loads it. Kept in the run directory,
/// where the compiler and the summary look for it, and reused when it fits.
fn ground_store_if_needed(
    args: &Args,
    m: &Mission,
    files: &RunFiles,
) -> anyhow::Result<Option<PathBuf>> {
    use rover_solver::estimator::EstimatorKind;
    use rover_solver::region::store::RegionStore;
    let policy = rover_compiler::process::Policy::parse(&args.policy)
        .map_err(|e| user_error(format!("{e:#}")))?;
    let Some((n, estimator)) = policy.regions() else {
        return Ok(None);
    };
    if args.store.is_some() || args.train_on_board {
        return Ok(None);
    }
    let path = rover_compiler::process::region_store_path(&files.run_dir);
    if let Ok(s) = RegionStore::load(&path, m) {
        if s.region_count() == n
            && (estimator == EstimatorKind::Auto || s.estimator_kind() == estimator)
        {
            return Ok(Some(path));
        }
    }
    let start = std::time::Instant::now();
    tracing::info!(
        "building the region store on the ground ({n} regions); the compiler will only load it"
    );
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
    Ok(Some(path))
}

/// The mission's text and where it came from (for error lines). A resumed
/// dynamic-order run's mission.toml is the pair plan; the partial order it came from
/// is in the run directory, and is what the run is planned from again.
fn mission_text(args: &Args, resuming: bool) -> anyhow::Result<(String, String)> {
    let (mut text, origin) = match &args.mission {
        Some(p) => {
            // The size limit before the file is read (see `mission::limits`).
            if let Ok(meta) = std::fs::metadata(p) {
                if meta.is_file() {
                    mission::limits::check_file_size(meta.len(), &p.display().to_string())
                        .map_err(|e| user_error(format!("{e}")))?;
                }
            }
            (
                std::fs::read_to_string(p)
                    .map_err(|e| user_error(format!("cannot read mission {}: {e}", p.display())))?,
                p.display().to_string(),
            )
        }
        None => (
            mission::DEFAULT_MISSION.to_string(),
            mission::DEFAULT_MISSION_ORIGIN.to_string(),
        ),
    };
    if resuming {
        if let Some(p) = args
            .run_dir
            .as_ref()
            .map(|d| d.join(super::partial_order::PARTIAL_FILE))
        {
            if p.is_file() {
                text = std::fs::read_to_string(&p)
                    .with_context(|| format!("reading {}", p.display()))?;
            }
        }
    }
    Ok((text, origin))
}

/// Parse the mission and settle a partially ordered plan: the pair plan with the
/// order chosen on board (`--order dynamic`), or one fixed order chosen here. Refuses
/// a policy the mission cannot run under.
fn plan(args: &Args, text: String, origin: &str) -> anyhow::Result<Planned> {
    let (text, order_fix, partial) =
        match super::partial_order::plan_order(&text, origin, args.order == "dynamic")? {
            Some(run) => (run.text, Some(run.fix), run.partial),
            None => (text, None, None),
        };
    if partial.is_some() && args.policy != "exact" {
        return Err(user_error(rover_compiler::process::ORDER_REGIONS_REFUSED));
    }
    let rm = rover_model::wire::parse(&text, origin).map_err(|e| user_error(format!("{e}")))?;
    let policy = rover_compiler::process::Policy::parse(&args.policy)
        .map_err(|e| user_error(format!("{e:#}")))?;
    super::extensions::check_policy(&rm, policy)?;
    Ok(Planned {
        text,
        rm,
        order_fix,
        partial,
    })
}

/// The options checked before anything is written.
fn check_options(args: &Args) -> anyhow::Result<()> {
    if args.runs == 0 {
        return Err(user_error("--runs must be at least 1"));
    }
    if args.wait == WaitMode::Busy {
        // Never more pollers than cores: a poller that loses its core to another
        // stalls every decision it is on the path of.
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        if cores < rover_transport::BUSY_POLLERS {
            return Err(user_error(format!(
                "--wait busy polls the executive and the controller on a core each, and this machine has {cores}: use --wait spin or block"
            )));
        }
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
    Ok(())
}

/// What a role would refuse at start, refused here with the role's own message
/// before any role starts: a role that refuses its input exits, is restarted, refuses
/// again, and the run ended only on the restart budget with a generic error (a
/// garbage `--store`: 11 compiler failures).
fn check_role_inputs(args: &Args, planned: &Planned, origin: &str) -> anyhow::Result<()> {
    // The executive's plan travels in fixed-size messages.
    mission::limits::check_runnable(&planned.rm.wire, origin)
        .map_err(|e| user_error(format!("{e}")))?;
    let policy = rover_compiler::process::Policy::parse(&args.policy)
        .map_err(|e| user_error(format!("{e:#}")))?;
    if let (Some(p), rover_compiler::process::Policy::Regions { .. }) = (&args.store, policy) {
        // The compiler loads the store for the file's mission (regions mode runs base
        // missions only).
        rover_solver::region::store::RegionStore::load(p, &planned.rm.mission)
            .map_err(|e| user_error(format!("loading the region store {}: {e}", p.display())))?;
    }
    if let Some(p) = &args.scenario {
        rover_sim::scenario::Scenario::load(p, &planned.rm.wire)
            .map_err(|e| user_error(format!("{e}")))?;
    }
    Ok(())
}

fn default_run_dir() -> PathBuf {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    PathBuf::from("runs").join(format!("{}-{}", now.as_secs(), std::process::id()))
}

/// Create the run directory (absolute from here on: the roles get its path).
fn run_files(args: &Args) -> anyhow::Result<RunFiles> {
    let run_dir = args.run_dir.clone().unwrap_or_else(default_run_dir);
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let run_dir = run_dir.canonicalize().unwrap_or(run_dir);
    Ok(RunFiles {
        mission: run_dir.join("mission.toml"),
        partial: run_dir.join(super::partial_order::PARTIAL_FILE),
        run_dir,
    })
}

/// The mission the roles read, and the partial order of a dynamic-order run.
fn write_mission(files: &RunFiles, planned: &Planned) -> anyhow::Result<()> {
    std::fs::write(&files.mission, &planned.text)
        .with_context(|| format!("writing {}", files.mission.display()))?;
    if let Some(p) = &planned.partial {
        std::fs::write(&files.partial, p)
            .with_context(|| format!("writing {}", files.partial.display()))?;
    }
    Ok(())
}

/// The iceoryx2 namespace of this set: unique per `rover up` process and start.
fn namespace() -> String {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    format!(
        "up-{}-{}",
        std::process::id(),
        now.as_millis() % 1_000_000_000
    )
}

fn absolute(p: &Path) -> PathBuf {
    p.canonicalize().unwrap_or_else(|_| p.to_path_buf())
}

/// The four roles' arguments, each rendered by its own `RoleCommandLine`.
fn role_specs(
    args: &Args,
    files: &RunFiles,
    ns: &str,
    partial: bool,
    ground_store: Option<PathBuf>,
    cpu_budget: &std::collections::BTreeMap<String, f64>,
) -> Vec<RoleSpec> {
    let role = RoleArgs {
        mission: Some(files.mission.clone()),
        ns: ns.to_string(),
        run_dir: files.run_dir.clone(),
        wait: args.wait,
        spin_us: args.spin_us,
    };
    // `--wait busy`: only the roles on the decision path poll; the others block. A
    // role under a CPU budget of less than a core blocks whatever `--wait` says: a
    // poller spends its quota waiting, and the kernel then throttles it for the rest
    // of the period just when a request comes (a controller at 0.05 core polling
    // let 164 of 640 decisions fall back past their deadline; blocking, none).
    let role_of = |r: rover_transport::Role| {
        let budgeted = cpu_budget.get(r.name()).is_some_and(|f| *f < 1.0);
        let idle = args.wait == WaitMode::Busy && !rover_transport::polls_in_busy_set(r);
        if budgeted && args.wait != WaitMode::Block {
            tracing::info!(
                "{} runs under a CPU budget of {} core: it blocks instead of polling (--wait {})",
                r.name(),
                cpu_budget[r.name()],
                args.wait
            );
        }
        RoleArgs {
            wait: if budgeted || idle {
                WaitMode::Block
            } else {
                args.wait
            },
            ..role.clone()
        }
    };
    let compiler = rover_compiler::process::Args {
        role: role_of(rover_transport::Role::Compiler),
        policy: args.policy.clone(),
        store: args.store.as_deref().map(absolute).or(ground_store),
        partial_order: partial.then(|| files.partial.clone()),
    };
    let controller = rover_controller::Args {
        role: role_of(rover_transport::Role::Controller),
        ..RoleCommandLine::defaults()
    };
    let sim = rover_sim::Args {
        role: role_of(rover_transport::Role::Sim),
        seed: args.seed,
        speed: args.speed,
        scenario: args.scenario.as_deref().map(absolute),
    };
    let executive = rover_executive::Args {
        role: role_of(rover_transport::Role::Executive),
        runs: args.runs,
        deadline_us: args.deadline_us,
        order_table: partial.then(|| files.run_dir.join(rover_model::order_table::ORDER_TABLE)),
        ..RoleCommandLine::defaults()
    };
    let executive = if args.policy.starts_with("anytime") {
        // Anytime: no decision waits for the exact solve (a stale exact library is
        // answered for by the region library kept beside it). While a region library
        // answers, the executive waits at an activity boundary for the OC re-estimate
        // as in regions mode: a region library is only as good as its region, and
        // under a small budget the start-up region would otherwise answer a whole
        // episode.
        rover_executive::Args {
            plan_sync_ms: 0,
            ..executive
        }
    } else {
        executive
    };
    vec![
        RoleSpec::new("compiler", compiler.to_args()),
        RoleSpec::new("controller", controller.to_args()),
        RoleSpec::new("sim", sim.to_args()),
        RoleSpec::new("executive", executive.to_args()),
    ]
}

/// `RUN_DIR/set.json`: how to reach the running set (`rover uplink`, fault tests)
/// and every role's command line.
fn write_set_json(
    args: &Args,
    files: &RunFiles,
    ns: &str,
    roles: &[RoleSpec],
) -> anyhow::Result<()> {
    let set_json = serde_json::json!({
        "ns": ns,
        "mission": files.mission,
        "runs": args.runs,
        "seed": args.seed,
        "policy": args.policy,
        "cpu_budget": args.cpu_budget,
        "mem_budget": args.mem_budget,
        "args": roles.iter().map(|r| (r.role.to_string(), serde_json::json!(r.args))).collect::<serde_json::Map<_, _>>(),
    });
    std::fs::write(
        files.run_dir.join("set.json"),
        serde_json::to_string_pretty(&set_json)?,
    )
    .context("writing set.json")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `rover up` renders for each role is what that role parses: the command
    /// lines built here go through the roles' own clap parsers and come back equal.
    #[test]
    fn role_command_lines_round_trip() {
        let mut args = Args::default_embedded();
        args.runs = 3;
        args.seed = 42;
        args.speed = 0.25;
        args.spin_us = 9;
        args.deadline_us = 777;
        args.wait = rover_transport::WaitMode::Spin;
        args.policy = "regions:4".into();
        let files = RunFiles {
            run_dir: "/tmp/a run".into(),
            mission: "/tmp/a run/mission.toml".into(),
            partial: "/tmp/a run/partial.toml".into(),
        };
        for partial in [false, true] {
            let roles = role_specs(&args, &files, "up-1-2", partial, None, &Default::default());
            let by = |name: &str| &roles.iter().find(|r| r.role == name).unwrap().args;
            let c = rover_compiler::process::Args::from_args(by("compiler")).unwrap();
            assert_eq!(c.to_args(), *by("compiler"));
            assert_eq!(c.policy, "regions:4");
            assert_eq!(c.partial_order.is_some(), partial);
            let s = rover_sim::Args::from_args(by("sim")).unwrap();
            assert_eq!(s.to_args(), *by("sim"));
            assert_eq!((s.seed, s.speed, s.scenario.clone()), (42, 0.25, None));
            let e = rover_executive::Args::from_args(by("executive")).unwrap();
            assert_eq!(e.to_args(), *by("executive"));
            assert_eq!((e.runs, e.deadline_us), (3, 777));
            assert_eq!(e.order_table.is_some(), partial);
            // The fields `up` does not set keep the role's own defaults.
            let d = rover_executive::Args::defaults();
            assert_eq!((e.resend_ms, e.startup_ms), (d.resend_ms, d.startup_ms));
            let k = rover_controller::Args::from_args(by("controller")).unwrap();
            assert_eq!(k.to_args(), *by("controller"));
            for r in [&c.role, &s.role, &e.role, &k.role] {
                assert_eq!(r.mission.as_deref(), Some(files.mission.as_path()));
                assert_eq!((r.ns.as_str(), r.spin_us), ("up-1-2", 9));
                assert_eq!(r.wait, rover_transport::WaitMode::Spin);
                assert_eq!(r.run_dir, files.run_dir);
            }
        }
    }

    /// `--wait busy` polls only on the decision path, and never in a role under a CPU
    /// budget below a core; a budget of a whole core leaves the mode as it is.
    #[test]
    fn budgeted_and_off_path_roles_block() {
        let mut args = Args::default_embedded();
        args.wait = rover_transport::WaitMode::Busy;
        let files = RunFiles {
            run_dir: "/tmp/r".into(),
            mission: "/tmp/r/mission.toml".into(),
            partial: "/tmp/r/partial.toml".into(),
        };
        let budget: std::collections::BTreeMap<String, f64> = [
            ("controller".to_string(), 0.05),
            ("executive".to_string(), 1.0),
        ]
        .into();
        let waits = |budget: &std::collections::BTreeMap<String, f64>| {
            let roles = role_specs(&args, &files, "up-1-3", false, None, budget);
            let by = |name: &str| &roles.iter().find(|r| r.role == name).unwrap().args;
            [
                rover_compiler::process::Args::from_args(by("compiler"))
                    .unwrap()
                    .role
                    .wait,
                rover_controller::Args::from_args(by("controller"))
                    .unwrap()
                    .role
                    .wait,
                rover_sim::Args::from_args(by("sim")).unwrap().role.wait,
                rover_executive::Args::from_args(by("executive"))
                    .unwrap()
                    .role
                    .wait,
            ]
        };
        use rover_transport::WaitMode::{Block, Busy};
        assert_eq!(waits(&Default::default()), [Block, Busy, Block, Busy]);
        assert_eq!(waits(&budget), [Block, Block, Block, Busy]);
    }

    /// Every role's parsed arguments render back to the same command line and parse
    /// to equal arguments, for values other than the defaults.
    #[test]
    fn role_args_round_trip_non_defaults() {
        let mut e = rover_executive::Args::defaults();
        e.resend_ms = 3;
        e.plan_sync_ms = 4;
        e.region_sync_ms = 5;
        e.startup_ms = 6;
        e.repair_rule = rover_executive::repair::RepairRule::Density;
        e.order_table = Some("t".into());
        assert_eq!(rover_executive::Args::from_args(e.to_args()).unwrap(), e);
        let mut k = rover_controller::Args::defaults();
        k.library = Some("lib.bin".into());
        assert_eq!(rover_controller::Args::from_args(k.to_args()).unwrap(), k);
        let mut s = rover_sim::Args::defaults();
        s.speed = 0.1 + 0.2;
        s.scenario = Some("s.toml".into());
        assert_eq!(rover_sim::Args::from_args(s.to_args()).unwrap(), s);
        let mut c = rover_compiler::process::Args::defaults();
        c.store = Some("r.store".into());
        assert_eq!(
            rover_compiler::process::Args::from_args(c.to_args()).unwrap(),
            c
        );
    }
}
