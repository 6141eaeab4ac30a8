//! Fast path of the mission loader, for big generated files (issue 3: the Figure-2
//! files are 0.2 to 2.7 MB of outcome rows, and `toml_edit` plus the walker of
//! [`super::parse`] took about 100 ns per byte, more than the solve itself).
//!
//! It reads only the plain subset of TOML that mission files are written in (bare
//! keys, the five `[[...]]` headers of DESIGN section 2, basic strings without
//! escapes, decimal integers and floats, arrays, one-line inline tables for outcome
//! rows, comments) straight into a [`Mission`], checking the rules of
//! [`super::parse`] as it goes. It never reports a problem: on anything outside that
//! subset, and on anything the full loader would refuse, it gives up (`None`) and the
//! caller runs the full loader, so error messages (file:line, entry path) still come
//! from one place. Giving up is always safe; accepting is the only thing that must
//! agree with the full loader, and `model/tests/mission_fast.rs` holds the two
//! against each other (same `Mission`, same model hash) on every shipped mission and
//! on the mission fuzzer's inputs.
//!
//! Numbers are converted exactly as `toml_edit` does (`str::parse` of the decimal
//! text, `i as f64` where an integer stands for a number), so the values, and the
//! model hash, are bit-identical.

use std::path::Path;

use super::validate;
use super::{
    ActivityType, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource,
    MAX_MODULES_PER_LEVEL, MAX_QUALITY_LEVELS, MAX_RESOURCES,
};

/// Parse and validate `text` if it is plain and valid; `None` means "ask the full
/// loader" (which then either accepts the same mission or reports the problems).
pub(crate) fn parse(text: &str, origin: &str) -> Option<Mission> {
    let raw = Scanner::new(text).document()?;
    build(raw, origin)
}

/// Give up: the full loader decides.
type Fast<T> = Option<T>;

#[derive(Default)]
struct RawMission<'a> {
    name: Option<&'a str>,
    quality_levels: Option<i64>,
    resources: Vec<RawResource<'a>>,
    activities: Vec<RawActivity<'a>>,
    plan: Vec<RawPlan<'a>>,
}

#[derive(Default)]
struct RawResource<'a> {
    name: Option<&'a str>,
    unit: Option<&'a str>,
    initial: Option<u64>,
    step: Option<u64>,
}

#[derive(Default)]
struct RawActivity<'a> {
    name: Option<&'a str>,
    reward: Option<Vec<f64>>,
    levels: Vec<RawLevel<'a>>,
}

#[derive(Default)]
struct RawLevel<'a> {
    name: Option<&'a str>,
    modules: Vec<RawModule<'a>>,
}

#[derive(Default)]
struct RawModule<'a> {
    name: Option<&'a str>,
    outcomes: Option<Vec<RawRow>>,
}

struct RawRow {
    from: Option<(u64, u64)>,
    q: u64,
    p: f64,
    use_: Vec<u64>,
}

#[derive(Default)]
struct RawPlan<'a> {
    activity: Option<&'a str>,
    weight: Option<f64>,
}

/// The table the key/value lines currently go to (the last header seen).
#[derive(Clone, Copy, PartialEq)]
enum Table {
    Root,
    Resource,
    Activity,
    Level,
    Module,
    Plan,
}

/// A number as written: TOML keeps integers and floats apart (integer fields refuse
/// floats, even `3.0`).
enum Number {
    Int(i64),
    Float(f64),
}

struct Scanner<'a> {
    text: &'a str,
    b: &'a [u8],
    i: usize,
}

/// Set `slot` once; a key given twice is a TOML error (the full loader reports it).
fn set<T>(slot: &mut Option<T>, value: T) -> Fast<()> {
    if slot.is_some() {
        return None;
    }
    *slot = Some(value);
    Some(())
}

fn uint(n: Number) -> Fast<u64> {
    match n {
        Number::Int(i) => u64::try_from(i).ok(),
        Number::Float(_) => None,
    }
}

