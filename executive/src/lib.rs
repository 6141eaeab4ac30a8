//! The executive process: walks the plan, asks the controller for
//! each module (never waiting past a deadline), commands the sim, applies outcomes,
//! tracks the resources actually left (never negative), journals every step and
//! publishes progress; takes plan updates between activities. A restarted executive
//! resumes from its journal: no step lost, none executed twice.

pub mod accounting;
mod admit;
mod decide;
pub mod record;
pub mod repair;
mod replay;
mod run;
pub mod state;

use rover_transport::{push_flag, push_path, RoleArgs, RoleCommandLine};

/// Command line of the `executive` role (spawned by `rover up`).
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct Args {
    #[command(flatten)]
    pub role: RoleArgs,
    /// Episodes to run (fresh resources and plan each).
    #[arg(long, default_value_t = 1)]
    pub runs: u64,
    /// Longest wait for a decision, microseconds of wall time; past it the executive
    /// decides from its fallback.
    #[arg(long, default_value_t = 1000)]
    pub deadline_us: u64,
    /// Re-send a command in flight after this many milliseconds without an outcome.
    #[arg(long, default_value_t = 100)]
    pub resend_ms: u64,
    /// Exact mode: longest wait after a plan change for the library of the new plan.
    #[arg(long, default_value_t = 10_000)]
    pub plan_sync_ms: u64,
    /// Regions mode: longest wait at an activity boundary for the compiler's OC
    /// re-estimate (and the library of the new region).
    #[arg(long, default_value_t = 2000)]
    pub region_sync_ms: u64,
    /// Longest wait at start-up for the controller to serve a library (a regions-mode
    /// compiler may first build its region store).
    #[arg(long, default_value_t = 600_000)]
    pub startup_ms: u64,
    /// A partially ordered plan: the order table the compiler writes; the
    /// mission's plan is then its pair plan, and the next entry is chosen on board.
    #[arg(long)]
    pub order_table: Option<std::path::PathBuf>,
    /// Plan repair: rank and drop the remaining activities by their value
    /// curves (default) or by descriptor value per resource (the first rule, kept for
    /// comparison).
    #[arg(long, value_enum, default_value_t = repair::RepairRule::Curves)]
    pub repair_rule: repair::RepairRule,
}

impl RoleCommandLine for Args {
    fn to_args(&self) -> Vec<String> {
        let mut v = self.role.to_args();
        push_flag(&mut v, "--runs", self.runs);
        push_flag(&mut v, "--deadline-us", self.deadline_us);
        push_flag(&mut v, "--resend-ms", self.resend_ms);
        push_flag(&mut v, "--plan-sync-ms", self.plan_sync_ms);
        push_flag(&mut v, "--region-sync-ms", self.region_sync_ms);
        push_flag(&mut v, "--startup-ms", self.startup_ms);
        push_path(&mut v, "--order-table", &self.order_table);
        let rule = clap::ValueEnum::to_possible_value(&self.repair_rule)
            .expect("no repair rule is hidden");
        push_flag(&mut v, "--repair-rule", rule.get_name());
        v
    }
}

/// Journal file in the run directory.
pub const JOURNAL: &str = "journal";

/// Entry point of the role.
pub fn run(args: Args) -> anyhow::Result<()> {
    run::run(args)
}
