//! `rover`: the user's entry point and the multi-call binary of the process set.
//!
//! `rover up` is the supervisor; it spawns this same executable once per role
//! (`rover executive ...`, `rover controller ...`, `rover sim ...`, `rover compiler ...`)
//! so that one build yields the whole process set.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench;
mod cli;
mod logging;
mod observe;
mod oneshot;
mod progress;
mod report;
mod supervisor;
#[cfg(test_hooks)]
mod test_roles;

/// On-board reactive resource controller for planetary rovers.
///
/// Each activity of the day's plan is a progressive processing unit (PRU): levels of
/// alternative modules that trade time, energy and storage for quality. `rover`
/// compiles optimal policies (finite-horizon MDP, backward induction), folds the rest
/// of the plan in through an opportunity cost of resources, and runs the on-board
/// process set (executive, controller, sim, compiler) over iceoryx2 shared memory.
///
/// Exit status: 0 success, 1 user error (bad file, bad flag), 2 runtime failure.
#[derive(Parser)]
#[command(name = "rover", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a mission file; exit 1 with every error found.
    Check(cli::check::Args),
    /// Compile the optimal policy of a mission and print its value.
    Solve(cli::solve::Args),
    /// Exact expected value of a controller on a mission.
    Evaluate(cli::evaluate::Args),
    /// Build a region policy library for a mission and write it to a file.
    Compile(cli::compile::Args),
    /// Run the process set through the mission (the supervisor).
    Up(cli::up::Args),
    /// Send a plan update to a running process set.
    Uplink(cli::uplink::Args),
    /// Inspect a run's journal: records by kind, episodes, steps, duplicates, the
    /// last good offset.
    Journal(cli::journal::Args),
    /// A self-contained HTML page of a run (plots), from its run directory.
    Report(cli::report::Args),
    /// The run as an MCAP recording (Foxglove, PlotJuggler).
    Export(cli::export::Args),
    /// The per-role logs of a run merged in time order.
    Logs(cli::logs::Args),
    /// Live view of a running process set.
    Top(cli::top::Args),
    /// Benchmarks: `rover bench compile`, `rover bench latency`, `rover bench regions`.
    #[command(subcommand)]
    Bench(cli::bench::Command),
    /// Role: the plan executive (spawned by `rover up`).
    Executive(rover_executive::Args),
    /// Role: the reactive controller (spawned by `rover up`).
    Controller(rover_controller::Args),
    /// Role: the hardware simulator (spawned by `rover up`).
    Sim(rover_sim::Args),
    /// Role: the policy compiler process (spawned by `rover up`).
    Compiler(rover_compiler::process::Args),
    /// Soak test: random SIGKILLs into repeated `rover up` runs for minutes.
    Soak(supervisor::soak::Args),
    /// The fault tests' roles (test build only: `src/test_roles/`).
    #[cfg(test_hooks)]
    #[command(flatten)]
    Fault(test_roles::FaultCommand),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 1 } else { 0 };
            // Help or an error that cannot be written: a runtime failure (exit 2).
            let printed = e.print().and_then(|()| {
                use std::io::Write;
                std::io::stdout().flush()
            });
            return match printed {
                Ok(()) => ExitCode::from(code),
                Err(_) => ExitCode::from(2),
            };
        }
    };
    let result = match cli.command {
        // `cargo run --release` with no arguments: the process set on the embedded mission.
        None => cli::up::run(cli::up::Args::default_embedded()),
        Some(Command::Check(a)) => cli::check::run(a),
        Some(Command::Solve(a)) => cli::solve::run(a),
        Some(Command::Evaluate(a)) => cli::evaluate::run(a),
        Some(Command::Compile(a)) => cli::compile::run(a),
        Some(Command::Up(a)) => cli::up::run(a),
        Some(Command::Uplink(a)) => cli::uplink::run(a),
        Some(Command::Journal(a)) => cli::journal::run(a),
        Some(Command::Report(a)) => cli::report::run(a),
        Some(Command::Export(a)) => cli::export::run(a),
        Some(Command::Logs(a)) => cli::logs::run(a),
        Some(Command::Top(a)) => cli::top::run(a),
        Some(Command::Bench(c)) => cli::bench::run(c),
        Some(Command::Executive(a)) => cli::role("executive", || rover_executive::run(a)),
        Some(Command::Controller(a)) => cli::role("controller", || rover_controller::run(a)),
        Some(Command::Sim(a)) => cli::role("sim", || rover_sim::run(a)),
        Some(Command::Compiler(a)) => cli::role("compiler", || rover_compiler::process::run(a)),
        Some(Command::Soak(a)) => supervisor::soak::run(a),
        #[cfg(test_hooks)]
        Some(Command::Fault(c)) => test_roles::run(c),
    };
    cli::exit(result)
}
