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
//! text, `i as f64` where an integer stands for a number; outcome rows in the
//! generators' spelling take an exact shortcut that gives the same bits, see
//! [`number::probability`]), so the values, and the model hash, are bit-identical.
//!
//! It reads bytes, not a `str`, so that `load` can hand it a mapping of the file
//! (`source.rs`): outside strings and comments it accepts only ASCII, and it checks
//! that strings and comments are UTF-8, so it accepts exactly the texts the full
//! loader would get as valid UTF-8. Big texts are cut at module headers and read on
//! every core (`fast/split.rs`).

use std::path::Path;

use super::validate;
use super::{
    ActivityType, Level, Mission, Module, Outcome, PlanEntry, QualityRange, Resource, Use,
    MAX_MODULES_PER_LEVEL, MAX_QUALITY_LEVELS, MAX_RESOURCES,
};

/// Parse and validate `text` if it is plain and valid; `None` means "ask the full
/// loader" (which then either accepts the same mission or reports the problems).
pub(crate) fn parse(text: &str, origin: &str) -> Option<Mission> {
    parse_bytes(text.as_bytes(), origin)
}

/// [`parse`] on the raw bytes of a file (possibly a mapping, see `source.rs`): the
/// scanner accepts only ASCII outside strings and comments, and checks that those are
/// UTF-8, so it accepts exactly when the full loader would get valid UTF-8 text. It
/// never makes a `str` in place: strings and numbers are copied first.
pub(crate) fn parse_bytes(b: &[u8], origin: &str) -> Option<Mission> {
    let raw = split::document(b)?;
    build(raw, origin)
}

/// [`parse`] with the text cut into (at most) `chunks` chunks whatever its size (for
/// tests: the cut must never change the result).
pub(crate) fn parse_chunked(text: &str, origin: &str, chunks: usize) -> Option<Mission> {
    let raw = split::document_in(text.as_bytes(), chunks)?;
    build(raw, origin)
}

mod number;
mod split;
pub use split::PARALLEL_BYTES;

/// Give up: the full loader decides.
type Fast<T> = Option<T>;

#[derive(Default)]
struct RawMission {
    name: Option<String>,
    quality_levels: Option<i64>,
    resources: Vec<RawResource>,
    activities: Vec<RawActivity>,
    plan: Vec<RawPlan>,
}

#[derive(Default)]
struct RawResource {
    name: Option<String>,
    unit: Option<String>,
    initial: Option<u64>,
    step: Option<u64>,
}

#[derive(Default)]
struct RawActivity {
    name: Option<String>,
    reward: Option<Vec<f64>>,
    levels: Vec<RawLevel>,
}

#[derive(Default)]
struct RawLevel {
    name: Option<String>,
    modules: Vec<RawModule>,
}

#[derive(Default)]
struct RawModule {
    name: Option<String>,
    /// Rows already range-checked against `quality_levels` (their `use` length is
    /// checked in [`module`], as resources may be declared after activities).
    outcomes: Option<Vec<Outcome>>,
    /// What [`Scanner::outcome_rows`] found of the rows while reading them.
    checked: Rows,
}

/// Checks of a module's rows made as they are read (a second pass over a big module
/// cost a tenth of the loader's time, issue 3).
#[derive(Default)]
struct Rows {
    /// The `use` length of every row, `None` if they differ (or there are none).
    use_len: Option<usize>,
    /// Every input quality's rows sum to 1 ([`validate::coverage`] has no problem).
    covered: bool,
}

