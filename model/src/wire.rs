//! How the process set carries an extended mission over the unchanged wire
//! protocol and library format: every role derives the same **wire mission** from the
//! file, a base-shaped [`Mission`] that the messages, the controller and the library
//! are checked against, while the executive, the sim and the compiler also keep the
//! real mission and its [`Extensions`] for the semantics.
//!
//! The wire mission of `(mission, ext)`:
//! - each resource's `initial` is its `capacity` (so every amount a renewal can reach
//!   passes the messages' range checks, and `Grid::new(wire)` is exactly the extended
//!   grid `0..=floor(capacity/step)` of `rover_solver::extended`);
//! - each level with `retries = K` becomes `K + 1` consecutive copies ("rows"), one
//!   per attempt, so `row = row_of(activity, level) + attempt` is the table row of
//!   `rover_solver::extended::ExtPolicy` and the controller serves attempts as levels;
//! - a **task-graph** activity (`after` / `after_any`): its decision state is the
//!   reachable **frontier state** `s` ([`GraphStates`], numbered breadth first from
//!   "nothing finished", the same numbering as the solver's) and r. The frontier holds
//!   the qualities, so `s` is spread over the two table indices a decision key has:
//!   wire row `s / Q` and quality `s % Q` ([`WireGraph::key`]), and the activity has
//!   `ceil(S / Q)` wire rows: the library holds one byte per (frontier, r), as the
//!   solver's policy does. Every row's "modules" are the graph's **choices**
//!   ([`Choices`]: module `c = 1 + offset[l] + j` is module `j` of level `l`, `j = 0` a
//!   placeholder for skipping `l`, with one zero-cost quality-0 row), so the controller
//!   serves `(position, row, q, r) -> choice` like any table lookup, and the sim draws
//!   a commanded choice from a copy of the real module's descriptor;
//! - its hash mixes `wire.model_hash()` with the extension data the shape does not
//!   show (`abort`, `renew`, which resources are renewable, the task graphs), so a
//!   library or journal of another extended model is refused.
//!
//! A partially ordered plan never reaches the roles: `rover up` fixes one legal order
//! at start and writes the mission with that plan ([`fixed_order_text`]) to the run
//! directory, which every role loads (a partially ordered plan of task-graph
//! activities is refused).
//!
//! A base file (no extension key) gives `wire == mission` and its usual model hash,
//! so nothing changes for base missions.

use std::path::Path;

use crate::library::layout::MAX_LEVELS;
use crate::mission::{self, Level, Mission, MissionError, Module, Outcome, Problem, QualityRange};
use crate::mission::{Choices, Extensions, GraphStates, Join};

/// The extensions the process set runs; other keys are refused with a clear error.
pub const SUPPORTED: [&str; 5] = [
    "renewable",
    "abort",
    "retries",
    "unbounded-retries",
    "task-graph",
];

/// A task-graph activity as the process set runs it.
#[derive(Debug, Clone, PartialEq)]
pub struct WireGraph {
    /// Its frontier states: wire row `s` is state `s`.
    pub states: GraphStates,
    /// How a (level, module) decision is one module byte.
    pub choices: Choices,
}

impl WireGraph {
    /// The decision key `(wire row, quality)` of frontier state `s`.
    pub fn key(&self, s: usize) -> (usize, usize) {
        let nq = self.states.nq().max(1);
        (s / nq, s % nq)
    }

    /// The frontier state of decision key `(row, q)` (may be past the last state:
    /// padding of the last row).
    pub fn state_of(&self, row: usize, q: usize) -> usize {
        row * self.states.nq().max(1) + q
    }

    /// Wire rows of the activity: `ceil(S / Q)`.
    pub fn rows(&self) -> usize {
        self.states.len().div_ceil(self.states.nq().max(1))
    }

    /// Outcome rows the activity's wire rows hold (they all list every choice).
    fn wire_outcomes(&self, levels: &[Level]) -> usize {
        let per_row: usize = levels
            .iter()
            .flat_map(|l| &l.modules)
            .map(|m| m.outcomes.len())
            .sum::<usize>()
            + levels.len();
        per_row.saturating_mul(self.rows())
    }

