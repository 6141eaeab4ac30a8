//! Reading the extension keys ([`super::extensions`]) from an already parsed mission
//! document.
//!
//! Runs only after the base model of the same document parsed without a problem, so
//! the table structure is known to be well formed and every index lines up with the
//! [`Mission`]; extension problems are therefore reported once the base ones are
//! fixed. Entries are named exactly as the base loader names them.

use toml_edit::{ImDocument, TableLike, Value};

use super::extensions::{Extensions, LevelExt, MAX_RETRIES};
use super::partial_order::{PlanOrder, MAX_PARTIAL_PLAN};
use super::task_graph::{Join, TaskGraph, MAX_GRAPH_LEVELS};
use crate::mission::reader::{describe, entry_name, join, Reader, Tab};
use crate::mission::validate;
use crate::mission::Mission;

/// The extensions of `doc`, whose base model is `mission`; problems go to `rd`.
pub(crate) fn read(doc: &ImDocument<String>, rd: &mut Reader<'_>, mission: &Mission) -> Extensions {
    let mut ext = Extensions::none(mission);
    let root = Tab {
        table: doc.as_table() as &dyn TableLike,
        start: None,
    };
    let tabs = rd.tables(root, "", "resource", true).unwrap_or_default();
    for (i, (&tab, res)) in tabs.iter().zip(&mission.resources).enumerate() {
        let entry = entry_name("resource", Some(&res.name), i);
        let Some(cap) = rd.uint(tab, &entry, "capacity", false) else {
            continue;
        };
        if cap < res.initial {
            let span = rd.span_of(tab, "capacity");
            rd.report(
                &span,
                &entry,
                format!(
                    "`capacity` = {cap} is below `initial` = {}: the capacity is the most the resource can ever hold",
                    res.initial
                ),
            );
            continue;
        }
        ext.capacity[i] = cap;
        ext.renewable[i] = true;
    }
    let steps = mission.resources.iter().map(|r| r.step);
    if validate::grid_points(ext.capacity.iter().copied().zip(steps)).is_none() {
        let span = rd.span_of(root, "resource");
        rd.report(
            &span,
            "",
            "the resource grid up to the capacities (product of floor(capacity/step)+1) is too large to index; raise `step`",
        );
    }
    let acts = rd.tables(root, "", "activity", true).unwrap_or_default();
    for (a, (&act, at)) in acts.iter().zip(&mission.activities).enumerate() {
        let parent = entry_name("activity", Some(&at.name), a);
        let levels = rd.tables(act, &parent, "level", true).unwrap_or_default();
        let names: Vec<&str> = at.levels.iter().map(|l| l.name.as_str()).collect();
        ext.graphs[a] = read_graph(rd, act, &levels, &parent, &names);
        for (l, (&lvl, level)) in levels.iter().zip(&at.levels).enumerate() {
            let entry = join(&parent, &entry_name("level", Some(&level.name), l));
            let le = &mut ext.activities[a][l];
            read_level(rd, lvl, &entry, le);
            let modules = rd.tables(lvl, &entry, "module", false).unwrap_or_default();
            for (j, (&m, module)) in modules.iter().zip(&level.modules).enumerate() {
                let mentry = join(&entry, &entry_name("module", Some(&module.name), j));
                let rows = rd.tables(m, &mentry, "outcomes", false).unwrap_or_default();
                for (k, &row) in rows.iter().enumerate() {
                    let rentry = join(&mentry, &format!("outcome row {}", k + 1));
                    if let Some(renew) = read_renew(rd, row, &rentry, &ext.renewable, mission) {
                        if let Some(slot) = ext.activities[a][l].renew[j].get_mut(k) {
                            *slot = renew;
                        }
                    }
                }
            }
        }
    }
    if ext.graphs.iter().any(Option::is_some) {
        check_graph_levels(rd, &acts, mission, &ext);
    }
    ext.order = read_order(rd, root, mission);
    ext
}

/// `retries` is not part of the task-graph model: report it on graph activities.
fn check_graph_levels(rd: &mut Reader<'_>, acts: &[Tab<'_>], mission: &Mission, ext: &Extensions) {
    for (a, (&act, at)) in acts.iter().zip(&mission.activities).enumerate() {
        if ext.graphs[a].is_none() {
            continue;
        }
        let parent = entry_name("activity", Some(&at.name), a);
        let levels = rd.tables(act, &parent, "level", true).unwrap_or_default();
        for (l, (&lvl, level)) in levels.iter().zip(&at.levels).enumerate() {
            let le = &ext.activities[a][l];
            if le.retries > 0 || le.unbounded {
                let entry = join(&parent, &entry_name("level", Some(&level.name), l));
                let span = rd.span_of(lvl, "retries");
                rd.report(
                    &span,
                    &entry,
                    "`retries` is not supported in a task graph (an activity whose levels use `after`/`after_any`)",
                );
            }
        }
    }
}

