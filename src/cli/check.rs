//! `rover check MISSION [--json]`: validate a mission file (docs/mission-format.md, docs/cli.md).
//!
//! Human output: `OK` and a one-paragraph summary on stdout (plus `warning:` lines for
//! legal but suspicious features), or every problem, one per line, on stderr and exit
//! status 1. `--json` prints exactly `{"ok": bool, "errors": [...]}` on stdout, plus
//! `"extensions": [...]` when the file uses extension keys (the file is read
//! with the one loader; a base file has no extensions).
use crate::outln;
use std::{path::PathBuf, process::ExitCode};

use rover_model::mission::{self, validate, Mission};

/// Validate a mission file and print a summary, or every problem found.
#[derive(clap::Args)]
pub struct Args {
    /// Mission file (TOML).
    pub mission: PathBuf,
    /// Print `{"ok": bool, "errors": [...]}` on stdout instead of human output.
    #[arg(long)]
    pub json: bool,
}

/// `--json` output, keys in this order.
#[derive(serde::Serialize)]
struct CheckJson {
    ok: bool,
    errors: Vec<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    extensions: Vec<&'static str>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // What the file says, then what `rover up` would refuse too: `check` passes only
    // a mission the process set runs.
    let result = mission::load(&args.mission)
        .map(rover_model::Mission::into_parts)
        .and_then(|(m, ext)| {
            mission::limits::check_runnable(&m, &args.mission.display().to_string())?;
            Ok((m, ext))
        });
    if args.json {
        let (errors, extensions) = match &result {
            Ok((_, ext)) => (Vec::new(), ext.keys_used()),
            Err(e) => (e.lines(), Vec::new()),
        };
        let out = CheckJson {
            ok: result.is_ok(),
            errors,
            extensions,
        };
        outln!("{}", serde_json::to_string(&out)?)?;
        return match result {
            Ok(_) => Ok(ExitCode::SUCCESS),
            Err(_) => Err(super::user_error(format!(
                "{}: mission file is invalid",
                args.mission.display()
            ))),
        };
    }
    match result {
        Ok((m, ext)) => {
            outln!("OK {}", args.mission.display())?;
            outln!("{}", summary(&m))?;
            if !ext.is_none() {
                outln!("{}", extension_summary(&ext))?;
            }
            for w in validate::warnings(&m) {
                outln!("warning: {w}")?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(super::user_error(e.to_string())),
    }
}

/// One paragraph describing a valid mission.
pub fn summary(m: &Mission) -> String {
    let levels: usize = m.activities.iter().map(|a| a.levels.len()).sum();
    let modules: usize = m
        .activities
        .iter()
        .flat_map(|a| &a.levels)
        .map(|l| l.modules.len())
        .sum();
    let rows: usize = m
        .activities
        .iter()
        .flat_map(|a| &a.levels)
        .flat_map(|l| &l.modules)
        .map(|md| md.outcomes.len())
        .sum();
    let activity_names: Vec<String> = m
        .activities
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let uses = m.plan.iter().filter(|p| p.activity == i).count();
            let plural = if a.levels.len() == 1 { "" } else { "s" };
            format!(
                "{} ({} level{plural}, used {uses}x)",
                a.name,
                a.levels.len()
            )
        })
        .collect();
    let resources: Vec<String> = m
        .resources
        .iter()
        .map(|r| {
            let unit = if r.unit.is_empty() {
                String::new()
            } else {
                format!(" {}", r.unit)
            };
            format!(
                "{} {}{unit} in steps of {} ({} grid points)",
                r.name,
                r.initial,
                r.step,
                r.initial / r.step + 1
            )
        })
        .collect();
    let grid = validate::grid_points(m.resources.iter().map(|r| (r.initial, r.step)))
        .map_or_else(|| "too many".to_string(), |g| g.to_string());
    let total_weight: f64 = m.plan.iter().map(|p| p.weight).sum();
    format!(
        "Mission {:?}: {} quality levels; {}: {}; {}, {} (plus the implicit skip in every \
         level), {}. Plan of {} (total weight {total_weight}). Resources: {}. Grid: {grid} \
         resource vectors. Model hash {:016x}.",
        m.name,
        m.quality_levels,
        count(m.activities.len(), "activity type", "activity types"),
        activity_names.join(", "),
        count(levels, "level", "levels"),
        count(modules, "declared module", "declared modules"),
        count(rows, "outcome row", "outcome rows"),
        count(m.plan.len(), "step", "steps"),
        resources.join("; "),
        m.model_hash()
    )
}

/// One line naming the extensions a file uses (it needs the extended solver).
pub fn extension_summary(ext: &rover_model::mission::Extensions) -> String {
    let mut parts: Vec<String> = ext.keys_used().iter().map(|s| s.to_string()).collect();
    let graphs = ext.graphs.iter().flatten().count();
    if graphs > 0 {
        parts.push(format!("{} task-graph activity type(s)", graphs));
    }
    if let Some(o) = &ext.order {
        parts.push(format!("{} precedence edge(s) in the plan", o.edges()));
    }
    format!(
        "Extensions (solved by the extended solver, `rover solve`/`evaluate` dispatch to it): {}.",
        parts.join(", ")
    )
}

fn count(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_names_the_parts_of_the_default_mission() {
        let m = mission::default_mission();
        let s = summary(&m);
        for needle in [
            "\"sol-default\"",
            "6 activity types",
            "Plan of 16 steps",
            "Grid: 96441 resource vectors",
        ] {
            assert!(s.contains(needle), "{needle} not in {s}");
        }
    }

    #[test]
    fn json_output_has_ok_first_then_errors() {
        let out = CheckJson {
            ok: false,
            errors: vec!["a.toml:3: x: y".into()],
            extensions: Vec::new(),
        };
        assert_eq!(
            serde_json::to_string(&out).unwrap(),
            r#"{"ok":false,"errors":["a.toml:3: x: y"]}"#
        );
    }
}