    fn new(mission: &Mission, ext: &Extensions, a: usize) -> Option<WireGraph> {
        let g = ext.graphs.get(a)?.as_ref()?;
        let act = mission.activities.get(a)?;
        Some(WireGraph {
            states: GraphStates::new(g, mission.quality_levels),
            choices: Choices::new(act.levels.iter().map(Level::module_count).collect()),
        })
    }
}

/// A mission as a process role loads it.
#[derive(Debug, Clone)]
pub struct RoleMission {
    /// The mission as the file says (real `initial`, its extensions included).
    pub mission: Mission,
    /// The mission's extensions, the neutral ones for a base mission, materialised
    /// once so that the roles index them per step without a branch or an allocation.
    pub ext: Extensions,
    /// What messages and libraries are checked against (see the module doc).
    pub wire: Mission,
    /// Hash every message and library carries.
    pub hash: u64,
    /// Per activity type, its task graph on the wire (`None`: a sequence of levels).
    pub graphs: Vec<Option<WireGraph>>,
}

impl RoleMission {
    /// True when the file uses any extension key.
    pub fn extended(&self) -> bool {
        self.mission.is_extended()
    }

    /// The task graph of activity type `activity`, if it is one.
    pub fn graph(&self, activity: usize) -> Option<&WireGraph> {
        self.graphs.get(activity).and_then(Option::as_ref)
    }

    /// Wire row of `(activity, level, attempt)` (see [`row_of`]); not for a task-graph
    /// activity, whose rows are its frontier states.
    pub fn row(&self, activity: usize, level: usize, attempt: usize) -> usize {
        // An unbounded level is stationary: one row serves every attempt.
        let rows = self
            .ext
            .activities
            .get(activity)
            .and_then(|a| a.get(level))
            .map_or(0, |l| l.retries as usize);
        row_of(&self.ext, activity, level) + attempt.min(rows)
    }

    /// Real `(level, attempt)` of wire row `row` of `activity` (`None` out of range,
    /// and for a task-graph activity: see [`RoleMission::graph`]).
    pub fn level_of_row(&self, activity: usize, row: usize) -> Option<(usize, usize)> {
        if self.graph(activity).is_some() {
            return None;
        }
        let levels = self.ext.activities.get(activity)?;
        let mut first = 0;
        for (l, le) in levels.iter().enumerate() {
            let n = le.retries as usize + 1;
            if row < first + n {
                return Some((l, row - first));
            }
            first += n;
        }
        None
    }
}

/// First wire row of `level` of `activity`: the rows of the levels before it.
pub fn row_of(ext: &Extensions, activity: usize, level: usize) -> usize {
    ext.activities
        .get(activity)
        .map(|ls| ls.iter().take(level).map(|l| l.retries as usize + 1).sum())
        .unwrap_or(level)
}

/// The wire mission of `mission` (see the module doc).
pub fn wire_mission(mission: &Mission) -> Mission {
    let ext = mission.extensions();
    let graphs: Vec<Option<WireGraph>> = (0..mission.activities.len())
        .map(|a| WireGraph::new(mission, &ext, a))
        .collect();
    wire_with(mission, &ext, &graphs)
}

/// The placeholder module of choice "skip level `name`": never commanded (a skip runs
/// nothing); one zero-cost quality-0 row from every input quality, so it is a valid
/// descriptor.
fn skip_choice(name: &str, nres: usize, nq: usize) -> Module {
    Module {
        name: format!("skip {name}"),
        outcomes: vec![Outcome {
            from: QualityRange {
                lo: 0,
                hi: nq.saturating_sub(1),
            },
            q: 0,
            p: 1.0,
            // A mission has at most MAX_RESOURCES resources.
            use_: mission::Use::zeros(nres).unwrap_or_default(),
        }],
    }
}

/// Most outcome rows the wire rows of one task graph may hold (every row lists every
/// choice, so a graph of many states and modules is refused rather than blow up the
/// memory of every role).
pub const MAX_GRAPH_WIRE_OUTCOMES: usize = 1 << 20;

