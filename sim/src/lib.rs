//! The sim process: the rover hardware (clock, battery, storage)
//! and the truth model. It executes each command id at most once: the outcome of
//! every executed command is journaled, and a repeat (the executive re-sending a
//! command in flight) is answered with the recorded outcome, also after a restart.

pub mod renewal;
mod run;
pub mod scenario;

pub use run::Executed;

/// The sim's journal of executed commands, in the run directory.
pub const SIM_JOURNAL: &str = "sim.journal";
pub mod truth;

use std::path::PathBuf;

use rover_transport::{push_flag, push_path, RoleArgs, RoleCommandLine};

/// Command line of the `sim` role (spawned by `rover up`).
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct Args {
    #[command(flatten)]
    pub role: RoleArgs,
    /// Seed of the truth model (a scenario file's `seed` overrides it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Speed relative to real time (1 = real time); 0 = as fast as possible.
    #[arg(long, default_value_t = 0.0)]
    pub speed: f64,
    /// Scenario file perturbing the truth model (see `scenario`).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
}

impl RoleCommandLine for Args {
    fn to_args(&self) -> Vec<String> {
        let mut v = self.role.to_args();
        push_flag(&mut v, "--seed", self.seed);
        // `f64`'s `Display` is the shortest text that parses back to the same value.
        push_flag(&mut v, "--speed", self.speed);
        push_path(&mut v, "--scenario", &self.scenario);
        v
    }
}

/// Entry point of the role.
pub fn run(args: Args) -> anyhow::Result<()> {
    run::run(args)
}
