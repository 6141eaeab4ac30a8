//! Mission file → validated [`Mission`] (docs/mission-format.md, normative).
//!
//! The file is parsed with `toml_edit` (which keeps byte spans, hence line numbers) and
//! walked by hand so that every problem can name its entry and all of them are
//! reported, not only the first (one exception: a module's probability sums are
//! checked only once every row's `from` and `p` are well formed, since otherwise the
//! sums are meaningless). Decisions the format leaves open (docs/mission-format.md):
//! - `name` (mission) is optional and defaults to the file stem;
//! - resource `unit` is optional and defaults to `""`; `step` defaults to 1 and must be >= 1;
//! - level and module `name`s are optional (default `level N` / `module N`, 1-based);
//!   names, where given, must be non-empty and unique among their siblings;
//! - a level may declare zero modules (only the implicit skip); `rover check` warns;
//! - `weight` defaults to 1.0 and must be finite and >= 0;
//! - integer fields (`initial`, `step`, `q`, `from`, `use`) reject floats, even `3.0`;
//!   number fields (`p`, `reward`, `weight`) accept integers;
//! - tables may be written as `[[header]]` tables or as inline `{ ... }` arrays;
//! - a declared module called `skip` is legal but ambiguous in displays (`rover check` warns);
//! - rows with `p = 0` are legal (they still count for the worst-case admission);
//! - a mission needs at least one activity type and a non-empty plan; activity types
//!   the plan does not use are legal (`rover check` warns);
//! - the resource grid must be indexable (its point count must fit in a `usize`);
//! - outcome rows and plan entries are numbered from 1 in messages (`outcome row 2`,
//!   `plan entry 3`), quality indices from 0 as in the file (`input quality 3`).

use std::path::Path;

use toml_edit::{ImDocument, TableLike};

use super::descriptor::parse_descriptor;
use super::error::MissionError;
use super::plan::parse_plan_entries;
use super::reader::{check_keys, document, entry_name, join, Reader, Tab};
use super::source::read_text;
use super::validate;
use super::{
    ActivityType, Level, Mission, Module, Resource, MAX_MODULES_PER_LEVEL, MAX_QUALITY_LEVELS,
    MAX_RESOURCES,
};

const ROOT_KEYS: &[&str] = &["name", "quality_levels", "resource", "activity", "plan"];
const RESOURCE_KEYS: &[&str] = &["name", "unit", "initial", "step"];
const ACTIVITY_KEYS: &[&str] = &["name", "reward", "level"];
const LEVEL_KEYS: &[&str] = &["name", "module"];
const MODULE_KEYS: &[&str] = &["name", "outcomes", "quality", "consumption"];
// Extension keys (`super::extensions`), with the extension each belongs to; their
// values are read by `super::extension_keys` once the base model parsed.
const RESOURCE_EXT_KEYS: &[(&str, &str)] = &[("capacity", "renewable resources")];
const LEVEL_EXT_KEYS: &[(&str, &str)] = &[
    ("abort", "abort"),
    ("retries", "bounded retries"),
    ("after", "task graphs"),
    ("after_any", "task graphs"),
];

/// Read, parse and validate a mission file, extension keys included.
pub fn load(path: &Path) -> Result<Mission, MissionError> {
    let origin = path.display().to_string();
    parse_str(&read_text(path, &origin)?, &origin)
}

/// Parse and validate mission text; `origin` names it in errors (usually the path).
/// The extension keys are read once the base model parsed without a problem, so their
/// problems are reported once the base ones are fixed.
pub fn parse_str(text: &str, origin: &str) -> Result<Mission, MissionError> {
    super::limits::check_file_size(text.len() as u64, origin)?;
    let doc = document(text, origin)?;
    let mut rd = Reader::new(origin, text);
    let mission = parse_doc(&doc, &mut rd, origin);
    if !rd.problems.is_empty() {
        return Err(MissionError::Invalid(rd.problems));
    }
    super::limits::check_state_space(&mission, origin)?;
    if !rd.saw_extension_key {
        return Ok(mission);
    }
    let extensions = super::extension_keys::read(&doc, &mut rd, &mission);
    if rd.problems.is_empty() {
        Ok(mission.with_extensions(extensions))
    } else {
        Err(MissionError::Invalid(rd.problems))
    }
}