fn float(n: Number) -> Fast<f64> {
    let x = match n {
        Number::Int(i) => i as f64,
        Number::Float(f) => f,
    };
    x.is_finite().then_some(x)
}

impl<'a> Scanner<'a> {
    fn new(text: &'a str) -> Scanner<'a> {
        Scanner {
            text,
            b: text.as_bytes(),
            i: 0,
        }
    }

    fn peek(&self) -> Option<u8> {
        self.b.get(self.i).copied()
    }

    fn skip_spaces(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t')) {
            self.i += 1;
        }
    }

    /// A comment to the end of the line (not the newline); only tab and printable
    /// characters are allowed in it.
    fn comment(&mut self) -> Fast<()> {
        debug_assert_eq!(self.peek(), Some(b'#'));
        self.i += 1;
        while let Some(c) = self.peek() {
            match c {
                b'\n' | b'\r' => break,
                b'\t' => {}
                0..=0x1f | 0x7f => return None,
                _ => {}
            }
            self.i += 1;
        }
        Some(())
    }

    /// A newline (`\n` or `\r\n`); `Some(false)` at the end of the text.
    fn newline(&mut self) -> Fast<bool> {
        match self.peek() {
            None => Some(false),
            Some(b'\n') => {
                self.i += 1;
                Some(true)
            }
            Some(b'\r') if self.b.get(self.i + 1) == Some(&b'\n') => {
                self.i += 2;
                Some(true)
            }
            Some(_) => None,
        }
    }

    /// Spaces, an optional comment, then the end of the line or of the text.
    fn end_of_line(&mut self) -> Fast<()> {
        self.skip_spaces();
        if self.peek() == Some(b'#') {
            self.comment()?;
        }
        self.newline().map(|_| ())
    }

    /// Whitespace, newlines and comments (between array elements).
    fn skip_blank(&mut self) -> Fast<()> {
        loop {
            match self.peek() {
                Some(b' ' | b'\t') => self.i += 1,
                Some(b'#') => self.comment()?,
                Some(b'\n' | b'\r') => {
                    self.newline()?;
                }
                _ => return Some(()),
            }
        }
    }

