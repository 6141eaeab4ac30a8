//! The compiler process: follows the executive's progress,
//! re-estimates the OC after each activity and each plan change, and when the region
//! changes publishes the library for the new region into shared memory (history 1, so
//! a late or restarted controller receives it too). In `--policy exact` mode it
//! publishes the exact OC-policies of the plan in force instead, again after each plan
//! change. Every published library is also saved to the library store on disk.

mod anytime;
mod exact;
pub mod exact_extended;
mod memory;
mod order;
mod policy;
mod publish;
mod regions;
mod run;
mod serving;
mod solve_group;

pub use order::REGIONS_REFUSED as ORDER_REGIONS_REFUSED;
pub use policy::{Policy, ANYTIME_REGIONS};

use std::path::PathBuf;

use rover_transport::{push_flag, push_path, RoleArgs, RoleCommandLine};

/// Command line of the `compiler` role (spawned by `rover up`).
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct Args {
    #[command(flatten)]
    pub role: RoleArgs,
    /// `exact`, `regions:N[:ESTIMATOR]` or `anytime[:N[:ESTIMATOR]]`.
    #[arg(long, default_value = "exact")]
    pub policy: String,
    /// Region store built by `rover compile` (regions mode); built and saved in the
    /// run directory when absent.
    #[arg(long)]
    pub store: Option<PathBuf>,
    /// A partially ordered plan: the original mission file. The mission
    /// is then its pair plan; the compiler writes the order table to the run
    /// directory and publishes the pairs' policies (`process/order.rs`).
    #[arg(long)]
    pub partial_order: Option<PathBuf>,
}

impl RoleCommandLine for Args {
    fn to_args(&self) -> Vec<String> {
        let mut v = self.role.to_args();
        push_flag(&mut v, "--policy", &self.policy);
        push_path(&mut v, "--store", &self.store);
        push_path(&mut v, "--partial-order", &self.partial_order);
        v
    }
}

/// Entry point of the role.
pub fn run(args: Args) -> anyhow::Result<()> {
    run::run(args)
}

/// Where a regions-mode compiler keeps the region store it built (so a restarted
/// compiler, and `rover up`'s expected value, reuse it).
pub fn region_store_path(run_dir: &std::path::Path) -> PathBuf {
    run_dir.join("regions.store")
}
