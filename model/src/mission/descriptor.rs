//! A module's descriptor in a mission file: its `outcomes` rows, or its factored
//! `quality` and `consumption` lists (docs/mission-format.md), each row checked and
//! reported with its line.

use toml_edit::Value;

use super::factored::{expand, ConsumptionRow, QualityRow};
use super::reader::{check_keys, describe, join, Reader, Tab};
use super::validate;
use super::{Outcome, QualityRange, Use};

const OUTCOME_KEYS: &[&str] = &["from", "q", "p", "use"];
const QUALITY_KEYS: &[&str] = &["from", "q", "p"];
const CONSUMPTION_KEYS: &[&str] = &["from", "p", "use"];
const OUTCOME_EXT_KEYS: &[(&str, &str)] = &[("renew", "renewable resources")];

/// A module's descriptor: its `outcomes` rows, or the product of its factored
/// `quality` and `consumption` lists (see `factored.rs`). Every list present is
/// checked, so a module that mixes the two forms also gets its rows' problems.
pub(super) fn parse_descriptor(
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
