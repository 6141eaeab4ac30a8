//! The fast path's statements read on every core for big files (issue 3: the
//! Figure-2 files are megabytes of outcome rows, read before the solver can start).
//!
//! The text after the root keys is cut into chunks at lines that begin with
//! `[[activity.level.module]]`, one chunk per rayon thread, and each chunk is read
//! by its own [`Scanner`]; the pieces are then joined in file order. This gives
//! exactly what one scanner over the whole text gives, or gives up:
//! - a chunk boundary is right after a newline, where the sequential scanner is
//!   between statements (it never looks past the newline that ends a statement), and
//!   a chunk is accepted only if its scanner also ends between statements at its end;
//!   so the chunks' statements are the whole text's statements, in order;
//! - each chunk after the first starts with a module header, read into a placeholder
//!   activity and level standing for the previous chunk's last level: the
//!   sequential scanner would put those modules, and any levels that follow before
//!   the next `[[activity]]`, into the last activity and level seen, which is what
//!   [`append`] does. A header line inside an array or a string cannot be accepted
//!   by the sequential scanner either (an array element never starts with `[[` and
//!   strings are one-line), so cutting there only makes both give up.
//! - the root keys (only `name` and `quality_levels`) come before every header, so
//!   they are read first and every chunk knows `quality_levels`.

use memchr::memmem;
use rayon::prelude::*;

use super::{Fast, RawActivity, RawLevel, RawMission, Scanner, Table};

/// Smaller texts are read by one scanner: the cut and the join cost more.
pub const PARALLEL_BYTES: usize = 512 * 1024;

/// A module header at the start of a line (the cut is after the newline).
const MODULE_LINE: &[u8] = b"\n[[activity.level.module]]";

/// The raw mission of the whole text `b`.
pub(super) fn document(b: &[u8]) -> Fast<RawMission> {
    let chunks = if b.len() < PARALLEL_BYTES {
        1
    } else {
        rayon::current_num_threads()
    };
    document_in(b, chunks)
}

/// [`document`] cut into at most `chunks` chunks (1: one scanner, no threads).
pub(super) fn document_in(b: &[u8], chunks: usize) -> Fast<RawMission> {
    let mut root = RawMission::default();
    let mut s = Scanner::new(b);
    if chunks <= 1 {
        s.statements(&mut root, Table::Root, false)?;
        return Some(root);
    }
    s.statements(&mut root, Table::Root, true)?;
    let from = s.i;
    let starts = chunk_starts(b, from, chunks);
    let ends = starts.iter().copied().chain([b.len()]);
    let chunks: Vec<(usize, usize)> = [from]
        .into_iter()
        .chain(starts.iter().copied())
        .zip(ends)
        .collect();
    let quality_levels = root.quality_levels;
    let parts: Vec<Fast<RawMission>> = chunks
        .par_iter()
        .enumerate()
        .map(|(j, &(lo, hi))| {
            let mut part = RawMission {
                quality_levels,
                ..RawMission::default()
            };
            if j > 0 {
                part.activities.push(RawActivity {
                    levels: vec![RawLevel::default()],
                    ..RawActivity::default()
                });
            }
            let mut s = Scanner::new(&b[..hi]);
            s.i = lo;
            s.statements(&mut part, Table::Root, false)?;
            Some(part)
        })
        .collect();
    let mut parts = parts.into_iter();
    let first = parts.next()??;
    root.resources = first.resources;
    root.activities = first.activities;
    root.plan = first.plan;
    for part in parts {
        append(&mut root, part?)?;
    }
    Some(root)
}

/// Where the chunks after the first begin: for each of `n - 1` evenly spaced points
/// after `from`, the line nearest to it that starts with a module header; increasing.
/// The nearest, not the next: a module is ~100 KB of a Figure-2 file, and always
/// cutting after the point made the first chunk the longer one.
fn chunk_starts(b: &[u8], from: usize, n: usize) -> Vec<usize> {
    let next = memmem::Finder::new(MODULE_LINE);
    let before = memmem::FinderRev::new(MODULE_LINE);
    let mut starts: Vec<usize> = Vec::new();
    for j in 1..n {
        // Past the previous start, so a cut before the point still leaves that chunk
        // non-empty.
        let low = starts.last().copied().unwrap_or(from);
        let at = (from + (b.len() - from) * j / n).max(low);
        let after = next.find(&b[at..]).map(|k| at + k + 1);
        // A header line that starts after `low`: its newline is at or after `low`.
        let earlier = before.rfind(&b[low..at]).map(|k| low + k + 1);
        let cut = match (earlier, after) {
            (Some(e), Some(a)) => Some(if at - e <= a - at { e } else { a }),
            (e, a) => a.or(e),
        };
        match cut {
            Some(c) => starts.push(c),
            None => break,
        }
    }
    starts
}

/// Join a later chunk's entries to `m`'s: the placeholder activity and level stand for
/// `m`'s last ones (see the module comment).
fn append(m: &mut RawMission, part: RawMission) -> Fast<()> {
    let mut activities = part.activities.into_iter();
    let placeholder = activities.next()?;
    // Only a header opens a table, and the placeholders were never opened by one.
    if placeholder.name.is_some() || placeholder.reward.is_some() {
        return None;
    }
    let mut levels = placeholder.levels.into_iter();
    let head = levels.next()?;
    if head.name.is_some() {
        return None;
    }
    let last = m.activities.last_mut()?;
    last.levels.last_mut()?.modules.extend(head.modules);
    last.levels.extend(levels);
    m.activities.extend(activities);
    m.resources.extend(part.resources);
    m.plan.extend(part.plan);
    Some(())
}