/// A list of names (`after = ["a", "b"]`), each with its span; `None` after a report.
fn read_names(
    rd: &mut Reader<'_>,
    tab: Tab<'_>,
    entry: &str,
    key: &str,
) -> Option<Vec<(String, Option<std::ops::Range<usize>>)>> {
    let arr = rd.array(tab, entry, key, false)?;
    let mut out = Vec::new();
    let mut ok = true;
    for (k, v) in arr.iter().enumerate() {
        match v.as_str() {
            Some(s) => out.push((s.to_string(), v.span())),
            None => {
                rd.report(
                    &v.span(),
                    entry,
                    format!(
                        "`{key}` element {} must be a name (a string), not {}",
                        k + 1,
                        describe(v)
                    ),
                );
                ok = false;
            }
        }
    }
    ok.then_some(out)
}

/// Resolve `names` against `known[..before]`; report unknown, later and repeated names.
fn resolve(
    rd: &mut Reader<'_>,
    entry: &str,
    key: &str,
    what: &str,
    names: &[(String, Option<std::ops::Range<usize>>)],
    known: &[Option<&str>],
    before: usize,
) -> Option<Vec<usize>> {
    let mut out = Vec::new();
    let mut ok = true;
    for (name, span) in names {
        match known.iter().position(|k| *k == Some(name.as_str())) {
            Some(k) if k < before => {
                if out.contains(&k) {
                    rd.report(span, entry, format!("`{key}` names {what} {name:?} twice"));
                    ok = false;
                } else {
                    out.push(k);
                }
            }
            Some(_) => {
                rd.report(
                    span,
                    entry,
                    format!(
                        "`{key}` names {what} {name:?}, which is not earlier in the file; list {what}s so that each comes after those it names (this also rules out cycles)"
                    ),
                );
                ok = false;
            }
            None => {
                let list: Vec<String> = known[..before]
                    .iter()
                    .flatten()
                    .map(|k| format!("{k:?}"))
                    .collect();
                rd.report(
                    span,
                    entry,
                    format!(
                        "`{key}` names unknown {what} {name:?} (earlier {what}s: {})",
                        if list.is_empty() {
                            "none".to_string()
                        } else {
                            list.join(", ")
                        }
                    ),
                );
                ok = false;
            }
        }
    }
    out.sort_unstable();
    ok.then_some(out)
}

