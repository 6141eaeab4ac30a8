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

use toml_edit::{ImDocument, TableLike, Value};

use super::error::{MissionError, Problem};
use super::factored::{expand, ConsumptionRow, QualityRow};
use super::plan::parse_plan_entries;
use super::reader::{describe, Reader, Tab};
use super::source::read_text;
use super::validate;
use super::{
    ActivityType, Level, Mission, Module, Outcome, QualityRange, Resource, Use,
    MAX_MODULES_PER_LEVEL, MAX_QUALITY_LEVELS, MAX_RESOURCES,
};

const ROOT_KEYS: &[&str] = &["name", "quality_levels", "resource", "activity", "plan"];
const RESOURCE_KEYS: &[&str] = &["name", "unit", "initial", "step"];
const ACTIVITY_KEYS: &[&str] = &["name", "reward", "level"];
const LEVEL_KEYS: &[&str] = &["name", "module"];
const MODULE_KEYS: &[&str] = &["name", "outcomes", "quality", "consumption"];
const OUTCOME_KEYS: &[&str] = &["from", "q", "p", "use"];
const QUALITY_KEYS: &[&str] = &["from", "q", "p"];
const CONSUMPTION_KEYS: &[&str] = &["from", "p", "use"];
// Extension keys (`super::extensions`), with the extension each belongs to; their
// values are read by `super::extension_keys` once the base model parsed.
const RESOURCE_EXT_KEYS: &[(&str, &str)] = &[("capacity", "renewable resources")];
const LEVEL_EXT_KEYS: &[(&str, &str)] = &[
    ("abort", "abort"),
    ("retries", "bounded retries"),
    ("after", "task graphs"),
    ("after_any", "task graphs"),
];
const OUTCOME_EXT_KEYS: &[(&str, &str)] = &[("renew", "renewable resources")];

/// Unknown-key check of one table: its base keys and its extension keys (each one
/// present reported once when `rd.refuse_extensions`).
pub(crate) fn check_keys(
    rd: &mut Reader<'_>,
    tab: Tab<'_>,
    entry: &str,
    base: &[&str],
    ext: &[(&str, &str)],
) {
    let mut allowed = base.to_vec();
    allowed.extend(ext.iter().map(|(k, _)| *k));
    rd.check_keys(tab, entry, &allowed);
    for (key, what) in ext {
        if tab.table.contains_key(key) {
            rd.saw_extension_key = true;
            if !rd.refuse_extensions {
                continue;
            }
            let span = rd.span_of(tab, key);
            rd.report(
                &span,
                entry,
                format!(
                    "`{key}` is an extension key ({what}); an uplinked plan is totally \
                     ordered and cannot use it"
                ),
            );
        }
    }
}

/// Parse TOML text into a document, or the syntax error as a problem.
pub(crate) fn document(text: &str, origin: &str) -> Result<ImDocument<String>, MissionError> {
    ImDocument::parse(text.to_string()).map_err(|e| {
        let reader = Reader::new(origin, text);
        let line = reader.line(&e.span());
        MissionError::Invalid(vec![Problem {
            origin: origin.to_string(),
            line,
            entry: String::new(),
            message: format!(
                "TOML syntax error: {}",
                e.message().trim().replace('\n', "; ")
            ),
        }])
    })
}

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

