//! How the process set carries an extended mission (issue 8) over the unchanged wire
//! protocol and library format: every role derives the same **wire mission** from the
//! file, a base-shaped [`Mission`] that the messages, the controller and the library
//! are checked against, while the executive, the sim and the compiler also keep the
//! real mission and its [`Extensions`] for the semantics.
//!
//! The wire mission of `(mission, ext)`:
//! - each resource's `initial` is its `capacity` (so every amount a renewal can reach
//!   passes the messages' range checks, and `Grid::new(wire)` is exactly the extended
//!   grid `0..=floor(capacity/step)` of `rover_compiler::ext`);
//! - each level with `retries = K` becomes `K + 1` consecutive copies ("rows"), one
//!   per attempt, so `row = row_of(activity, level) + attempt` is the table row of
//!   `rover_compiler::ext::ExtPolicy` and the controller serves attempts as levels;
//! - its hash mixes `wire.model_hash()` with the extension data the shape does not
//!   show (`abort`, `renew`, which resources are renewable), so a library or journal of
//!   another extended model is refused.
//!
//! A partially ordered plan never reaches the roles: `rover up` fixes one legal order
//! at start and writes the mission with that plan ([`fixed_order_text`]) to the run
//! directory, which every role loads; task graphs are refused here.
//!
//! A base file (no extension key) gives `wire == mission` and its usual model hash,
//! so nothing changes for base missions.

use std::path::Path;

use crate::ext::Extensions;
use crate::mission::{self, Mission, MissionError, Problem};

/// The extensions the process set runs; other keys are refused with a clear error.
pub const SUPPORTED: [&str; 4] = ["renewable", "abort", "retries", "unbounded-retries"];

/// A mission as a process role loads it.
#[derive(Debug, Clone)]
pub struct RoleMission {
    /// The mission as the file says (base shape, real `initial`).
    pub mission: Mission,
    pub ext: Extensions,
    /// What messages and libraries are checked against (see the module doc).
    pub wire: Mission,
    /// Hash every message and library carries.
    pub hash: u64,
}

impl RoleMission {
    /// True when the file uses any extension key.
    pub fn extended(&self) -> bool {
        !self.ext.is_none()
    }

    /// Wire row of `(activity, level, attempt)` (see [`row_of`]).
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

