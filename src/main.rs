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
    /// Hidden fault-test roles and the soak command (src/supervisor/test_roles.rs).
    #[command(flatten)]
    Fault(supervisor::test_roles::FaultCommand),
}

/// `rover solve ...` parsed on its own: the same `solve` arguments without building
/// the other commands' parsers (issue 3: outside programs time the whole `rover solve`
/// process, and building the full command tree was most of its start-up).
#[derive(Parser)]
#[command(name = "rover")]
struct SolveCli {
    #[command(subcommand)]
    command: SolveOnly,
}

#[derive(Subcommand)]
enum SolveOnly {
    Solve(cli::solve::Args),
}

/// `rover solve MISSION [--json]` (in either order), the form outside programs time,
/// read without clap: building even the solve-only parser was ~0.25 ms of a ~1.5 ms
/// process (issue 3). `None` for anything else, which clap then parses: a value
/// starting with `-` (a flag to clap), an empty one (refused by clap), any other flag.
fn plain_solve_args(
    mut args: impl Iterator<Item = std::ffi::OsString>,
) -> Option<cli::solve::Args> {
    if args.next()? != "solve" {
        return None;
    }
    let (mut mission, mut json) = (None, false);
    for a in args {
        if a == "--json" && !json {
            json = true;
        } else if mission.is_none() && !a.is_empty() && !a.as_encoded_bytes().starts_with(b"-") {
            mission = Some(a.into());
        } else {
            return None;
        }
    }
    Some(cli::solve::Args {
        mission: mission?,
        json,
        keep_all_values: false,
        dense_policy: false,
    })
}

/// Errors capture no backtrace unless `RUST_LIB_BACKTRACE` asks for one. With
/// `RUST_BACKTRACE=1`, anyhow captured a backtrace with every error, and rover never
/// prints one: errors print as their chain of causes (`cli::exit`, logs with `{e:#}`).
/// In the statically linked executable the first capture also sorts the unwinder's
/// table of every function's frame (crtbeginT registers it): an error exit took 6.7 ms
/// instead of 0.9 ms. Panics still print theirs (`RUST_BACKTRACE`); set for this
/// process, the variable also reaches the roles `rover up` spawns.
fn quiet_error_backtraces() {
    if std::env::var_os("RUST_LIB_BACKTRACE").is_none() {
        // No other thread exists yet, so nothing reads the environment meanwhile.
        std::env::set_var("RUST_LIB_BACKTRACE", "0");
    }
}

fn main() -> ExitCode {
    quiet_error_backtraces();
    if let Some(a) = plain_solve_args(std::env::args_os().skip(1)) {
        return cli::exit(cli::solve::run(a));
    }
    // Only a successful parse takes this route; help, version and every argument
    // error go through the full parser below, so their output does not change.
    if std::env::args_os().nth(1).is_some_and(|a| a == "solve") {
        if let Ok(SolveCli {
            command: SolveOnly::Solve(a),
        }) = SolveCli::try_parse()
        {
            return cli::exit(cli::solve::run(a));
        }
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 1 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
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
        Some(Command::Report(a)) => cli::report::run(a),
        Some(Command::Export(a)) => cli::export::run(a),
        Some(Command::Logs(a)) => cli::logs::run(a),
        Some(Command::Top(a)) => cli::top::run(a),
        Some(Command::Bench(c)) => cli::bench::run(c),
        Some(Command::Executive(a)) => cli::role("executive", || rover_executive::run(a)),
        Some(Command::Controller(a)) => cli::role("controller", || rover_controller::run(a)),
        Some(Command::Sim(a)) => cli::role("sim", || rover_sim::run(a)),
        Some(Command::Compiler(a)) => cli::role("compiler", || rover_compiler::process::run(a)),
        Some(Command::Fault(c)) => supervisor::test_roles::run(c),
    };
    cli::exit(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The clap-free route accepts only what clap parses to the same arguments.
    #[test]
    fn plain_solve_args_match_clap() {
        let cases: &[&[&str]] = &[
            &["solve", "m.toml", "--json"],
            &["solve", "--json", "m.toml"],
            &["solve", "m.toml"],
            &["solve", "dir/with space.toml", "--json"],
            &["solve"],
            &["solve", "--json"],
            &["solve", "m.toml", "--json", "--json"],
            &["solve", "a.toml", "b.toml"],
            &["solve", "-"],
            &["solve", ""],
            &["solve", "m.toml", "--dense-policy"],
            &["solve", "m.toml", "--json=true"],
            &["solve", "--", "m.toml"],
            &["check", "m.toml"],
            &[],
        ];
        for case in cases {
            let plain = plain_solve_args(case.iter().map(|a| a.into()));
            let clap =
                SolveCli::try_parse_from(std::iter::once("rover").chain(case.iter().copied()));
            if let Some(p) = plain {
                let Ok(SolveCli {
                    command: SolveOnly::Solve(c),
                }) = clap
                else {
                    panic!("{case:?}: clap refuses what the plain route accepts");
                };
                assert_eq!(
                    (&p.mission, p.json, p.keep_all_values, p.dense_policy),
                    (&c.mission, c.json, c.keep_all_values, c.dense_policy),
                    "{case:?}"
                );
            }
        }
        // The timed form does take the plain route.
        assert!(plain_solve_args(["solve", "m.toml", "--json"].iter().map(|a| a.into())).is_some());
    }
}
