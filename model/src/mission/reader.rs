//! A small typed walker over a parsed TOML document that collects problems instead of
//! stopping at the first one. Every accessor reports a wrong type, a missing key or an
//! unknown key as a [`Problem`] naming the entry and the line, and returns `None`.

use std::ops::Range;

use toml_edit::{ImDocument, Item, TableLike, Value};

use super::error::{MissionError, Problem};

/// A table from either `[[header]]` / `[header]` syntax or an inline `{ ... }` table.
#[derive(Clone, Copy)]
pub(crate) struct Tab<'d> {
    pub table: &'d dyn TableLike,
    /// Byte offset where the table starts (its header), when known.
    pub start: Option<usize>,
}

impl Tab<'_> {
    pub fn span(&self) -> Option<Range<usize>> {
        self.start.map(|s| s..s)
    }
}

/// Collects problems for one file.
pub(crate) struct Reader<'a> {
    origin: &'a str,
    line_starts: Vec<usize>,
    pub problems: Vec<Problem>,
    /// Refuse the extension keys (an uplinked plan file, which is always a totally
    /// ordered plan); each one present is reported once.
    pub refuse_extensions: bool,
    /// Some table holds an extension key (their values are read only then, so a base
    /// file, large generated ones included, builds no extension data).
    pub saw_extension_key: bool,
}

