//! The validated mission model (docs/mission-format.md, normative).
//!
//! A [`Mission`] is only ever built by the mission-file loader after every rule of
//! docs/mission-format.md has been checked, so code downstream (compiler, controller,
//! executive, sim) may index freely: every module index, quality index and activity
//! reference in a `Mission` is in range, and every descriptor sums to 1.
//!
//! Module numbering: within a level, module index 0 is the implicit `skip` module
//! (uses nothing, outputs quality 0); the modules declared in the file are numbered
//! 1.. in file order. Policy tables store these indices in one byte.

use serde::{Deserialize, Serialize};

/// Index of the implicit skip module in every level.
pub const SKIP: u8 = 0;
/// At most this many resources (docs/mission-format.md).
pub const MAX_RESOURCES: usize = 4;
/// At most this many quality levels (docs/mission-format.md).
pub const MAX_QUALITY_LEVELS: usize = 256;
/// Declared modules per level, so that skip + modules fit in a `u8`.
pub const MAX_MODULES_PER_LEVEL: usize = 255;

/// A whole mission: the model plus the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    pub name: String,
    /// Number of discrete quality levels `Q`; quality index `k` means `k/(Q-1)`.
    pub quality_levels: usize,
    pub resources: Vec<Resource>,
    /// Activity types (each one a PRU), in file order.
    pub activities: Vec<ActivityType>,
    /// The plan; each entry references an activity type by index. Totally ordered
    /// (file order) unless the extensions give it a partial order.
    pub plan: Vec<PlanEntry>,
    /// The extension keys the file uses (renewable resources, abort, retries, task
    /// graphs, a partially ordered plan: docs/mission-format.md, extensions); `None`
    /// for a file that uses none, which then means exactly the base model.
    pub extensions: Option<Extensions>,
}

/// One resource (time, energy, storage, ...).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Resource {
    pub name: String,
    pub unit: String,
    /// The allocation r0 in base units.
    pub initial: u64,
    /// The coarse unit the compiler works in (>= 1).
    pub step: u64,
}

/// An activity type: a progressive processing unit (PRU).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActivityType {
    pub name: String,
    /// `U(q)` for each quality index, length `quality_levels`.
    pub reward: Vec<f64>,
    pub levels: Vec<Level>,
}

/// A processing level: alternative modules (skip is implicit, index 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Level {
    pub name: String,
    /// Declared modules; module index `j` (1-based) is `modules[j - 1]`.
    pub modules: Vec<Module>,
}

/// A module and its descriptor `P((q', Δr) | q)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Module {
    pub name: String,
    pub outcomes: Vec<Outcome>,
}

/// One outcome row of a descriptor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Input qualities this row applies to (inclusive); all of `0..Q` when the file
    /// gives no `from`.
    pub from: QualityRange,
    /// Output quality index.
    pub q: usize,
    pub p: f64,
    /// Consumption of each resource in base units, in resource order (one amount per
    /// resource, held inline: see `usage.rs`).
    pub use_: Use,
}

/// An inclusive range of input quality indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QualityRange {
    pub lo: usize,
    pub hi: usize,
}

impl QualityRange {
    pub fn contains(&self, q: usize) -> bool {
        self.lo <= q && q <= self.hi
    }
}

/// One step of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanEntry {
    /// Index into [`Mission::activities`].
    pub activity: usize,
    pub weight: f64,
}

impl Module {
    /// The outcome rows that apply to input quality `q`.
    pub fn outcomes_from(&self, q: usize) -> impl Iterator<Item = &Outcome> {
        self.outcomes.iter().filter(move |o| o.from.contains(q))
    }
}

impl Level {
    /// Number of modules including skip.
    pub fn module_count(&self) -> usize {
        self.modules.len() + 1
    }

    /// Display name of module index `j` (0 = skip).
    pub fn module_name(&self, j: usize) -> &str {
        if j == 0 {
            "skip"
        } else {
            &self.modules[j - 1].name
        }
    }
}

impl Mission {
    /// Allocation r0 of every resource in base units.
    pub fn initial(&self) -> Vec<u64> {
        self.resources.iter().map(|r| r.initial).collect()
    }

    /// Does the mission use any extension? (`false`: the base model, whose
    /// specialised solver and per-position policies apply.)
    pub fn is_extended(&self) -> bool {
        self.extensions.is_some()
    }

    /// The extension data, the neutral one ([`Extensions::none`]) for a base mission.
    pub fn extensions(&self) -> std::borrow::Cow<'_, Extensions> {
        match &self.extensions {
            Some(e) => std::borrow::Cow::Borrowed(e),
            None => std::borrow::Cow::Owned(Extensions::none(self)),
        }
    }

    /// The same mission with `extensions` attached (`None` when they are neutral, so a
    /// mission that uses none is always a base mission).
    pub fn with_extensions(mut self, extensions: Extensions) -> Mission {
        self.extensions = (!extensions.is_none()).then_some(extensions);
        self
    }

    /// The base model and the extension data (the neutral one for a base mission)
    /// apart: the form the extended solver's functions take.
    pub fn into_parts(mut self) -> (Mission, Extensions) {
        let ext = match self.extensions.take() {
            Some(e) => e,
            None => Extensions::none(&self),
        };
        (self, ext)
    }

    /// The base model alone: the same mission without its extensions.
    pub fn base(&self) -> Mission {
        Mission {
            extensions: None,
            ..self.clone()
        }
    }
}

mod descriptor;
mod error;
pub(crate) mod extension_keys;
pub mod extensions;
pub mod factored;
mod hash;
pub mod limits;
pub(crate) mod parse;
pub mod partial_order;
mod plan;
pub(crate) mod reader;
mod source;
pub mod task_graph;
mod usage;
pub mod validate;

pub use error::{MissionError, Problem};
pub use extensions::{Extensions, LevelExt, MAX_RETRIES};
pub use factored::{ConsumptionRow, Factored, QualityRow};
pub use parse::{load, parse_str};
pub use partial_order::{PlanOrder, MAX_PARTIAL_PLAN};
pub use plan::plan_from_str;
pub use task_graph::{Choices, GraphStates, Join, TaskGraph, MAX_GRAPH_LEVELS};
pub use usage::{TooManyAmounts, Use};

/// The mission embedded in the binary (`missions/sol-default.toml`), run by
/// `cargo run --release` / `rover up` without arguments.
pub const DEFAULT_MISSION: &str = include_str!("../../../missions/sol-default.toml");

/// Origin used in error messages for [`DEFAULT_MISSION`].
pub const DEFAULT_MISSION_ORIGIN: &str = "missions/sol-default.toml (embedded)";

/// The embedded default mission, parsed. It is validated by this crate's tests, so
/// failing here is a build defect, not a user error.
pub fn default_mission() -> Mission {
    match parse_str(DEFAULT_MISSION, DEFAULT_MISSION_ORIGIN) {
        Ok(m) => m,
        Err(e) => panic!("the embedded default mission is invalid (a build defect):\n{e}"),
    }
}