    fn document(mut self) -> Fast<RawMission<'a>> {
        let mut m = RawMission::default();
        let mut table = Table::Root;
        loop {
            self.skip_spaces();
            match self.peek() {
                None => return Some(m),
                Some(b'#') => {
                    self.comment()?;
                    self.newline()?;
                }
                Some(b'\n' | b'\r') => {
                    self.newline()?;
                }
                Some(b'[') => {
                    table = self.header(&mut m)?;
                    self.end_of_line()?;
                }
                Some(_) => {
                    self.key_value(&mut m, table)?;
                    self.end_of_line()?;
                }
            }
        }
    }

    /// One of the five array-of-tables headers, written tightly; it opens a new entry.
    fn header(&mut self, m: &mut RawMission<'a>) -> Fast<Table> {
        let rest = &self.b[self.i..];
        let headers: [(&[u8], Table); 5] = [
            (b"[[resource]]", Table::Resource),
            (b"[[activity]]", Table::Activity),
            (b"[[activity.level]]", Table::Level),
            (b"[[activity.level.module]]", Table::Module),
            (b"[[plan]]", Table::Plan),
        ];
        let (h, table) = headers.into_iter().find(|(h, _)| rest.starts_with(h))?;
        self.i += h.len();
        match table {
            Table::Resource => m.resources.push(RawResource::default()),
            Table::Activity => m.activities.push(RawActivity::default()),
            // A sub-table header without its parent entry means something else in TOML.
            Table::Level => m.activities.last_mut()?.levels.push(RawLevel::default()),
            Table::Module => m
                .activities
                .last_mut()?
                .levels
                .last_mut()?
                .modules
                .push(RawModule::default()),
            Table::Plan => m.plan.push(RawPlan::default()),
            Table::Root => unreachable!("not a header"),
        }
        Some(table)
    }

    /// A bare key followed by `=`.
    fn key(&mut self) -> Fast<&'a str> {
        let start = self.i;
        while matches!(
            self.peek(),
            Some(b'a'..=b'z' | b'A'..=b'Z' | b'0'..=b'9' | b'_' | b'-')
        ) {
            self.i += 1;
        }
        if self.i == start {
            return None;
        }
        let key = &self.text[start..self.i];
        self.skip_spaces();
        if self.peek() != Some(b'=') {
            return None;
        }
        self.i += 1;
        self.skip_spaces();
        Some(key)
    }

    fn key_value(&mut self, m: &mut RawMission<'a>, table: Table) -> Fast<()> {
        let key = self.key()?;
        match (table, key) {
            (Table::Root, "name") => set(&mut m.name, self.string()?),
            (Table::Root, "quality_levels") => match self.number()? {
                Number::Int(q) => set(&mut m.quality_levels, q),
                Number::Float(_) => None,
            },
            (Table::Resource, _) => {
                let r = m.resources.last_mut()?;
                match key {
                    "name" => set(&mut r.name, self.string()?),
                    "unit" => set(&mut r.unit, self.string()?),
                    "initial" => set(&mut r.initial, uint(self.number()?)?),
                    "step" => set(&mut r.step, uint(self.number()?)?),
                    _ => None,
                }
            }
            (Table::Activity, _) => {
                let a = m.activities.last_mut()?;
                match key {
                    "name" => set(&mut a.name, self.string()?),
                    "reward" => {
                        let mut out = Vec::new();
                        self.array(true, |s| {
                            out.push(float(s.number()?)?);
                            Some(())
                        })?;
                        set(&mut a.reward, out)
                    }
                    _ => None,
                }
            }
            (Table::Level, "name") => {
                let l = m.activities.last_mut()?.levels.last_mut()?;
                set(&mut l.name, self.string()?)
            }
            (Table::Module, _) => {
                let md = m
                    .activities
                    .last_mut()?
                    .levels
                    .last_mut()?
                    .modules
                    .last_mut()?;
                match key {
                    "name" => set(&mut md.name, self.string()?),
                    "outcomes" => {
                        let mut rows = Vec::new();
                        self.array(true, |s| {
                            rows.push(s.row()?);
                            Some(())
                        })?;
                        set(&mut md.outcomes, rows)
                    }
                    _ => None,
                }
            }
            (Table::Plan, _) => {
                let p = m.plan.last_mut()?;
                match key {
                    "activity" => set(&mut p.activity, self.string()?),
                    "weight" => set(&mut p.weight, float(self.number()?)?),
                    _ => None,
                }
            }
            _ => None,
        }
    }

    /// A basic string without escapes (anything else: the full loader).
    fn string(&mut self) -> Fast<&'a str> {
        if self.peek() != Some(b'"') || self.b[self.i..].starts_with(b"\"\"\"") {
            return None;
        }
        self.i += 1;
        let start = self.i;
        loop {
            match self.peek()? {
                b'"' => break,
                b'\\' | 0..=0x08 | 0x0a..=0x1f | 0x7f => return None,
                _ => self.i += 1,
            }
        }
        let s = &self.text[start..self.i];
        self.i += 1;
        Some(s)
    }

    fn digits(&mut self) -> usize {
        let start = self.i;
        while matches!(self.peek(), Some(b'0'..=b'9')) {
            self.i += 1;
        }
        self.i - start
    }

    /// A decimal integer or float in TOML's strict form (no `_`, no leading zeros, a
    /// digit on both sides of `.`), followed by a delimiter.
    fn number(&mut self) -> Fast<Number> {
        let start = self.i;
        let negative = self.peek() == Some(b'-');
        if matches!(self.peek(), Some(b'+' | b'-')) {
            self.i += 1;
        }
        let int_start = self.i;
        // The integer part's value, accumulated while scanning (`None` past u64).
        let mut magnitude = Some(0u64);
        while let Some(c @ b'0'..=b'9') = self.peek() {
            magnitude = magnitude
                .and_then(|m| m.checked_mul(10))
                .and_then(|m| m.checked_add(u64::from(c - b'0')));
            self.i += 1;
        }
        let n = self.i - int_start;
        if n == 0 || (n > 1 && self.b[int_start] == b'0') {
            return None;
        }
        let mut is_float = false;
        if self.peek() == Some(b'.') {
            self.i += 1;
            if self.digits() == 0 {
                return None;
            }
            is_float = true;
        }
        if matches!(self.peek(), Some(b'e' | b'E')) {
            self.i += 1;
            if matches!(self.peek(), Some(b'+' | b'-')) {
                self.i += 1;
            }
            if self.digits() == 0 {
                return None;
            }
            is_float = true;
        }
        match self.peek() {
            None | Some(b' ' | b'\t' | b',' | b']' | b'}' | b'#' | b'\r' | b'\n') => {}
            Some(_) => return None,
        }
        if is_float {
            self.text[start..self.i].parse().ok().map(Number::Float)
        } else {
            // Out of i64 range is a TOML error.
            let m = magnitude?;
            let i = if negative {
                0i64.checked_sub_unsigned(m)?
            } else {
                i64::try_from(m).ok()?
            };
            Some(Number::Int(i))
        }
    }

    /// `[ e, e, ... ]` with an optional trailing comma; `multiline` allows newlines
    /// and comments between elements (not inside an inline table).
    fn array(
        &mut self,
        multiline: bool,
        mut element: impl FnMut(&mut Self) -> Fast<()>,
    ) -> Fast<()> {
        if self.peek() != Some(b'[') {
            return None;
        }
        self.i += 1;
        let gap = |s: &mut Self| {
            if multiline {
                s.skip_blank()
            } else {
                s.skip_spaces();
                Some(())
            }
        };
        loop {
            gap(self)?;
            if self.peek() == Some(b']') {
                self.i += 1;
                return Some(());
            }
            element(self)?;
            gap(self)?;
            match self.peek()? {
                b',' => self.i += 1,
                b']' => {
                    self.i += 1;
                    return Some(());
                }
                _ => return None,
            }
        }
    }

    fn uints(&mut self) -> Fast<Vec<u64>> {
        let mut out = Vec::new();
        self.array(false, |s| {
            out.push(uint(s.number()?)?);
            Some(())
        })?;
        Some(out)
    }

    /// One outcome row `{ from = .., q = .., p = .., use = [..] }` on one line.
    fn row(&mut self) -> Fast<RawRow> {
        if self.peek() != Some(b'{') {
            return None;
        }
        self.i += 1;
        let (mut from, mut q, mut p, mut use_) = (None, None, None, None);
        loop {
            self.skip_spaces();
            match self.key()? {
                "from" => {
                    let range = if self.peek() == Some(b'[') {
                        // Exactly two bounds, without a Vec per row.
                        let (mut bounds, mut n) = ([0u64; 2], 0);
                        self.array(false, |s| {
                            *bounds.get_mut(n)? = uint(s.number()?)?;
                            n += 1;
                            Some(())
                        })?;
                        (n == 2).then_some((bounds[0], bounds[1]))?
                    } else {
                        let q = uint(self.number()?)?;
                        (q, q)
                    };
                    set(&mut from, range)?;
                }
                "q" => set(&mut q, uint(self.number()?)?)?,
                "p" => set(&mut p, float(self.number()?)?)?,
                "use" => set(&mut use_, self.uints()?)?,
                _ => return None,
            }
            self.skip_spaces();
            match self.peek()? {
                b',' => self.i += 1,
                b'}' => {
                    self.i += 1;
                    break;
                }
                _ => return None,
            }
        }
        Some(RawRow {
            from,
            q: q?,
            p: p?,
            use_: use_?,
        })
    }
}