#[derive(Default)]
struct RawPlan {
    activity: Option<String>,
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
    b: &'a [u8],
    i: usize,
    /// Rows of the last module read: the capacity the next module's rows start with.
    /// Generated files give the modules of a level about as many rows each, so the
    /// rows are read straight into their own Vec with (almost) no growth, then shrunk
    /// in place (no scratch buffer and no copy of it, issue 3).
    rows_hint: usize,
    /// Probabilities converted by `str::parse` so far (see `number.rs`).
    decimals: number::Decimals,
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
    fn new(b: &'a [u8]) -> Scanner<'a> {
        Scanner {
            b,
            i: 0,
            rows_hint: 0,
            decimals: number::Decimals::default(),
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
    /// characters are allowed in it, and it must be UTF-8.
    fn comment(&mut self) -> Fast<()> {
        debug_assert_eq!(self.peek(), Some(b'#'));
        self.i += 1;
        let start = self.i;
        let mut ascii = true;
        while let Some(c) = self.peek() {
            match c {
                b'\n' | b'\r' => break,
                b'\t' => {}
                0..=0x1f | 0x7f => return None,
                0x80.. => ascii = false,
                _ => {}
            }
            self.i += 1;
        }
        if !ascii {
            std::str::from_utf8(&self.b[start..self.i]).ok()?;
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

    /// Statements into `m` until the end of the text or, with `root_only`, until the
    /// first header (left unread), the current table being `table`.
    fn statements(&mut self, m: &mut RawMission, mut table: Table, root_only: bool) -> Fast<()> {
        loop {
            self.skip_spaces();
            match self.peek() {
                None => return Some(()),
                Some(b'[') if root_only => return Some(()),
                Some(b'#') => {
                    self.comment()?;
                    self.newline()?;
                }
                Some(b'\n' | b'\r') => {
                    self.newline()?;
                }
                Some(b'[') => {
                    table = self.header(m)?;
                    self.end_of_line()?;
                }
                Some(_) => {
                    self.key_value(m, table)?;
                    self.end_of_line()?;
                }
            }
        }
    }

    /// One of the five array-of-tables headers, written tightly; it opens a new entry.
    fn header(&mut self, m: &mut RawMission) -> Fast<Table> {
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

    /// A bare key followed by `=` (ASCII by construction).
    fn key(&mut self) -> Fast<&'a [u8]> {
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
        let key = &self.b[start..self.i];
        self.skip_spaces();
        if self.peek() != Some(b'=') {
            return None;
        }
        self.i += 1;
        self.skip_spaces();
        Some(key)
    }

    fn key_value(&mut self, m: &mut RawMission, table: Table) -> Fast<()> {
        let key = self.key()?;
        match (table, key) {
            (Table::Root, b"name") => set(&mut m.name, self.string()?),
            (Table::Root, b"quality_levels") => match self.number()? {
                Number::Int(q) => set(&mut m.quality_levels, q),
                Number::Float(_) => None,
            },
            (Table::Resource, _) => {
                let r = m.resources.last_mut()?;
                match key {
                    b"name" => set(&mut r.name, self.string()?),
                    b"unit" => set(&mut r.unit, self.string()?),
                    b"initial" => set(&mut r.initial, uint(self.number()?)?),
                    b"step" => set(&mut r.step, uint(self.number()?)?),
                    _ => None,
                }
            }
            (Table::Activity, _) => {
                let a = m.activities.last_mut()?;
                match key {
                    b"name" => set(&mut a.name, self.string()?),
                    b"reward" => {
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
            (Table::Level, b"name") => {
                let l = m.activities.last_mut()?.levels.last_mut()?;
                set(&mut l.name, self.string()?)
            }
            (Table::Module, _) => {
                // Root keys come before every header, so `quality_levels` is known by
                // now if the file has it (without it the file is refused anyway).
                let ql = usize::try_from(m.quality_levels?).ok()?;
                let md = m
                    .activities
                    .last_mut()?
                    .levels
                    .last_mut()?
                    .modules
                    .last_mut()?;
                match key {
                    b"name" => set(&mut md.name, self.string()?),
                    b"outcomes" => {
                        let (rows, checked) = self.outcome_rows(ql)?;
                        md.checked = checked;
                        set(&mut md.outcomes, rows)
                    }
                    _ => None,
                }
            }
            (Table::Plan, _) => {
                let p = m.plan.last_mut()?;
                match key {
                    b"activity" => set(&mut p.activity, self.string()?),
                    b"weight" => set(&mut p.weight, float(self.number()?)?),
                    _ => None,
                }
            }
            _ => None,
        }
    }

    /// A basic string without escapes (anything else: the full loader), copied out
    /// and then checked to be UTF-8.
    fn string(&mut self) -> Fast<String> {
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
        let s = String::from_utf8(self.b[start..self.i].to_vec()).ok()?;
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
            float_text(&self.b[start..self.i]).map(Number::Float)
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
            if !self.comma_or(b']')? {
                return Some(());
            }
        }
    }

    /// After an element of a list closed by `close`: `,` (more may follow: true) or
    /// `close` (the list ends: false), consumed; anything else is not the fast path's.
    #[inline]
    fn comma_or(&mut self, close: u8) -> Fast<bool> {
        let more = match self.peek()? {
            b',' => true,
            c if c == close => false,
            _ => return None,
        };
        self.i += 1;
        Some(more)
    }

    /// A row's `use` amounts. More than [`MAX_RESOURCES`] amounts cannot match any
    /// mission's resources, so the fast path gives up on them.
    fn uints(&mut self) -> Fast<Use> {
        let (mut out, mut n) = ([0u64; MAX_RESOURCES], 0);
        self.array(false, |s| {
            *out.get_mut(n)? = uint(s.number()?)?;
            n += 1;
            Some(())
        })?;
        Use::from_array(out, n)
    }

    /// A module's `outcomes = [...]` array (as [`Scanner::array`] with one row per
    /// element), read into a Vec of [`Scanner::rows_hint`] rows to start with and
    /// shrunk to its length at the end: glibc shrinks a block in place, and the rows
    /// are never copied unless a module has more rows than the last one.
    fn outcome_rows(&mut self, ql: usize) -> Fast<(Vec<Outcome>, Rows)> {
        // Out of range is refused by `build`; checked here before `Sums` allocates.
        if self.peek() != Some(b'[') || !(2..=MAX_QUALITY_LEVELS).contains(&ql) {
            return None;
        }
        self.i += 1;
        let mut rows: Vec<Outcome> = Vec::with_capacity(self.rows_hint);
        let mut sums = validate::Sums::new(ql);
        let mut use_len = None;
        let mut uniform = true;
        loop {
            // A generated row is indented with spaces: no call for them.
            self.skip_spaces();
            if self.peek() != Some(b'{') {
                self.skip_blank()?;
            }
            if self.peek() == Some(b']') {
                self.i += 1;
                break;
            }
            let row = match self.generated_row(ql) {
                Some(row) => row,
                None => self.row(ql)?,
            };
            sums.add(row.from, row.p);
            uniform &= *use_len.get_or_insert(row.use_.len()) == row.use_.len();
            rows.push(row);
            // The generators end a row with `,` and a newline: skip them at once.
            if self.b.get(self.i..self.i + 2) == Some(b",\n") {
                self.i += 2;
                continue;
            }
            self.skip_blank()?;
            if !self.comma_or(b']')? {
                break;
            }
        }
        self.rows_hint = rows.len();
        rows.shrink_to_fit();
        let checked = Rows {
            use_len: use_len.filter(|_| uniform),
            covered: sums.is_valid(),
        };
        Some((rows, checked))
    }

    /// An outcome row spelled exactly as the generators write it,
    /// `{ from = [a, b], q = c, p = x, use = [u, ...] }` (single spaces, decimal
    /// numbers), read without the general key/value machinery: the big files are
    /// almost nothing else (issue 3). `None`, with the position unchanged, for any
    /// other spelling or an invalid row: the caller then runs [`Scanner::row`], which
    /// decides, so this only has to give the same `Outcome` as `row` where it accepts.
    fn generated_row(&mut self, ql: usize) -> Option<Outcome> {
        let b = self.b;
        let mut i = self.i;
        let lit = |i: &mut usize, s: &[u8]| -> Option<()> {
            b.get(*i..*i + s.len()).filter(|t| *t == s)?;
            *i += s.len();
            Some(())
        };
        lit(&mut i, b"{ from = [")?;
        let lo = number::uint(b, &mut i)?;
        lit(&mut i, b", ")?;
        let hi = number::uint(b, &mut i)?;
        lit(&mut i, b"], q = ")?;
        let q = number::uint(b, &mut i)?;
        lit(&mut i, b", p = ")?;
        let p = number::probability(b, &mut i, &mut self.decimals)?;
        lit(&mut i, b", use = [")?;
        let (mut use_, mut n) = ([0u64; MAX_RESOURCES], 0);
        loop {
            *use_.get_mut(n)? = number::uint(b, &mut i)?;
            n += 1;
            if lit(&mut i, b", ").is_none() {
                break;
            }
        }
        lit(&mut i, b"] }")?;
        let ql = ql as u64;
        if !(lo <= hi && hi < ql && q < ql && (0.0..=1.0).contains(&p)) {
            return None;
        }
        self.i = i;
        Some(Outcome {
            from: QualityRange {
                lo: lo as usize,
                hi: hi as usize,
            },
            q: q as usize,
            p,
            use_: Use::from_array(use_, n)?,
        })
    }

    /// One outcome row `{ from = .., q = .., p = .., use = [..] }` on one line, with
    /// its qualities and probability checked (`ql` quality levels).
    fn row(&mut self, ql: usize) -> Fast<Outcome> {
        if self.peek() != Some(b'{') {
            return None;
        }
        self.i += 1;
        let (mut from, mut q, mut p, mut use_) = (None, None, None, None);
        loop {
            self.skip_spaces();
            match self.key()? {
                b"from" => {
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
                b"q" => set(&mut q, uint(self.number()?)?)?,
                b"p" => set(&mut p, float(self.number()?)?)?,
                b"use" => set(&mut use_, self.uints()?)?,
                _ => return None,
            }
            self.skip_spaces();
            if !self.comma_or(b'}')? {
                break;
            }
        }
        let ql64 = ql as u64;
        let (lo, hi) = from.unwrap_or((0, ql64 - 1));
        let (q, p) = (q?, p?);
        let ok = lo <= hi && hi < ql64 && q < ql64 && (0.0..=1.0).contains(&p);
        ok.then_some(Outcome {
            from: QualityRange {
                lo: lo as usize,
                hi: hi as usize,
            },
            q: q as usize,
            p,
            use_: use_?,
        })
    }
}

/// The float written as `text` (already scanned: sign, digits, `.`, exponent), by
/// `str::parse` as `toml_edit` does, on a copy so that the `str` is surely valid.
fn float_text(text: &[u8]) -> Fast<f64> {
    let mut buf = [0u8; 64];
    let copy = buf.get_mut(..text.len())?;
    copy.copy_from_slice(text);
    std::str::from_utf8(copy).ok()?.parse().ok()
}

/// A given name must not be blank.
fn given_name(n: String) -> Fast<String> {
    (!n.trim().is_empty()).then_some(n)
}

fn unique(names: impl Iterator<Item = impl AsRef<str>>) -> Fast<()> {
    let names: Vec<_> = names.collect();
    let refs: Vec<&str> = names.iter().map(AsRef::as_ref).collect();
    validate::duplicates(&refs).is_empty().then_some(())
}

/// The rules of [`super::parse`], on the raw entries; `None` if any is broken.
fn build(raw: RawMission, origin: &str) -> Fast<Mission> {
    let name = match raw.name {
        Some(n) => n,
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
        .into_iter()
        .map(|r| {
            let step = r.step.unwrap_or(1);
            (step >= 1).then_some(())?;
            Some(Resource {
                name: given_name(r.name?)?,
                unit: r.unit.unwrap_or_default(),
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
            let want = p.activity.as_deref()?;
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

fn activity(a: RawActivity, ql: usize, n_resources: usize) -> Fast<ActivityType> {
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
                .map(|(j, md)| module(md, j, n_resources))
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

fn module(md: RawModule, j: usize, n_resources: usize) -> Fast<Module> {
    let mname = match md.name {
        Some(n) => given_name(n)?,
        None => format!("module {}", j + 1),
    };
    let outcomes = md.outcomes?;
    // Every row has one amount per resource, and the rows cover every input quality
    // (`validate::coverage` has no problem): both checked as the rows were read, for
    // the file's `quality_levels` (the `ql` that `build` checks).
    let ok = !outcomes.is_empty() && md.checked.use_len == Some(n_resources);
    (ok && md.checked.covered).then_some(Module {
        name: mname,
        outcomes,
    })
}