/// The wire rows of `g` ([`WireGraph::rows`]); every row lists the same choices.
fn graph_rows(levels: &[Level], g: &WireGraph, nres: usize, nq: usize) -> Vec<Level> {
    let modules: Vec<Module> = levels
        .iter()
        .flat_map(|l| {
            std::iter::once(skip_choice(&l.name, nres, nq)).chain(l.modules.iter().cloned())
        })
        .collect();
    (0..g.rows())
        .map(|row| Level {
            name: format!("frontier states {}..", g.state_of(row, 0)),
            modules: modules.clone(),
        })
        .collect()
}

fn wire_with(mission: &Mission, ext: &Extensions, graphs: &[Option<WireGraph>]) -> Mission {
    // The wire mission is base-shaped: what the extensions add is spelled out in it.
    let mut w = mission.base();
    for (r, &cap) in w.resources.iter_mut().zip(&ext.capacity) {
        r.initial = cap.max(r.initial);
    }
    let (nres, nq) = (mission.resources.len(), mission.quality_levels);
    for (a, act) in w.activities.iter_mut().enumerate() {
        if let Some(g) = graphs.get(a).and_then(Option::as_ref) {
            act.levels = graph_rows(&act.levels, g, nres, nq);
            continue;
        }
        let mut rows = Vec::new();
        for (l, level) in act.levels.iter().enumerate() {
            let k = ext.level(a, l).retries as usize;
            for _ in 0..=k {
                rows.push(level.clone());
            }
        }
        act.levels = rows;
    }
    w
}