    /// Real `(level, attempt)` of wire row `row` of `activity` (`None` out of range).
    pub fn level_of_row(&self, activity: usize, row: usize) -> Option<(usize, usize)> {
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

/// The wire mission of `(mission, ext)` (see the module doc).
pub fn wire_mission(mission: &Mission, ext: &Extensions) -> Mission {
    let mut w = mission.clone();
    for (r, &cap) in w.resources.iter_mut().zip(&ext.capacity) {
        r.initial = cap.max(r.initial);
    }
    for (a, act) in w.activities.iter_mut().enumerate() {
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

/// Build the [`RoleMission`] of an already parsed pair; `origin` names the file in a
/// refusal.
pub fn role_mission(
    mission: Mission,
    ext: Extensions,
    origin: &str,
) -> Result<RoleMission, MissionError> {
    if ext.is_none() {
        let hash = mission.model_hash();
        return Ok(RoleMission {
            wire: mission.clone(),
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
                "extension `{k}` is not run by the process set (it runs {}); use the extended solver (`rover_compiler::ext`) on this file",
                SUPPORTED.join(", ")
            ),
        })
        .collect();
    if !unsupported.is_empty() {
        return Err(MissionError::Invalid(unsupported));
    }
    let wire = wire_mission(&mission, &ext);
    let hash = ext_hash(&ext, wire.model_hash());
    Ok(RoleMission {
        mission,
        ext,
        wire,
        hash,
    })
}

/// Load a mission file that may use the supported extension keys; the embedded
/// default mission when `path` is `None`.
pub fn load(path: Option<&Path>) -> Result<RoleMission, MissionError> {
    match path {
        Some(p) => {
            let (m, ext) = mission::load_extended(p)?;
            role_mission(m, ext, &p.display().to_string())
        }
        None => parse(mission::DEFAULT_MISSION, mission::DEFAULT_MISSION_ORIGIN),
    }
}

/// [`load`] on text.
pub fn parse(text: &str, origin: &str) -> Result<RoleMission, MissionError> {
    let (m, ext) = mission::parse_extended_str(text, origin)?;
    role_mission(m, ext, origin)
}

/// The text of a partially ordered mission with its plan fixed to `order` (file
/// positions of the `[[plan]]` entries, a legal order): the entries in that order and
/// without `after`, so every role reads an ordinary totally ordered plan. `rover up`
/// uses it to run a partially ordered plan by one fixed order chosen at start (issue
/// 8: the process set has no state for the set of done entries). Comments are lost;
/// every other key is kept as written.
pub fn fixed_order_text(text: &str, origin: &str, order: &[usize]) -> Result<String, MissionError> {
    let refuse = |message: String| {
        MissionError::Invalid(vec![Problem {
            origin: origin.to_string(),
            line: None,
            entry: "plan".to_string(),
            message,
        }])
    };
    let mut doc: toml::Table = text.parse().map_err(|e| refuse(format!("not TOML: {e}")))?;
    let Some(toml::Value::Array(plan)) = doc.remove("plan") else {
        return Err(refuse("no [[plan]] entries".to_string()));
    };
    let mut sorted = order.to_vec();
    sorted.sort_unstable();
    if sorted != (0..plan.len()).collect::<Vec<_>>() {
        return Err(refuse(format!(
            "order {order:?} is not a permutation of the {} plan entries",
            plan.len()
        )));
    }
    let fixed: Vec<toml::Value> = order
        .iter()
        .map(|&i| {
            let mut e = plan[i].clone();
            if let toml::Value::Table(t) = &mut e {
                t.remove("after");
            }
            e
        })
        .collect();
    doc.insert("plan".to_string(), toml::Value::Array(fixed));
    toml::to_string(&doc).map_err(|e| refuse(format!("cannot write the fixed plan: {e}")))
}

/// The text of the *pair plan* of a partially ordered mission (issue 8,
/// `rover_model::order_table`): `[[plan]]` entry `entries[p]` at position `p`, without
/// `id` and `after`, so every role reads an ordinary totally ordered plan in which
/// entries repeat (one position per (done set, entry) pair).
pub fn pair_plan_text(text: &str, origin: &str, entries: &[usize]) -> Result<String, MissionError> {
    let refuse = |message: String| {
        MissionError::Invalid(vec![Problem {
            origin: origin.to_string(),
            line: None,
            entry: "plan".to_string(),
            message,
        }])
    };
    let mut doc: toml::Table = text.parse().map_err(|e| refuse(format!("not TOML: {e}")))?;
    let Some(toml::Value::Array(plan)) = doc.remove("plan") else {
        return Err(refuse("no [[plan]] entries".to_string()));
    };
    let mut out = Vec::with_capacity(entries.len());
    for &i in entries {
        let mut e = plan
            .get(i)
            .cloned()
            .ok_or_else(|| refuse(format!("no plan entry {i}")))?;
        if let toml::Value::Table(t) = &mut e {
            t.remove("after");
            t.remove("id");
        }
        out.push(e);
    }
    doc.insert("plan".to_string(), toml::Value::Array(out));
    toml::to_string(&doc).map_err(|e| refuse(format!("cannot write the pair plan: {e}")))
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
        let (m, ext) = mission::parse_extended_str(&fixed, "fixed").unwrap();
        assert!(ext.order.is_none());
        let (m0, _) = mission::parse_extended_str(text, "partial").unwrap();
        let acts: Vec<usize> = m.plan.iter().map(|e| e.activity).collect();
        let want: Vec<usize> = [3, 4, 0, 2, 1]
            .iter()
            .map(|&i| m0.plan[i].activity)
            .collect();
        assert_eq!(acts, want);
        assert_eq!(m.plan[1].weight, 1.5);
        assert_eq!(m.activities, m0.activities);
        assert!(fixed_order_text(text, "p", &[0, 1, 2]).is_err());
    }

    #[test]
    fn hash_sees_renew_amounts() {
        let a = parse(RENEW, "a").unwrap();
        let b = parse(&RENEW.replace("renew = [0, 24]", "renew = [0, 23]"), "b").unwrap();
        assert_eq!(a.wire.model_hash(), b.wire.model_hash());
        assert_ne!(a.hash, b.hash);
    }
}