/// A given name must not be blank.
fn given_name(n: &str) -> Fast<String> {
    (!n.trim().is_empty()).then(|| n.to_string())
}

fn unique(names: impl Iterator<Item = impl AsRef<str>>) -> Fast<()> {
    let names: Vec<_> = names.collect();
    let refs: Vec<&str> = names.iter().map(AsRef::as_ref).collect();
    validate::duplicates(&refs).is_empty().then_some(())
}

/// The rules of [`super::parse`], on the raw entries; `None` if any is broken.
fn build(raw: RawMission<'_>, origin: &str) -> Fast<Mission> {
    let name = match raw.name {
        Some(n) => n.to_string(),
        None => Path::new(origin)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| origin.to_string()),
    };
    let ql = usize::try_from(raw.quality_levels?).ok()?;
    if !(2..=MAX_QUALITY_LEVELS).contains(&ql) {
        return None;
    }
    if raw.resources.is_empty() || raw.resources.len() > MAX_RESOURCES {
        return None;
    }
    let resources = raw
        .resources
        .iter()
        .map(|r| {
            let step = r.step.unwrap_or(1);
            (step >= 1).then_some(())?;
            Some(Resource {
                name: given_name(r.name?)?,
                unit: r.unit.unwrap_or_default().to_string(),
                initial: r.initial?,
                step,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    unique(resources.iter().map(|r| &r.name))?;
    validate::grid_points(resources.iter().map(|r| (r.initial, r.step)))?;
    let n_resources = resources.len();

    if raw.activities.is_empty() {
        return None;
    }
    let activities = raw
        .activities
        .into_iter()
        .map(|a| activity(a, ql, n_resources))
        .collect::<Option<Vec<_>>>()?;
    unique(activities.iter().map(|a| &a.name))?;

    if raw.plan.is_empty() {
        return None;
    }
    let plan = raw
        .plan
        .iter()
        .map(|p| {
            let want = p.activity?;
            let activity = activities.iter().position(|a| a.name == want)?;
            let weight = p.weight.unwrap_or(1.0);
            (weight >= 0.0).then_some(PlanEntry { activity, weight })
        })
        .collect::<Option<Vec<_>>>()?;

    Some(Mission {
        name,
        quality_levels: ql,
        resources,
        activities,
        plan,
    })
}

fn activity(a: RawActivity<'_>, ql: usize, n_resources: usize) -> Fast<ActivityType> {
    let reward = a.reward?;
    if reward.len() != ql || a.levels.is_empty() {
        return None;
    }
    let levels = a
        .levels
        .into_iter()
        .enumerate()
        .map(|(i, l)| {
            let lname = match l.name {
                Some(n) => given_name(n)?,
                None => format!("level {}", i + 1),
            };
            if l.modules.len() > MAX_MODULES_PER_LEVEL {
                return None;
            }
            let modules = l
                .modules
                .into_iter()
                .enumerate()
                .map(|(j, md)| module(md, j, ql, n_resources))
                .collect::<Option<Vec<_>>>()?;
            unique(modules.iter().map(|m| &m.name))?;
            Some(Level {
                name: lname,
                modules,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    unique(levels.iter().map(|l| &l.name))?;
    Some(ActivityType {
        name: given_name(a.name?)?,
        reward,
        levels,
    })
}

fn module(md: RawModule<'_>, j: usize, ql: usize, n_resources: usize) -> Fast<Module> {
    let mname = match md.name {
        Some(n) => given_name(n)?,
        None => format!("module {}", j + 1),
    };
    let rows = md.outcomes?;
    if rows.is_empty() {
        return None;
    }
    let outcomes = rows
        .into_iter()
        .map(|r| {
            let (lo, hi) = r.from.unwrap_or((0, ql as u64 - 1));
            let ok = lo <= hi
                && hi < ql as u64
                && r.q < ql as u64
                && (0.0..=1.0).contains(&r.p)
                && r.use_.len() == n_resources;
            ok.then_some(Outcome {
                from: QualityRange {
                    lo: lo as usize,
                    hi: hi as usize,
                },
                q: r.q as usize,
                p: r.p,
                use_: r.use_,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    let sums: Vec<(QualityRange, f64)> = outcomes.iter().map(|o| (o.from, o.p)).collect();
    validate::coverage(&sums, ql).is_empty().then_some(Module {
        name: mname,
        outcomes,
    })
}