/// FNV-1a over the extension data that the wire shape does not show.
fn ext_hash(ext: &Extensions, base: u64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ base;
    let mut put = |x: u64| {
        for b in x.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for b in b"rover-ext-wire-v1" {
        put(u64::from(*b));
    }
    for (&c, &r) in ext.capacity.iter().zip(&ext.renewable) {
        put(c);
        put(u64::from(r));
    }
    // Task graphs: only when there are any, so other files keep their hash.
    for (a, g) in ext.graphs.iter().enumerate() {
        if let Some(g) = g {
            put(a as u64);
            for (p, j) in g.preds.iter().zip(&g.join) {
                put(u64::from(*j == Join::Any));
                put(p.len() as u64);
                p.iter().for_each(|&k| put(k as u64));
            }
        }
    }
    for levels in &ext.activities {
        put(levels.len() as u64);
        for l in levels {
            put(u64::from(l.abort));
            put(u64::from(l.retries));
            put(u64::from(l.unbounded));
            for rows in &l.renew {
                put(rows.len() as u64);
                for v in rows {
                    v.iter().for_each(|&n| put(n));
                }
            }
        }
    }
    h
}

/// Build the [`RoleMission`] of an already parsed mission; `origin` names the file in
/// a refusal.
pub fn role_mission(mission: Mission, origin: &str) -> Result<RoleMission, MissionError> {
    let ext = mission.extensions().into_owned();
    if !mission.is_extended() {
        let hash = mission.model_hash();
        return Ok(RoleMission {
            wire: mission.clone(),
            graphs: vec![None; mission.activities.len()],
            mission,
            ext,
            hash,
        });
    }
    let unsupported: Vec<Problem> = ext
        .keys_used()
        .into_iter()
        .filter(|k| !SUPPORTED.contains(k))
        .map(|k| Problem {
            origin: origin.to_string(),
            line: None,
            entry: String::new(),
            message: format!(
                "extension `{k}` is not run by the process set (it runs {}); use the extended solver (`rover_solver::extended`) on this file",
                SUPPORTED.join(", ")
            ),
        })
        .collect();
    if !unsupported.is_empty() {
        return Err(MissionError::Invalid(unsupported));
    }
    let graphs: Vec<Option<WireGraph>> = (0..mission.activities.len())
        .map(|a| WireGraph::new(&mission, &ext, a))
        .collect();
    let too_large: Vec<Problem> = graphs
        .iter()
        .enumerate()
        .filter_map(|(a, g)| Some((a, g.as_ref()?)))
        .filter(|(a, g)| {
            g.rows() > MAX_LEVELS as usize
                || g.choices.len() > mission::MAX_MODULES_PER_LEVEL + 1
                || g.wire_outcomes(&mission.activities[*a].levels) > MAX_GRAPH_WIRE_OUTCOMES
        })
        .map(|(a, g)| Problem {
            origin: origin.to_string(),
            line: None,
            entry: format!("activity `{}`", mission.activities[a].name),
            message: format!(
                "task graph too large for the process set: {} frontier states in {} wire rows (at most {MAX_LEVELS}), {} choices of level and module (at most {}), {} wire outcome rows (at most {MAX_GRAPH_WIRE_OUTCOMES})",
                g.states.len(),
                g.rows(),
                g.choices.len() - 1,
                mission::MAX_MODULES_PER_LEVEL,
                g.wire_outcomes(&mission.activities[a].levels)
            ),
        })
        .collect();
    if !too_large.is_empty() {
        return Err(MissionError::Invalid(too_large));
    }
    let wire = wire_with(&mission, &ext, &graphs);
    let hash = ext_hash(&ext, wire.model_hash());
    Ok(RoleMission {
        mission,
        ext,
        wire,
        hash,
        graphs,
    })
}

/// Load a mission file that may use the supported extension keys; the embedded
/// default mission when `path` is `None`.
pub fn load(path: Option<&Path>) -> Result<RoleMission, MissionError> {
    match path {
        Some(p) => {
            let m = mission::load(p)?;
            role_mission(m, &p.display().to_string())
        }
        None => parse(mission::DEFAULT_MISSION, mission::DEFAULT_MISSION_ORIGIN),
    }
}

/// [`load`] on text.
pub fn parse(text: &str, origin: &str) -> Result<RoleMission, MissionError> {
    role_mission(mission::parse_str(text, origin)?, origin)
}

/// The text of a partially ordered mission with its plan fixed to `order` (file
/// positions of the `[[plan]]` entries, a legal order): the entries in that order and
/// without `after`, so every role reads an ordinary totally ordered plan. `rover up`
/// uses it to run a partially ordered plan by one fixed order chosen at start (the
/// process set has no state for the set of done entries). Everything else is kept as
/// written, comments included.
pub fn fixed_order_text(text: &str, origin: &str, order: &[usize]) -> Result<String, MissionError> {
    rewrite_plan(text, origin, &["after"], |n| {
        let mut sorted = order.to_vec();
        sorted.sort_unstable();
        if sorted != (0..n).collect::<Vec<_>>() {
            return Err(format!(
                "order {order:?} is not a permutation of the {n} plan entries"
            ));
        }
        Ok(order.to_vec())
    })
}

/// The text of the *pair plan* of a partially ordered mission
/// (`rover_model::order_table`): `[[plan]]` entry `entries[p]` at position `p`, without
/// `id` and `after`, so every role reads an ordinary totally ordered plan in which
/// entries repeat (one position per (done set, entry) pair).
pub fn pair_plan_text(text: &str, origin: &str, entries: &[usize]) -> Result<String, MissionError> {
    rewrite_plan(text, origin, &["after", "id"], |n| {
        match entries.iter().find(|&&i| i >= n) {
            Some(i) => Err(format!("no plan entry {i}")),
            None => Ok(entries.to_vec()),
        }
    })
}

/// `text` with its plan replaced by the entries `pick(number of entries)` names, in
/// that order, each without the keys `drop`.
fn rewrite_plan(
    text: &str,
    origin: &str,
    drop: &[&str],
    pick: impl FnOnce(usize) -> Result<Vec<usize>, String>,
) -> Result<String, MissionError> {
    use toml_edit::{ArrayOfTables, DocumentMut, Item, Value};
    let refuse = |message: String| {
        MissionError::Invalid(vec![Problem {
            origin: origin.to_string(),
            line: None,
            entry: "plan".to_string(),
            message,
        }])
    };
    let mut doc: DocumentMut = text.parse().map_err(|e| refuse(format!("not TOML: {e}")))?;
    match doc.get_mut("plan") {
        Some(Item::ArrayOfTables(plan)) => {
            let picks = pick(plan.len()).map_err(refuse)?;
            // A table is written at its position in the file, so the entries, copied
            // from their old places, get new positions past every other table, in
            // their new order (positions number the tables: fewer than the bytes).
            let last = text.len() + 1;
            let mut out = ArrayOfTables::new();
            for (k, &i) in picks.iter().enumerate() {
                let mut t = plan.get(i).expect("picked in range").clone();
                for key in drop {
                    t.remove(key);
                }
                t.set_position(last + k);
                out.push(t);
            }
            *plan = out;
        }
        Some(Item::Value(Value::Array(plan))) => {
            let picks = pick(plan.len()).map_err(refuse)?;
            let mut out = toml_edit::Array::new();
            for &i in &picks {
                let mut v = plan.get(i).expect("picked in range").clone();
                if let Value::InlineTable(t) = &mut v {
                    for key in drop {
                        t.remove(key);
                    }
                }
                out.push_formatted(v);
            }
            *plan = out;
        }
        _ => return Err(refuse("no [[plan]] entries".to_string())),
    }
    Ok(doc.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const RETRY: &str = include_str!("../../missions/ext-retry.toml");
    const RENEW: &str = include_str!("../../missions/ext-renewable.toml");

    #[test]
    fn base_file_is_unchanged() {
        let rm = parse(mission::DEFAULT_MISSION, "default").unwrap();
        assert!(!rm.extended());
        assert_eq!(rm.wire, rm.mission);
        assert_eq!(rm.hash, rm.mission.model_hash());
    }

    #[test]
    fn retries_become_rows_and_capacity_initial() {
        let rm = parse(RETRY, "retry").unwrap();
        assert!(rm.extended());
        // grab (retries = 2) -> 3 rows, stow -> 1 row.
        assert_eq!(rm.wire.activities[0].levels.len(), 4);
        assert_eq!(rm.row(0, 1, 0), 3);
        assert_eq!(rm.level_of_row(0, 2), Some((0, 2)));
        assert_eq!(rm.level_of_row(0, 3), Some((1, 0)));
        assert_eq!(rm.level_of_row(0, 4), None);
        assert_ne!(rm.hash, rm.mission.model_hash());
        let rn = parse(RENEW, "renew").unwrap();
        assert_eq!(rn.wire.resources[1].initial, 40);
        assert_eq!(rn.mission.resources[1].initial, 20);
    }

    #[test]
    fn fixed_order_text_is_a_total_order() {
        let text = include_str!("../../missions/ext-partial.toml");
        let fixed = fixed_order_text(text, "partial", &[3, 4, 0, 2, 1]).unwrap();
        let m = mission::parse_str(&fixed, "fixed").unwrap();
        assert!(m.extensions().order.is_none());
        let m0 = mission::parse_str(text, "partial").unwrap();
        let acts: Vec<usize> = m.plan.iter().map(|e| e.activity).collect();
        let want: Vec<usize> = [3, 4, 0, 2, 1]
            .iter()
            .map(|&i| m0.plan[i].activity)
            .collect();
        assert_eq!(acts, want);
        assert_eq!(m.plan[1].weight, 1.5);
        assert_eq!(m.activities, m0.activities);
        assert!(!m.is_extended() && m0.is_extended());
        assert!(fixed_order_text(text, "p", &[0, 1, 2]).is_err());
    }

    #[test]
    fn pair_plan_text_repeats_entries_in_either_spelling() {
        let text = include_str!("../../missions/ext-partial.toml");
        let m0 = mission::parse_str(text, "partial").unwrap();
        let pairs = pair_plan_text(text, "partial", &[2, 2, 0]).unwrap();
        let m = mission::parse_str(&pairs, "pairs").unwrap();
        assert!(m.extensions().order.is_none());
        let acts: Vec<usize> = m.plan.iter().map(|e| e.activity).collect();
        assert_eq!(
            acts,
            vec![
                m0.plan[2].activity,
                m0.plan[2].activity,
                m0.plan[0].activity
            ]
        );
        assert!(pair_plan_text(text, "p", &[0, 99]).is_err());
        // The plan as an inline array of tables (before the tables it would otherwise
        // belong to).
        let inline = "plan = [{ activity = \"a\" }, { activity = \"b\", weight = 2.0 }]\n\
            quality_levels = 2\n[[resource]]\nname = \"t\"\ninitial = 5\n\
            [[activity]]\nname = \"a\"\nreward = [0, 1]\n[[activity.level]]\n\
            [[activity.level.module]]\noutcomes = [{ q = 1, p = 1, use = [2] }]\n\
            [[activity]]\nname = \"b\"\nreward = [0, 2]\n[[activity.level]]\n\
            [[activity.level.module]]\noutcomes = [{ q = 1, p = 1, use = [1] }]\n";
        let fixed = fixed_order_text(inline, "inline", &[1, 0]).unwrap();
        let m = mission::parse_str(&fixed, "fixed").unwrap();
        let plan: Vec<(usize, f64)> = m.plan.iter().map(|e| (e.activity, e.weight)).collect();
        assert_eq!(plan, vec![(1, 2.0), (0, 1.0)]);
    }

    /// A task-graph activity has ceil(S / Q) wire rows, each listing every (level,
    /// module) choice; a choice's descriptor is the real module's; every frontier state
    /// has its own decision key.
    #[test]
    fn graph_rows_are_frontier_states() {
        let rm = parse(include_str!("../../missions/ext-graph.toml"), "graph").unwrap();
        assert!(rm.extended());
        let g = rm.graph(0).expect("sample is a task graph");
        assert!(rm.graph(2).is_none(), "traverse is a sequence");
        let act = &rm.mission.activities[0];
        let rows = &rm.wire.activities[0].levels;
        assert_eq!(rows.len(), g.states.len().div_ceil(3));
        let keys: std::collections::BTreeSet<_> = (0..g.states.len()).map(|s| g.key(s)).collect();
        assert_eq!(keys.len(), g.states.len());
        assert!(keys.iter().all(|&(row, q)| row < rows.len() && q < 3));
        assert!((0..g.states.len()).all(|s| {
            let (row, q) = g.key(s);
            g.state_of(row, q) == s
        }));
        for row in rows {
            assert_eq!(row.module_count(), g.choices.len());
        }
        for (l, level) in act.levels.iter().enumerate() {
            for (jm, m) in level.modules.iter().enumerate() {
                let c = g.choices.encode(l, jm + 1).unwrap();
                assert_eq!(&rows[0].modules[c - 1], m);
            }
            let skip = &rows[0].modules[g.choices.encode(l, 0).unwrap() - 1];
            assert!(skip
                .outcomes
                .iter()
                .all(|o| o.q == 0 && o.use_.iter().all(|&u| u == 0)));
        }
        assert_eq!(rm.level_of_row(0, 0), None);
        assert_eq!(rm.wire.activities[2], rm.mission.activities[2]);
        // The graph is part of the hash: the same levels as a sequence differ.
        let mut m = mission::parse_str(include_str!("../../missions/ext-graph.toml"), "g").unwrap();
        m.extensions.as_mut().expect("extended").graphs[1] = None;
        let other = role_mission(m, "g").unwrap();
        assert_ne!(other.hash, rm.hash);
    }

    /// A graph whose choices do not fit the module byte is refused with one clear
    /// problem naming the activity, not truncated.
    #[test]
    fn too_many_graph_choices_are_refused() {
        let module = |k: usize| {
            format!("[[activity.level.module]]\nname = \"m{k}\"\noutcomes = [{{ q = 1, p = 1.0, use = [1] }}]\n")
        };
        let mut text = String::from(
            "name = \"wide\"\nquality_levels = 2\n[[resource]]\nname = \"time\"\nunit = \"s\"\ninitial = 10\n[[activity]]\nname = \"a\"\nreward = [0.0, 1.0]\n[[activity.level]]\nname = \"x\"\n",
        );
        (0..130).for_each(|k| text.push_str(&module(k)));
        text.push_str("[[activity.level]]\nname = \"y\"\nafter = [\"x\"]\n");
        (0..130).for_each(|k| text.push_str(&module(k)));
        // 2 x 131 choices (skip included) do not fit one byte.
        text.push_str("[[plan]]\nactivity = \"a\"\n");
        let err = parse(&text, "wide").unwrap_err().to_string();
        assert!(
            err.contains("task graph too large for the process set"),
            "{err}"
        );
        assert!(err.contains("activity `a`"), "{err}");
    }

    #[test]
    fn hash_sees_renew_amounts() {
        let a = parse(RENEW, "a").unwrap();
        let b = parse(&RENEW.replace("renew = [0, 24]", "renew = [0, 23]"), "b").unwrap();
        assert_eq!(a.wire.model_hash(), b.wire.model_hash());
        assert_ne!(a.hash, b.hash);
    }
}