/// The base model of a parsed document; problems go to `rd` (the returned mission is
/// meaningful only when none were reported; its extensions are read afterwards by
/// `super::extension_keys`).
pub(crate) fn parse_doc(doc: &ImDocument<String>, rd: &mut Reader<'_>, origin: &str) -> Mission {
    let root = Tab {
        table: doc.as_table() as &dyn TableLike,
        start: None,
    };
    rd.check_keys(root, "", ROOT_KEYS);

    let name = match rd.string(root, "", "name", false) {
        Some(n) => n,
        None => Path::new(origin)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| origin.to_string()),
    };

    let quality_levels = rd.uint(root, "", "quality_levels", true).and_then(|q| {
        if (2..=MAX_QUALITY_LEVELS as u64).contains(&q) {
            Some(q as usize)
        } else {
            let span = rd.span_of(root, "quality_levels");
            rd.report(
                &span,
                "",
                format!("`quality_levels` must be in 2..={MAX_QUALITY_LEVELS}, got {q}"),
            );
            None
        }
    });

    let resources = parse_resources(rd, root);
    let n_resources = resources.as_ref().map(|r| r.len());
    let activities = parse_activities(rd, root, quality_levels, n_resources);

    let names: Vec<String> = activities.iter().map(|a| a.name.clone()).collect();
    let plan = parse_plan_entries(rd, root, &names);

    Mission {
        name,
        // Both are Some when no problem was reported.
        quality_levels: quality_levels.unwrap_or(0),
        resources: resources.unwrap_or_default(),
        activities,
        plan,
        extensions: None,
    }
}

/// A name key: required or defaulted, never empty.
fn name_of(rd: &mut Reader<'_>, tab: Tab<'_>, entry: &str, required: bool) -> Option<String> {
    let name = rd.string(tab, entry, "name", required)?;
    if name.trim().is_empty() {
        let span = rd.span_of(tab, "name");
        rd.report(&span, entry, "`name` must not be empty");
        return None;
    }
    Some(name)
}

fn report_duplicates(rd: &mut Reader<'_>, kind: &str, parent: &str, items: &[(String, Tab<'_>)]) {
    let names: Vec<&str> = items.iter().map(|(n, _)| n.as_str()).collect();
    for (i, first) in validate::duplicates(&names) {
        let first_line = rd.line(&items[first].1.span());
        let span = rd.span_of(items[i].1, "name");
        let at = first_line
            .map(|l| format!(" at line {l}"))
            .unwrap_or_default();
        let entry = join(parent, &format!("{kind} {:?}", items[i].0));
        rd.report(
            &span,
            &entry,
            format!(
                "duplicate {kind} name {:?} ({kind} {} repeats {kind} {}{at}; names must be unique)",
                items[i].0,
                i + 1,
                first + 1
            ),
        );
    }
}

fn parse_resources(rd: &mut Reader<'_>, root: Tab<'_>) -> Option<Vec<Resource>> {
    let tabs = rd.tables(root, "", "resource", true)?;
    let mut ok = true;
    if tabs.is_empty() || tabs.len() > MAX_RESOURCES {
        let span = rd.span_of(root, "resource");
        rd.report(
            &span,
            "",
            format!(
                "a mission needs 1 to {MAX_RESOURCES} [[resource]] tables, found {}",
                tabs.len()
            ),
        );
        ok = false;
    }
    let mut out = Vec::new();
    let mut named = Vec::new();
    for (i, &tab) in tabs.iter().enumerate() {
        let raw_name = tab.table.get("name").and_then(|n| n.as_str());
        let entry = entry_name("resource", raw_name, i);
        check_keys(rd, tab, &entry, RESOURCE_KEYS, RESOURCE_EXT_KEYS);
        let name = name_of(rd, tab, &entry, true);
        let unit = rd.string(tab, &entry, "unit", false).unwrap_or_default();
        let initial = rd.uint(tab, &entry, "initial", true);
        let step = match tab.table.get("step") {
            None => Some(1),
            Some(_) => rd.uint(tab, &entry, "step", false).and_then(|s| {
                if s >= 1 {
                    Some(s)
                } else {
                    let span = rd.span_of(tab, "step");
                    rd.report(&span, &entry, "`step` must be at least 1, got 0");
                    None
                }
            }),
        };
        match (name, initial, step) {
            (Some(name), Some(initial), Some(step)) => {
                named.push((name.clone(), tab));
                out.push(Resource {
                    name,
                    unit,
                    initial,
                    step,
                });
            }
            _ => ok = false,
        }
    }
    report_duplicates(rd, "resource", "", &named);
    if ok && validate::grid_points(out.iter().map(|r| (r.initial, r.step))).is_none() {
        let span = rd.span_of(root, "resource");
        rd.report(
            &span,
            "",
            "the resource grid (product of floor(initial/step)+1 over resources) is too large to index; raise `step`",
        );
        ok = false;
    }
    // Keep the count even when entries are broken, so `use` lengths can still be
    // checked; the file is invalid anyway (problems were reported).
    if ok {
        Some(out)
    } else if tabs.is_empty() {
        None
    } else {
        let placeholder = Resource {
            name: String::new(),
            unit: String::new(),
            initial: 0,
            step: 1,
        };
        Some(vec![placeholder; tabs.len()])
    }
}