/// The task graph of one activity, if any of its levels has `after`/`after_any`.
fn read_graph(
    rd: &mut Reader<'_>,
    act: Tab<'_>,
    levels: &[Tab<'_>],
    parent: &str,
    names: &[&str],
) -> Option<TaskGraph> {
    let uses = levels
        .iter()
        .any(|t| t.table.contains_key("after") || t.table.contains_key("after_any"));
    if !uses {
        return None;
    }
    let known: Vec<Option<&str>> = names.iter().map(|n| Some(*n)).collect();
    let mut graph = TaskGraph {
        preds: vec![Vec::new(); levels.len()],
        join: vec![Join::All; levels.len()],
    };
    let mut ok = true;
    for (l, &lvl) in levels.iter().enumerate() {
        let entry = join(parent, &entry_name("level", names.get(l).copied(), l));
        let all = lvl.table.contains_key("after");
        let any = lvl.table.contains_key("after_any");
        if all && any {
            let span = rd.span_of(lvl, "after_any");
            rd.report(
                &span,
                &entry,
                "a level has `after` (all needed, minimum quality) or `after_any` (alternatives, maximum quality), not both",
            );
            ok = false;
            continue;
        }
        let key = if any { "after_any" } else { "after" };
        if !(all || any) {
            continue;
        }
        graph.join[l] = if any { Join::Any } else { Join::All };
        match read_names(rd, lvl, &entry, key)
            .and_then(|n| resolve(rd, &entry, key, "level", &n, &known, l))
        {
            Some(p) => graph.preds[l] = p,
            None => ok = false,
        }
    }
    if levels.len() > MAX_GRAPH_LEVELS {
        let span = rd.span_of(act, "level");
        rd.report(
            &span,
            parent,
            format!(
                "a task graph has at most {MAX_GRAPH_LEVELS} levels, this one {} (the state holds a bitmask of finished levels)",
                levels.len()
            ),
        );
        ok = false;
    }
    if ok {
        let n = levels.len();
        let mut used = vec![false; n];
        for p in &graph.preds {
            for &k in p {
                used[k] = true;
            }
        }
        for (l, &u) in used.iter().enumerate().take(n.saturating_sub(1)) {
            if !u {
                let entry = join(parent, &entry_name("level", names.get(l).copied(), l));
                rd.report(
                    &levels[l].span(),
                    &entry,
                    "no later level names this level in `after`/`after_any`: in a task graph the last level is the only sink (it gives the activity's quality), so this level's quality would be lost",
                );
                ok = false;
            }
        }
    }
    ok.then_some(graph)
}

/// The plan's precedence constraints, if any entry has `after`.
fn read_order(rd: &mut Reader<'_>, root: Tab<'_>, mission: &Mission) -> Option<PlanOrder> {
    let tabs = rd.tables(root, "", "plan", true).unwrap_or_default();
    let mut ids: Vec<Option<String>> = Vec::new();
    let mut ok = true;
    for (i, &tab) in tabs.iter().enumerate() {
        let entry = format!("plan entry {}", i + 1);
        let id = if tab.table.contains_key("id") {
            match rd.string(tab, &entry, "id", false) {
                Some(s) if s.trim().is_empty() => {
                    let span = rd.span_of(tab, "id");
                    rd.report(&span, &entry, "`id` must not be empty");
                    ok = false;
                    None
                }
                Some(s) => {
                    if ids.iter().any(|x| x.as_deref() == Some(s.as_str())) {
                        let span = rd.span_of(tab, "id");
                        rd.report(&span, &entry, format!("duplicate plan `id` {s:?}"));
                        ok = false;
                    }
                    Some(s)
                }
                None => {
                    ok = false;
                    None
                }
            }
        } else {
            None
        };
        ids.push(id);
    }
    if !tabs.iter().any(|t| t.table.contains_key("after")) {
        return None;
    }
    let known: Vec<Option<&str>> = ids.iter().map(|s| s.as_deref()).collect();
    let mut after = vec![Vec::new(); tabs.len()];
    for (i, &tab) in tabs.iter().enumerate() {
        if !tab.table.contains_key("after") {
            continue;
        }
        let entry = format!("plan entry {}", i + 1);
        match read_names(rd, tab, &entry, "after")
            .and_then(|n| resolve(rd, &entry, "after", "plan id", &n, &known, i))
        {
            Some(p) => after[i] = p,
            None => ok = false,
        }
    }
    if mission.plan.len() > MAX_PARTIAL_PLAN {
        let span = rd.span_of(root, "plan");
        rd.report(
            &span,
            "",
            format!(
                "a partially ordered plan has at most {MAX_PARTIAL_PLAN} entries, this one {}",
                mission.plan.len()
            ),
        );
        ok = false;
    }
    (ok && after.len() == mission.plan.len()).then_some(PlanOrder { ids, after })
}

fn read_level(rd: &mut Reader<'_>, lvl: Tab<'_>, entry: &str, le: &mut LevelExt) {
    if let Some(v) = rd.value(lvl, entry, "abort", false) {
        match v {
            Value::Boolean(b) => le.abort = *b.value(),
            other => rd.report(
                &other.span(),
                entry,
                format!("`abort` must be true or false, not {}", describe(other)),
            ),
        }
    }
    if let Some(Value::String(s)) = lvl.table.get("retries").and_then(|i| i.as_value()) {
        if s.value() == "unbounded" {
            le.unbounded = true;
        } else {
            rd.report(
                &s.span(),
                entry,
                format!(
                    "`retries` must be a count 0..={MAX_RETRIES} or \"unbounded\", not {:?}",
                    s.value()
                ),
            );
        }
    } else if let Some(k) = rd.uint(lvl, entry, "retries", false) {
        match u32::try_from(k) {
            Ok(k) if k <= MAX_RETRIES => le.retries = k,
            _ => {
                let span = rd.span_of(lvl, "retries");
                rd.report(
                    &span,
                    entry,
                    format!("`retries` = {k} is out of range 0..={MAX_RETRIES} (each retry multiplies the level's states)"),
                );
            }
        }
    }
}

fn read_renew(
    rd: &mut Reader<'_>,
    row: Tab<'_>,
    entry: &str,
    renewable: &[bool],
    mission: &Mission,
) -> Option<Vec<u64>> {
    row.table.get("renew")?;
    let arr = rd.array(row, entry, "renew", false)?;
    let mut out = Vec::new();
    let mut ok = true;
    for (k, v) in arr.iter().enumerate() {
        match rd.uint_value(v, entry, &format!("`renew` element {}", k + 1)) {
            Some(n) => {
                if n > 0 && !renewable.get(k).copied().unwrap_or(true) {
                    let name = mission.resources.get(k).map_or("", |r| r.name.as_str());
                    rd.report(
                        &v.span(),
                        entry,
                        format!(
                            "`renew` element {} renews resource {name:?}, which has no `capacity` (it is not renewable); give it a `capacity` or renew 0",
                            k + 1
                        ),
                    );
                    ok = false;
                }
                out.push(n);
            }
            None => ok = false,
        }
    }
    let n = mission.resources.len();
    if arr.len() != n {
        rd.report(
            &rd.span_of(row, "renew"),
            entry,
            format!(
                "`renew` has {} values but the mission has {n} resource(s): give one amount per [[resource]], in order",
                arr.len()
            ),
        );
        ok = false;
    }
    ok.then_some(out)
}
