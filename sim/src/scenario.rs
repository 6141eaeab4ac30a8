//! Scenario files: how the sim's truth departs from the mission's descriptors.
//!
//! ```toml
//! seed = 7                      # optional; overrides --seed
//! [[perturb]]                   # scale a resource use
//! activity = "drive"            # optional: every activity when absent
//! module = "fast"               # optional: every module
//! resource = "energy"
//! factor = 1.3
//! from_position = 2             # optional: plan positions >= 2 only
//! from_elapsed = 300            # optional: once this much of the clock resource is used
//! [[failure]]                   # inject a module failure (quality 0, resources used)
//! activity = "picture"
//! module = "high-res"           # optional
//! probability = 1.0
//! from_position = 0             # optional
//! ```
//!
//! Names are resolved against the mission when the sim starts; an unknown name is an
//! error naming the entry.

use std::path::Path;

use rover_model::Mission;
use serde::Deserialize;

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub seed: Option<u64>,
    #[serde(default)]
    pub perturb: Vec<PerturbFile>,
    #[serde(default)]
    pub failure: Vec<FailureFile>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbFile {
    pub activity: Option<String>,
    pub module: Option<String>,
    pub resource: String,
    pub factor: f64,
    pub from_position: Option<u32>,
    pub from_elapsed: Option<u64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureFile {
    pub activity: Option<String>,
    pub module: Option<String>,
    pub probability: f64,
    pub from_position: Option<u32>,
}

/// When a rule applies.
#[derive(Debug, Clone, Default)]
pub struct Condition {
    pub activity: Option<usize>,
    /// Module *name* (modules are per level, so matched by name).
    pub module: Option<String>,
    pub from_position: u32,
    pub from_elapsed: u64,
}

#[derive(Debug, Clone)]
pub struct Perturb {
    pub when: Condition,
    pub resource: usize,
    pub factor: f64,
}

#[derive(Debug, Clone)]
pub struct Failure {
    pub when: Condition,
    pub probability: f64,
}

/// A resolved scenario.
#[derive(Debug, Clone, Default)]
pub struct Scenario {
    pub seed: Option<u64>,
    pub perturb: Vec<Perturb>,
    pub failure: Vec<Failure>,
}

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("scenario {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("scenario {path}: {detail}")]
    Parse { path: String, detail: String },
    #[error("scenario {path}: {entry}: {detail}")]
    Entry {
        path: String,
        entry: String,
        detail: String,
    },
}

impl Scenario {
    pub fn load(path: &Path, mission: &Mission) -> Result<Scenario, ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: p.clone(),
            source,
        })?;
        Self::parse(&text, &p, mission)
    }

    pub fn parse(text: &str, origin: &str, mission: &Mission) -> Result<Scenario, ScenarioError> {
        let file: ScenarioFile =
            toml_edit::de::from_str(text).map_err(|e| ScenarioError::Parse {
                path: origin.into(),
                detail: e.to_string(),
            })?;
        let entry_err = |entry: String, detail: String| ScenarioError::Entry {
            path: origin.into(),
            entry,
            detail,
        };
        let activity =
            |entry: &str, name: &Option<String>| -> Result<Option<usize>, ScenarioError> {
                match name {
                    None => Ok(None),
                    Some(n) => mission
                        .activities
                        .iter()
                        .position(|a| &a.name == n)
                        .map(Some)
                        .ok_or_else(|| entry_err(entry.into(), format!("unknown activity {n:?}"))),
                }
            };
        let module =
            |entry: &str, name: &Option<String>| -> Result<Option<String>, ScenarioError> {
                match name {
                    None => Ok(None),
                    Some(n)
                        if mission
                            .activities
                            .iter()
                            .flat_map(|a| &a.levels)
                            .flat_map(|l| &l.modules)
                            .any(|m| &m.name == n) =>
                    {
                        Ok(Some(n.clone()))
                    }
                    Some(n) => Err(entry_err(entry.into(), format!("unknown module {n:?}"))),
                }
            };
        let mut s = Scenario {
            seed: file.seed,
            ..Scenario::default()
        };
        for (i, p) in file.perturb.iter().enumerate() {
            let entry = format!("perturb[{i}]");
            let resource = mission
                .resources
                .iter()
                .position(|r| r.name == p.resource)
                .ok_or_else(|| {
                    entry_err(entry.clone(), format!("unknown resource {:?}", p.resource))
                })?;
            if !p.factor.is_finite() || p.factor < 0.0 {
                return Err(entry_err(
                    entry,
                    format!("factor {} must be finite and >= 0", p.factor),
                ));
            }
            s.perturb.push(Perturb {
                when: Condition {
                    activity: activity(&entry, &p.activity)?,
                    module: module(&entry, &p.module)?,
                    from_position: p.from_position.unwrap_or(0),
                    from_elapsed: p.from_elapsed.unwrap_or(0),
                },
                resource,
                factor: p.factor,
            });
        }
        for (i, f) in file.failure.iter().enumerate() {
            let entry = format!("failure[{i}]");
            if !(0.0..=1.0).contains(&f.probability) {
                return Err(entry_err(
                    entry,
                    format!("probability {} not in [0, 1]", f.probability),
                ));
            }
            s.failure.push(Failure {
                when: Condition {
                    activity: activity(&entry, &f.activity)?,
                    module: module(&entry, &f.module)?,
                    from_position: f.from_position.unwrap_or(0),
                    from_elapsed: 0,
                },
                probability: f.probability,
            });
        }
        Ok(s)
    }
}

impl Condition {
    pub fn applies(&self, activity: usize, module_name: &str, position: u32, elapsed: u64) -> bool {
        self.activity.is_none_or(|a| a == activity)
            && self.module.as_deref().is_none_or(|m| m == module_name)
            && position >= self.from_position
            && elapsed >= self.from_elapsed
    }
}
