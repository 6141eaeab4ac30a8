//! `rover up`: the process set through a mission, N times (docs/architecture.md, docs/cli.md).
//!
//! Starts the four roles under the supervisor (each `rover <role> ...`, its log in
//! `RUN_DIR/logs/<role>.log`), waits until they are connected, lets the executive run
//! the mission `--runs` times (a fresh episode each, same processes), stops the set and
//! prints the summary, computed from the executive's journal (`RUN_DIR/journal`), also
//! written to `RUN_DIR/summary.json`.
//!
//! `--resume RUN_DIR` continues an interrupted run (a killed `rover up`, a power cut)
//! from its journal, with the options recorded in `RUN_DIR/run.json` at its start.

mod cpu;
mod extensions;
mod lock;
mod monitor;
mod options;
mod partial_order;
mod repairs;
mod report;
mod setup;
mod summary;

use std::path::PathBuf;
use std::process::ExitCode;

use rover_transport::WaitMode;

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Mission file (TOML); the embedded default mission when absent.
    pub mission: Option<PathBuf>,
    /// Episodes to run (fresh resources and plan each, same processes).
    #[arg(long, default_value_t = 1)]
    pub runs: u64,
    /// Seed of the simulator's truth model.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// `exact`, `regions:N[:ESTIMATOR]` or `anytime[:N[:ESTIMATOR]]` (regions first,
    /// exact policies as soon as the compiler has solved them).
    #[arg(long, default_value = "exact")]
    pub policy: String,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Run directory (default runs/<timestamp>-<pid>).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Scenario file for the sim (perturbations, failures).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Sim speed relative to real time; 0 = as fast as possible.
    #[arg(long, default_value_t = 0.0)]
    pub speed: f64,
    /// Waiting strategy: block (futex wait); busy (the executive and the controller
    /// poll for --spin-us, then block; the others block); spin (every role polls for
    /// --spin-us, then blocks).
    #[arg(long, default_value = "block")]
    pub wait: WaitMode,
    /// Spin budget of `--wait spin`, microseconds.
    #[arg(long, default_value_t = 50)]
    pub spin_us: u64,
    /// Decision deadline of the executive, microseconds (at least 1: with 0 every
    /// decision would fall back).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    pub deadline_us: u64,
    /// Region store built by `rover compile` (regions mode).
    #[arg(long)]
    pub store: Option<PathBuf>,
    /// A partially ordered plan: `dynamic` chooses the next ready entry on
    /// board after every activity from the compiler's order table; `fixed` runs the
    /// best fixed order chosen at start.
    #[arg(long, default_value = "dynamic", value_parser = ["dynamic", "fixed"])]
    pub order: String,
    /// Regions and anytime modes without `--store`: let the compiler process train the
    /// region store on board (seconds of CPU and about a gigabyte of memory on the
    /// default mission) instead of building it here, on the ground, before the set
    /// starts.
    #[arg(long)]
    pub train_on_board: bool,
    /// Kernel CPU limits, fractions of one core per role: `compiler=0.02,sim=0.5`
    /// (cgroup v2 `cpu.max` where usable, else v1 CFS quota).
    #[arg(long, value_name = "ROLE=FRACTION,...")]
    pub cpu_budget: Option<String>,
    /// Kernel memory limits in MB per role: `compiler=200` (cgroup v2 `memory.max`
    /// where usable, else v1 `memory.limit_in_bytes`).
    #[arg(long, value_name = "ROLE=MB,...")]
    pub mem_budget: Option<String>,
    /// Give up (exit 2) if the runs are not complete after this many seconds (at
    /// least 1).
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..))]
    pub timeout_s: u64,
    /// Continue the mission of an interrupted run from its journal, with the run's
    /// original mission, seed and options (stored in RUN_DIR/run.json at its start).
    /// A MISSION given too must be the run's.
    #[arg(
        long,
        value_name = "RUN_DIR",
        conflicts_with_all = ["run_dir", "runs", "seed", "policy", "scenario", "speed", "wait", "spin_us", "deadline_us", "store", "order", "cpu_budget", "mem_budget"]
    )]
    pub resume: Option<PathBuf>,
}

impl Args {
    pub fn default_embedded() -> Args {
        Args {
            mission: None,
            runs: 1,
            seed: 1,
            policy: "exact".into(),
            json: false,
            run_dir: None,
            scenario: None,
            speed: 0.0,
            wait: WaitMode::Block,
            spin_us: 50,
            deadline_us: 1000,
            store: None,
            order: "dynamic".into(),
            cpu_budget: None,
            mem_budget: None,
            train_on_board: false,
            timeout_s: 600,
            resume: None,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    crate::logging::init("up");
    // A run still going is refused before anything reads or writes its directory.
    let _lock = match args.resume.as_deref().or(args.run_dir.as_deref()) {
        Some(d) if d.join(rover_executive::JOURNAL).is_file() => Some(lock::acquire(d)?),
        _ => None,
    };
    let (args, resume) = options::resolve(args)?;
    let set = setup::prepare(&args, resume)?;
    let _lock = match _lock {
        Some(l) => l,
        None => lock::acquire(&set.run_dir)?,
    };
    let outcome = monitor::run_set(&args, &set)?;
    if let Some(f) = &outcome.failure {
        // What was done before the end still goes into the summary, with the role
        // that ended the run; the exit message names it too.
        match summary::build(&args, &set, &outcome) {
            Ok(s) => {
                if let Err(e) = report::write_and_print(&args, &set, &s) {
                    tracing::warn!("cannot write the summary: {e:#}");
                }
            }
            Err(e) => tracing::warn!("cannot build the summary: {e:#}"),
        }
        anyhow::bail!("{}; see {}/logs", f.message(), set.run_dir.display());
    }
    let summary = summary::build(&args, &set, &outcome)?;
    report::write_and_print(&args, &set, &summary)?;
    Ok(if outcome.interrupted {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}
