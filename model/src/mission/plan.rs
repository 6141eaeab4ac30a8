//! The `[[plan]]` tables: of a mission file, or of an uplinked plan file
//! (`rover uplink PLAN.toml`) that holds only `[[plan]]` tables and is resolved
//! against an already loaded mission.

use toml_edit::TableLike;

use super::error::MissionError;
use super::reader::document;
use super::reader::{Reader, Tab};
use super::{Mission, PlanEntry};

const PLAN_KEYS: &[&str] = &["activity", "weight"];
// Extension keys (`super::partial_order`).
const PLAN_EXT_KEYS: &[(&str, &str)] = &[
    ("id", "partially ordered plans"),
    ("after", "partially ordered plans"),
];

/// Parse an uplinked plan file (only `[[plan]]` tables); activity names are resolved
/// against `mission`'s activity types. Same rules as a mission's plan: non-empty,
/// known activities, `weight` finite and >= 0 (default 1.0).
pub fn plan_from_str(
    text: &str,
    origin: &str,
    mission: &Mission,
) -> Result<Vec<PlanEntry>, MissionError> {
    let doc = document(text, origin)?;
    let mut rd = Reader::new(origin, text);
    rd.refuse_extensions = true;
    let root = Tab {
        table: doc.as_table() as &dyn TableLike,
        start: None,
    };
    let names: Vec<&str> = root.table.iter().map(|(k, _)| k).collect();
    for key in names {
        if key != "plan" {
            let span = root.table.key(key).and_then(|k| k.span());
            rd.report(
                &span,
                "",
                format!("unknown key `{key}`: a plan file holds only [[plan]] tables"),
            );
        }
    }
    let activities: Vec<String> = mission.activities.iter().map(|a| a.name.clone()).collect();
    let plan = parse_plan_entries(&mut rd, root, &activities);
    if rd.problems.is_empty() {
        Ok(plan)
    } else {
        Err(MissionError::Invalid(rd.problems))
    }
}

/// Parse `root.plan`, reporting problems into `rd`. `activities` are the names of the
/// activity types (index = activity type).
pub(crate) fn parse_plan_entries(
    rd: &mut Reader<'_>,
    root: Tab<'_>,
    activities: &[String],
) -> Vec<PlanEntry> {
    let Some(tabs) = rd.tables(root, "", "plan", true) else {
        return Vec::new();
    };
    if tabs.is_empty() {
        let span = rd.span_of(root, "plan");
        rd.report(
            &span,
            "",
            "the plan is empty: add at least one [[plan]] table",
        );
    }
    let mut out = Vec::new();
    for (i, &tab) in tabs.iter().enumerate() {
        let entry = format!("plan entry {}", i + 1);
        super::reader::check_keys(rd, tab, &entry, PLAN_KEYS, PLAN_EXT_KEYS);
        let activity = rd.string(tab, &entry, "activity", true).and_then(|name| {
            match activities.iter().position(|a| *a == name) {
                Some(index) => Some(index),
                None => {
                    let span = rd.span_of(tab, "activity");
                    let known = activities
                        .iter()
                        .map(|a| format!("{a:?}"))
                        .collect::<Vec<_>>()
                        .join(", ");
                    rd.report(
                        &span,
                        &entry,
                        format!("unknown activity {name:?} (activity types: {known})"),
                    );
                    None
                }
            }
        });
        let weight = match tab.table.get("weight") {
            None => Some(1.0),
            Some(_) => rd.number(tab, &entry, "weight", false).and_then(|w| {
                if w >= 0.0 {
                    Some(w)
                } else {
                    let span = rd.span_of(tab, "weight");
                    rd.report(
                        &span,
                        &entry,
                        format!("`weight` = {w} is negative; weights must be >= 0"),
                    );
                    None
                }
            }),
        };
        if let (Some(activity), Some(weight)) = (activity, weight) {
            out.push(PlanEntry { activity, weight });
        }
    }
    out
}
