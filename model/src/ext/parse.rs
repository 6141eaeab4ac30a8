//! Reading the extension keys of [`super`] from an already parsed mission document.
//!
//! Runs only after the base model of the same document parsed without a problem, so
//! the table structure is known to be well formed and every index lines up with the
//! [`Mission`]; extension problems are therefore reported once the base ones are
//! fixed. Entries are named exactly as the base loader names them.

use toml_edit::{ImDocument, TableLike, Value};

use super::{Extensions, LevelExt, MAX_RETRIES};
use crate::mission::parse::{entry_name, join};
use crate::mission::reader::{describe, Reader, Tab};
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
        for (l, (&lvl, level)) in levels.iter().zip(&at.levels).enumerate() {
            let entry = join(&parent, &entry_name("level", Some(&level.name), l));
            let le = &mut ext.activities[a][l];
            read_level(rd, lvl, &entry, le);
            let modules = rd.tables(lvl, &entry, "module", false).unwrap_or_default();
            for (j, (&m, module)) in modules.iter().zip(&level.modules).enumerate() {
                let mentry = join(&entry, &entry_name("module", Some(&module.name), j));
                let rows = rd.tables(m, &mentry, "outcomes", true).unwrap_or_default();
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
    ext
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
    if let Some(k) = rd.uint(lvl, entry, "retries", false) {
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