pub(crate) fn entry_name(kind: &str, name: Option<&str>, index: usize) -> String {
    match name {
        Some(n) => format!("{kind} {n:?}"),
        None => format!("{kind} {}", index + 1),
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

pub(crate) fn join(parent: &str, child: &str) -> String {
    if parent.is_empty() {
        child.to_string()
    } else {
        format!("{parent} / {child}")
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

/// A module's descriptor: its `outcomes` rows, or the product of its factored
/// `quality` and `consumption` lists (see `factored.rs`). Every list present is
/// checked, so a module that mixes the two forms also gets its rows' problems.
fn parse_descriptor(
    rd: &mut Reader<'_>,
    module: Tab<'_>,
    parent: &str,
    quality_levels: Option<usize>,
    n_resources: Option<usize>,
) -> Vec<Outcome> {
    let has = |key: &str| module.table.contains_key(key);
    let (outcomes, quality, consumption) = (has("outcomes"), has("quality"), has("consumption"));
    if !quality && !consumption {
        if !outcomes {
            rd.report(
                &module.span(),
                parent,
                "missing the module's descriptor: give `outcomes` rows { q, p, use }, or the factored \
                 `quality` rows { q, p } and `consumption` rows { p, use }",
            );
            return Vec::new();
        }
        return parse_rows(
            rd,
            module,
            parent,
            &OUTCOME_ROWS,
            quality_levels,
            n_resources,
        )
        .into_iter()
        .map(|r| Outcome {
            from: r.from,
            q: r.q,
            p: r.p,
            use_: r.use_,
        })
        .collect();
    }
    let before = rd.problems.len();
    if outcomes {
        parse_rows(
            rd,
            module,
            parent,
            &OUTCOME_ROWS,
            quality_levels,
            n_resources,
        );
        let key = if quality { "quality" } else { "consumption" };
        let span = rd.span_of(module, key);
        rd.report(
            &span,
            parent,
            format!(
                "`outcomes` and `{key}` in one module: a module gives either `outcomes` or the factored \
                 `quality` and `consumption` lists, never a mix of the two forms"
            ),
        );
    } else if quality != consumption {
        let (given, missing) = if quality {
            ("quality", "consumption")
        } else {
            ("consumption", "quality")
        };
        let span = rd.span_of(module, given);
        rd.report(
            &span,
            parent,
            format!(
                "`{given}` without `{missing}`: the factored form needs both lists, the distribution of \
                 the output quality (`quality` rows {{ q, p }}) and that of the consumption \
                 (`consumption` rows {{ p, use }})"
            ),
        );
    }
    let quality = quality.then(|| {
        parse_rows(
            rd,
            module,
            parent,
            &QUALITY_ROWS,
            quality_levels,
            n_resources,
        )
        .into_iter()
        .map(|r| QualityRow {
            from: r.from,
            q: r.q,
            p: r.p,
        })
        .collect::<Vec<_>>()
    });
    let consumption = consumption.then(|| {
        parse_rows(
            rd,
            module,
            parent,
            &CONSUMPTION_ROWS,
            quality_levels,
            n_resources,
        )
        .into_iter()
        .map(|r| ConsumptionRow {
            from: r.from,
            p: r.p,
            use_: r.use_,
        })
        .collect::<Vec<_>>()
    });
    match (quality, consumption) {
        (Some(quality), Some(consumption)) if rd.problems.len() == before => {
            expand(&quality, &consumption)
        }
        _ => Vec::new(),
    }
}

/// One of the three row lists a module descriptor is written with.
struct RowList {
    /// The module key holding the list.
    key: &'static str,
    /// A row in messages: `outcome row 2`, `quality row 1`, ...
    row: &'static str,
    keys: &'static [&'static str],
    ext: &'static [(&'static str, &'static str)],
    /// Rows have an output quality `q`.
    has_q: bool,
    /// Rows have a consumption `use`.
    has_use: bool,
    /// Where the probability sums are reported: the module header (`outcomes`, as it
    /// always was) or the list's own line.
    sums_at_list: bool,
}

const OUTCOME_ROWS: RowList = RowList {
    key: "outcomes",
    row: "outcome",
    keys: OUTCOME_KEYS,
    ext: OUTCOME_EXT_KEYS,
    has_q: true,
    has_use: true,
    sums_at_list: false,
};
const QUALITY_ROWS: RowList = RowList {
    key: "quality",
    row: "quality",
    keys: QUALITY_KEYS,
    ext: &[],
    has_q: true,
    has_use: false,
    sums_at_list: true,
};
const CONSUMPTION_ROWS: RowList = RowList {
    key: "consumption",
    row: "consumption",
    keys: CONSUMPTION_KEYS,
    ext: &[],
    has_q: false,
    has_use: true,
    sums_at_list: true,
};

/// A well-formed row of any [`RowList`]; `q` is 0 and `use_` empty where the list has
/// none.
struct Row {
    from: QualityRange,
    q: usize,
    p: f64,
    use_: Use,
}

/// The rows of `list` in `module` that have no problem (the problems are reported),
/// and the probability sums per input quality when every row's `from` and `p` are
/// well formed.
fn parse_rows(
    rd: &mut Reader<'_>,
    module: Tab<'_>,
    parent: &str,
    list: &RowList,
    quality_levels: Option<usize>,
    n_resources: Option<usize>,
) -> Vec<Row> {
    let Some(rows) = rd.tables(module, parent, list.key, true) else {
        return Vec::new();
    };
    if rows.is_empty() {
        let span = rd.span_of(module, list.key);
        let shape = match (list.has_q, list.has_use) {
            (true, true) => "outcome rows { q, p, use }",
            (true, false) => "quality rows { q, p }",
            _ => "consumption rows { p, use }",
        };
        rd.report(
            &span,
            parent,
            format!(
                "`{}` is empty: a module needs {shape} (with `from` where they depend on the input quality)",
                list.key
            ),
        );
        return Vec::new();
    }
    let mut out = Vec::new();
    // (from, p) of every row, for the probability sums; `None` once a row's `from` or
    // `p` is broken (the sums would then be meaningless).
    let mut sum_rows: Option<Vec<(QualityRange, f64)>> = Some(Vec::new());
    for (i, &row) in rows.iter().enumerate() {
        let entry = join(parent, &format!("{} row {}", list.row, i + 1));
        let before = rd.problems.len();
        check_keys(rd, row, &entry, list.keys, list.ext);
        let from = parse_from(rd, row, &entry, quality_levels);
        let q = if list.has_q {
            rd.uint(row, &entry, "q", true)
                .and_then(|q| match quality_levels {
                    Some(ql) if q >= ql as u64 => {
                        let span = rd.span_of(row, "q");
                        rd.report(
                            &span,
                            &entry,
                            format!("output quality `q` = {q} is out of range 0..={}", ql - 1),
                        );
                        None
                    }
                    _ => Some(q as usize),
                })
        } else {
            Some(0)
        };
        let p = rd.number(row, &entry, "p", true).and_then(|p| {
            if (0.0..=1.0).contains(&p) {
                Some(p)
            } else {
                let span = rd.span_of(row, "p");
                rd.report(
                    &span,
                    &entry,
                    format!("probability `p` = {p} is outside [0, 1]"),
                );
                None
            }
        });
        let use_ = if list.has_use {
            parse_use(rd, row, &entry, n_resources)
        } else {
            Some(Use::default())
        };
        match (from, p) {
            (Some(from), Some(p)) => {
                if let Some(s) = sum_rows.as_mut() {
                    s.push((from, p));
                }
            }
            _ => sum_rows = None,
        }
        if let (Some(from), Some(q), Some(p), Some(use_), true) =
            (from, q, p, use_, rd.problems.len() == before)
        {
            out.push(Row { from, q, p, use_ });
        }
    }
    if let (Some(rows), Some(ql)) = (sum_rows, quality_levels) {
        let span = if list.sums_at_list {
            rd.span_of(module, list.key)
        } else {
            module.span()
        };
        for problem in validate::coverage_of(rows.iter().copied(), ql, list.row) {
            let entry = join(parent, &problem.entry());
            rd.report(&span, &entry, problem.message);
        }
    }
    out
}

fn parse_from(
    rd: &mut Reader<'_>,
    row: Tab<'_>,
    entry: &str,
    quality_levels: Option<usize>,
) -> Option<QualityRange> {
    let all = QualityRange {
        lo: 0,
        hi: quality_levels.map_or(usize::MAX, |q| q - 1),
    };
    let Some(v) = rd.value(row, entry, "from", false) else {
        // Absent (or reported as a wrong item kind): applies to every input quality.
        return if row.table.get("from").is_none() {
            Some(all)
        } else {
            None
        };
    };
    let (lo, hi) = match v {
        Value::Integer(_) => {
            let q = rd.uint_value(v, entry, "`from`")?;
            (q, q)
        }
        Value::Array(a) => {
            if a.len() != 2 {
                rd.report(
                    &v.span(),
                    entry,
                    format!(
                        "`from` must be one input quality or an inclusive range [lo, hi]; this array has {} elements",
                        a.len()
                    ),
                );
                return None;
            }
            let lo = a
                .get(0)
                .and_then(|x| rd.uint_value(x, entry, "`from` lower bound"));
            let hi = a
                .get(1)
                .and_then(|x| rd.uint_value(x, entry, "`from` upper bound"));
            let (lo, hi) = (lo?, hi?);
            if lo > hi {
                rd.report(
                    &v.span(),
                    entry,
                    format!("`from` range [{lo}, {hi}] is reversed (lo must be <= hi)"),
                );
                return None;
            }
            (lo, hi)
        }
        other => {
            rd.report(
                &other.span(),
                entry,
                format!(
                    "`from` must be an input quality index or a range [lo, hi], not {}",
                    describe(other)
                ),
            );
            return None;
        }
    };
    if let Some(ql) = quality_levels {
        if hi >= ql as u64 {
            rd.report(
                &v.span(),
                entry,
                format!(
                    "`from` {} is out of range: input qualities are 0..={}",
                    if lo == hi {
                        format!("{lo}")
                    } else {
                        format!("[{lo}, {hi}]")
                    },
                    ql - 1
                ),
            );
            return None;
        }
    }
    Some(QualityRange {
        lo: lo as usize,
        hi: hi as usize,
    })
}

fn parse_use(
    rd: &mut Reader<'_>,
    row: Tab<'_>,
    entry: &str,
    n_resources: Option<usize>,
) -> Option<Use> {
    let arr = rd.array(row, entry, "use", true)?;
    let mut out = Vec::new();
    let mut ok = true;
    for (k, v) in arr.iter().enumerate() {
        match rd.uint_value(v, entry, &format!("`use` element {}", k + 1)) {
            Some(u) => out.push(u),
            None => ok = false,
        }
    }
    if let Some(n) = n_resources {
        if arr.len() != n {
            rd.report(
                &rd.span_of(row, "use"),
                entry,
                format!(
                    "`use` has {} values but the mission has {n} resource(s): give one consumption per [[resource]], in order",
                    arr.len()
                ),
            );
            ok = false;
        }
    }
    // More amounts than any mission has resources: the resources' own problem (there
    // are more than MAX_RESOURCES, or none) or the length check above refuses the
    // file, so the row is not needed.
    ok.then(|| Use::new(&out)).flatten()
}