impl<'a> Reader<'a> {
    pub fn new(origin: &'a str, text: &str) -> Reader<'a> {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        Reader {
            origin,
            line_starts,
            problems: Vec::new(),
            refuse_extensions: false,
            saw_extension_key: false,
        }
    }

    /// 1-based line of a byte span.
    pub fn line(&self, span: &Option<Range<usize>>) -> Option<usize> {
        let start = span.as_ref()?.start;
        Some(self.line_starts.partition_point(|&s| s <= start))
    }

    pub fn report(&mut self, span: &Option<Range<usize>>, entry: &str, message: impl Into<String>) {
        let line = self.line(span);
        self.problems.push(Problem {
            origin: self.origin.to_string(),
            line,
            entry: entry.to_string(),
            message: message.into(),
        });
    }

    /// Report every key of `tab` that is not in `allowed`.
    pub fn check_keys(&mut self, tab: Tab<'_>, entry: &str, allowed: &[&str]) {
        let names: Vec<&str> = tab.table.iter().map(|(k, _)| k).collect();
        for name in names {
            if !allowed.contains(&name) {
                let span = tab
                    .table
                    .key(name)
                    .and_then(|k| k.span())
                    .or_else(|| tab.table.get(name).and_then(|i| i.span()));
                self.report(
                    &span,
                    entry,
                    format!(
                        "unknown key `{name}` (allowed here: {})",
                        allowed
                            .iter()
                            .map(|a| format!("`{a}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                );
            }
        }
    }

    /// Span of `key` in `tab` (the value's span, else the key's, else the table's).
    pub fn span_of(&self, tab: Tab<'_>, key: &str) -> Option<Range<usize>> {
        tab.table
            .get(key)
            .and_then(|i| i.span())
            .or_else(|| tab.table.key(key).and_then(|k| k.span()))
            .or_else(|| tab.span())
    }

    /// A required or optional value; reports a missing required key.
    pub fn value<'d>(
        &mut self,
        tab: Tab<'d>,
        entry: &str,
        key: &str,
        required: bool,
    ) -> Option<&'d Value> {
        match tab.table.get(key) {
            None | Some(Item::None) => {
                if required {
                    self.report(&tab.span(), entry, format!("missing required key `{key}`"));
                }
                None
            }
            Some(Item::Value(v)) => Some(v),
            Some(other) => {
                let span = self.span_of(tab, key);
                self.report(
                    &span,
                    entry,
                    format!("`{key}` must be a value, not a {}", other.type_name()),
                );
                None
            }
        }
    }

    pub fn string(
        &mut self,
        tab: Tab<'_>,
        entry: &str,
        key: &str,
        required: bool,
    ) -> Option<String> {
        let v = self.value(tab, entry, key, required)?;
        match v.as_str() {
            Some(s) => Some(s.to_string()),
            None => {
                self.report(
                    &v.span(),
                    entry,
                    format!("`{key}` must be a string, not {}", describe(v)),
                );
                None
            }
        }
    }

    /// A non-negative integer (floats such as `3.0` are rejected: values are exact
    /// integers in base units).
    pub fn uint(&mut self, tab: Tab<'_>, entry: &str, key: &str, required: bool) -> Option<u64> {
        let v = self.value(tab, entry, key, required)?;
        self.uint_value(v, entry, &format!("`{key}`"))
    }

    pub fn uint_value(&mut self, v: &Value, entry: &str, what: &str) -> Option<u64> {
        match v {
            Value::Integer(i) => {
                let i = *i.value();
                match u64::try_from(i) {
                    Ok(u) => Some(u),
                    Err(_) => {
                        self.report(
                            &v.span(),
                            entry,
                            format!("{what} must be a non-negative integer, got {i}"),
                        );
                        None
                    }
                }
            }
            _ => {
                self.report(
                    &v.span(),
                    entry,
                    format!(
                        "{what} must be a non-negative integer (exact, in base units), not {}",
                        describe(v)
                    ),
                );
                None
            }
        }
    }

    /// A finite number (integers are accepted and converted).
    pub fn number(&mut self, tab: Tab<'_>, entry: &str, key: &str, required: bool) -> Option<f64> {
        let v = self.value(tab, entry, key, required)?;
        self.number_value(v, entry, &format!("`{key}`"))
    }

    pub fn number_value(&mut self, v: &Value, entry: &str, what: &str) -> Option<f64> {
        let x = match v {
            Value::Float(f) => *f.value(),
            Value::Integer(i) => *i.value() as f64,
            _ => {
                self.report(
                    &v.span(),
                    entry,
                    format!("{what} must be a number, not {}", describe(v)),
                );
                return None;
            }
        };
        if x.is_finite() {
            Some(x)
        } else {
            self.report(&v.span(), entry, format!("{what} must be finite, got {x}"));
            None
        }
    }

    /// An array value.
    pub fn array<'d>(
        &mut self,
        tab: Tab<'d>,
        entry: &str,
        key: &str,
        required: bool,
    ) -> Option<&'d toml_edit::Array> {
        let v = self.value(tab, entry, key, required)?;
        match v.as_array() {
            Some(a) => Some(a),
            None => {
                self.report(
                    &v.span(),
                    entry,
                    format!("`{key}` must be an array, not {}", describe(v)),
                );
                None
            }
        }
    }

    /// An array of tables, written either as `[[key]]` headers or as an inline array
    /// of `{ ... }` tables. `None` (after a report if required) when absent or wrong.
    pub fn tables<'d>(
        &mut self,
        tab: Tab<'d>,
        entry: &str,
        key: &str,
        required: bool,
    ) -> Option<Vec<Tab<'d>>> {
        match tab.table.get(key) {
            None | Some(Item::None) => {
                if required {
                    self.report(
                        &tab.span(),
                        entry,
                        format!("missing `{key}`: expected one or more [[{key}]] tables"),
                    );
                }
                None
            }
            Some(Item::ArrayOfTables(a)) => Some(
                a.iter()
                    .map(|t| Tab {
                        table: t as &dyn TableLike,
                        start: t.span().map(|r| r.start),
                    })
                    .collect(),
            ),
            Some(Item::Value(Value::Array(a))) => {
                let mut out = Vec::new();
                let mut ok = true;
                for (i, v) in a.iter().enumerate() {
                    match v {
                        Value::InlineTable(t) => out.push(Tab {
                            table: t as &dyn TableLike,
                            start: t.span().map(|r| r.start),
                        }),
                        other => {
                            ok = false;
                            self.report(
                                &other.span(),
                                entry,
                                format!(
                                    "`{key}` element {} must be a table, not {}",
                                    i + 1,
                                    describe(other)
                                ),
                            );
                        }
                    }
                }
                ok.then_some(out)
            }
            Some(other) => {
                let span = self.span_of(tab, key);
                self.report(
                    &span,
                    entry,
                    format!(
                        "`{key}` must be an array of tables ([[{key}]]), not a {}",
                        other.type_name()
                    ),
                );
                None
            }
        }
    }
}

/// "a string \"x\"", "the float 1.5", ... for messages.
pub(crate) fn describe(v: &Value) -> String {
    match v {
        Value::String(s) => format!("the string {:?}", s.value()),
        Value::Integer(i) => format!("the integer {}", i.value()),
        Value::Float(f) => format!("the float {:?}", f.value()),
        Value::Boolean(b) => format!("the boolean {}", b.value()),
        Value::Datetime(_) => "a datetime".to_string(),
        Value::Array(_) => "an array".to_string(),
        Value::InlineTable(_) => "a table".to_string(),
    }
}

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

/// The name of an entry in messages: its `name` if it has one, else its 1-based index.
pub(crate) fn entry_name(kind: &str, name: Option<&str>, index: usize) -> String {
    match name {
        Some(n) => format!("{kind} {n:?}"),
        None => format!("{kind} {}", index + 1),
    }
}

/// The path of a child entry in messages (`activity "drive" / level 2`).
pub(crate) fn join(parent: &str, child: &str) -> String {
    if parent.is_empty() {
        child.to_string()
    } else {
        format!("{parent} / {child}")
    }
}