fn parse_activities(
    rd: &mut Reader<'_>,
    root: Tab<'_>,
    quality_levels: Option<usize>,
    n_resources: Option<usize>,
) -> Vec<ActivityType> {
    let Some(tabs) = rd.tables(root, "", "activity", true) else {
        return Vec::new();
    };
    if tabs.is_empty() {
        let span = rd.span_of(root, "activity");
        rd.report(&span, "", "a mission needs at least one [[activity]] table");
    }
    let mut out = Vec::new();
    let mut named = Vec::new();
    for (i, &tab) in tabs.iter().enumerate() {
        let raw_name = tab.table.get("name").and_then(|n| n.as_str());
        let entry = entry_name("activity", raw_name, i);
        rd.check_keys(tab, &entry, ACTIVITY_KEYS);
        let name = name_of(rd, tab, &entry, true);
        let reward = parse_reward(rd, tab, &entry, quality_levels);
        let levels = parse_levels(rd, tab, &entry, quality_levels, n_resources);
        if let Some(n) = &name {
            named.push((n.clone(), tab));
        }
        out.push(ActivityType {
            name: name.unwrap_or_default(),
            reward: reward.unwrap_or_default(),
            levels,
        });
    }
    report_duplicates(rd, "activity", "", &named);
    out
}

fn parse_reward(
    rd: &mut Reader<'_>,
    tab: Tab<'_>,
    entry: &str,
    quality_levels: Option<usize>,
) -> Option<Vec<f64>> {
    let arr = rd.array(tab, entry, "reward", true)?;
    let mut out = Vec::new();
    let mut ok = true;
    for (k, v) in arr.iter().enumerate() {
        match rd.number_value(v, entry, &format!("`reward` element {} (U({k}))", k + 1)) {
            Some(x) => out.push(x),
            None => ok = false,
        }
    }
    if let Some(q) = quality_levels {
        if arr.len() != q {
            rd.report(
                &rd.span_of(tab, "reward"),
                entry,
                format!(
                    "`reward` has {} values but quality_levels = {q}: give one U(q) per quality level",
                    arr.len()
                ),
            );
            ok = false;
        }
    }
    ok.then_some(out)
}

fn parse_levels(
    rd: &mut Reader<'_>,
    act: Tab<'_>,
    parent: &str,
    quality_levels: Option<usize>,
    n_resources: Option<usize>,
) -> Vec<Level> {
    let Some(tabs) = rd.tables(act, parent, "level", true) else {
        return Vec::new();
    };
    if tabs.is_empty() {
        let span = rd.span_of(act, "level");
        rd.report(
            &span,
            parent,
            "an activity needs at least one [[activity.level]]",
        );
    }
    let mut out = Vec::new();
    let mut named = Vec::new();
    for (i, &tab) in tabs.iter().enumerate() {
        let raw_name = tab.table.get("name").and_then(|n| n.as_str());
        let entry = join(parent, &entry_name("level", raw_name, i));
        check_keys(rd, tab, &entry, LEVEL_KEYS, LEVEL_EXT_KEYS);
        let name = match tab.table.get("name") {
            None => Some(format!("level {}", i + 1)),
            Some(_) => name_of(rd, tab, &entry, false),
        };
        let modules = parse_modules(rd, tab, &entry, quality_levels, n_resources);
        if let Some(n) = &name {
            named.push((n.clone(), tab));
        }
        out.push(Level {
            name: name.unwrap_or_default(),
            modules,
        });
    }
    report_duplicates(rd, "level", parent, &named);
    out
}

fn parse_modules(
    rd: &mut Reader<'_>,
    lvl: Tab<'_>,
    parent: &str,
    quality_levels: Option<usize>,
    n_resources: Option<usize>,
) -> Vec<Module> {
    let Some(tabs) = rd.tables(lvl, parent, "module", false) else {
        return Vec::new();
    };
    if tabs.len() > MAX_MODULES_PER_LEVEL {
        let span = rd.span_of(lvl, "module");
        rd.report(
            &span,
            parent,
            format!(
                "{} modules declared; at most {MAX_MODULES_PER_LEVEL} per level (module indices, skip included, must fit in one byte)",
                tabs.len()
            ),
        );
    }
    let mut out = Vec::new();
    let mut named = Vec::new();
    for (i, &tab) in tabs.iter().enumerate() {
        let raw_name = tab.table.get("name").and_then(|n| n.as_str());
        let entry = join(parent, &entry_name("module", raw_name, i));
        rd.check_keys(tab, &entry, MODULE_KEYS);
        let name = match tab.table.get("name") {
            None => Some(format!("module {}", i + 1)),
            Some(_) => name_of(rd, tab, &entry, false),
        };
        let outcomes = parse_descriptor(rd, tab, &entry, quality_levels, n_resources);
        if let Some(n) = &name {
            named.push((n.clone(), tab));
        }
        out.push(Module {
            name: name.unwrap_or_default(),
            outcomes,
        });
    }
    report_duplicates(rd, "module", parent, &named);
    out
}
