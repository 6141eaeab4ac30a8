//! The base controllers compared by exact evaluation (docs/regions.md): each one is a
//! [`Controller`] that owns its policy tables (so it can be boxed and outlive the
//! solution it was built from).
//!
//! | name | policy of plan position `i` |
//! | --- | --- |
//! | `optimal` | the plan solution's table (Theorem 2) |
//! | `oc-exact` | the OC-policy built from the exact OC for the actual `r_start` (Theorem 3) |
//! | `myopic` | the activity optimised alone (OC = 0) |
//! | `greedy` | the admissible module of highest expected output quality |
//! | `open-loop` | one module per level fixed ahead of time so the plan's worst case fits |

mod greedy;
mod myopic;
mod oc_exact;
mod open_loop;
mod optimal;

pub use crate::evaluate::Controller;
pub use greedy::Greedy;
pub use myopic::Myopic;
pub use oc_exact::OcExact;
pub use open_loop::OpenLoop;
pub use optimal::Optimal;

use rover_model::{Grid, Mission};

use crate::solve::PlanSolution;

/// Names of the base controllers, in the order of the comparison table.
pub const BASE_NAMES: [&str; 5] = ["optimal", "oc-exact", "myopic", "greedy", "open-loop"];

/// Build a base controller by name; `None` if the name is not a base controller.
pub fn base_controller(
    name: &str,
    mission: &Mission,
    grid: &Grid,
    plan: &PlanSolution,
) -> Option<Box<dyn Controller>> {
    Some(match name {
        "optimal" => Box::new(Optimal::new(plan)),
        "oc-exact" => Box::new(OcExact::new(mission, grid, plan)),
        "myopic" => Box::new(Myopic::new(mission, grid)),
        "greedy" => Box::new(Greedy::new(mission, grid)),
        "open-loop" => Box::new(OpenLoop::new(mission, grid)),
        _ => return None,
    })
}

/// Bytes of a set of tables.
fn table_bytes<'a>(tables: impl IntoIterator<Item = &'a crate::solve::PolicyTable>) -> usize {
    tables.into_iter().map(|t| t.bytes()).sum()
}
