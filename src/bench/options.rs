//! What one `rover bench latency` run measures (its command line, resolved). Shared by
//! the suite and the parts it runs (refresh, plan step).

use std::path::PathBuf;

use super::harness::Plan;
use super::wait::WaitMode;

pub struct Options {
    pub plan: Plan,
    /// The plan of the run under load; None skips it.
    pub loaded: Option<Plan>,
    pub quick: bool,
    pub out: PathBuf,
    /// Waiting modes to measure (all three unless the user narrowed it).
    pub modes: Vec<WaitMode>,
    /// Skip refresh and plan step.
    pub round_trips_only: bool,
    /// Only the library refresh (development of the refresh path).
    pub refresh_only: bool,
}
