//! Policy tables with runs of equal decisions along `r` stored once ("or
//! less, if you compress runs of equal entries along r").
//!
//! An optimal policy is piecewise constant in the resources: along one row `(l, q)`
//! the best module changes only where another one becomes admissible or better, so a
//! row of thousands of states holds a handful of runs. Each run costs 5 bytes (its
//! exclusive end as u32 and its module as u8) plus 4 bytes per row for the row index;
//! a lookup is a binary search over the row's runs instead of one load. Runs follow
//! the flat `r` order, so with several resources they also continue across lines of the
//! innermost resource when the decision does.

use serde::{Deserialize, Serialize};

use super::PolicyTable;

/// A [`PolicyTable`] as runs of equal decisions along flat `r`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunPolicy {
    pub levels: usize,
    pub qualities: usize,
    pub states: usize,
    /// Runs of row `k = l * qualities + q` are `row_start[k] .. row_start[k + 1]`.
    row_start: Vec<u32>,
    /// Exclusive end `r` of each run.
    ends: Vec<u32>,
    /// Decision of each run.
    values: Vec<u8>,
}

impl RunPolicy {
    /// Compress a table (`None` if a count does not fit the u32 indices).
    pub fn from_table(t: &PolicyTable) -> Option<RunPolicy> {
        let rows = t.levels * t.qualities;
        u32::try_from(t.states).ok()?;
        let mut p = RunPolicy {
            levels: t.levels,
            qualities: t.qualities,
            states: t.states,
            row_start: Vec::with_capacity(rows + 1),
            ends: Vec::new(),
            values: Vec::new(),
        };
        p.row_start.push(0);
        for row in t.table.chunks_exact(t.states.max(1)).take(rows) {
            push_runs(row, &mut p.ends, &mut p.values);
            p.row_start.push(u32::try_from(p.ends.len()).ok()?);
        }
        Some(p)
    }

    /// The policy whose rows `(l, q)`, in that order, are `rows`: `None` for an
    /// all-skip row (unreachable). `None` if a count does not fit the u32 indices.
    pub(super) fn from_rows<'a>(
        levels: usize,
        qualities: usize,
        states: usize,
        rows: impl IntoIterator<Item = Option<&'a RowRuns>>,
    ) -> Option<RunPolicy> {
        let all_skip = u32::try_from(states).ok()?;
        let mut p = RunPolicy {
            levels,
            qualities,
            states,
            row_start: Vec::with_capacity(levels * qualities + 1),
            ends: Vec::new(),
            values: Vec::new(),
        };
        p.row_start.push(0);
        for row in rows.into_iter().take(levels * qualities) {
            match row {
                Some(r) => {
                    p.ends.extend_from_slice(&r.ends);
                    p.values.extend_from_slice(&r.values);
                }
                None => {
                    p.ends.push(all_skip);
                    p.values.push(0);
                }
            }
            p.row_start.push(u32::try_from(p.ends.len()).ok()?);
        }
        debug_assert_eq!(p.row_start.len(), levels * qualities + 1);
        Some(p)
    }

    /// The decision at `(l, q, r)`, as [`PolicyTable::decide`].
    pub fn decide(&self, l: usize, q: usize, r: usize) -> u8 {
        let k = l * self.qualities + q;
        let (lo, hi) = (self.row_start[k] as usize, self.row_start[k + 1] as usize);
        let ends = &self.ends[lo..hi];
        let i = ends.partition_point(|&e| e as usize <= r);
        self.values[lo + i]
    }

    pub fn runs(&self) -> usize {
        self.ends.len()
    }

    /// Bytes of the compressed form: 4 per row index, 5 per run.
    pub fn bytes(&self) -> usize {
        self.row_start.len() * 4 + self.ends.len() * 4 + self.values.len()
    }

    /// Back to one byte per state.
    pub fn to_table(&self) -> PolicyTable {
        let mut t = PolicyTable::new(self.levels, self.qualities, self.states);
        self.write_table(&mut t.table);
        t
    }

    /// The plain table's bytes written into `out` (`levels * qualities * states`
    /// bytes, for example its place in a library blob).
    pub fn write_table(&self, out: &mut [u8]) {
        for (k, row) in out
            .chunks_exact_mut(self.states.max(1))
            .enumerate()
            .take(self.levels * self.qualities)
        {
            let mut r = 0;
            let (lo, hi) = (self.row_start[k] as usize, self.row_start[k + 1] as usize);
            for (&e, &v) in self.ends[lo..hi].iter().zip(&self.values[lo..hi]) {
                row[r..e as usize].fill(v);
                r = e as usize;
            }
        }
    }
}

/// The runs of one row, made as soon as the row is solved (so that no one-byte-per-
/// state table is ever built: `solve::single`).
#[derive(Debug, Clone, Default)]
pub(super) struct RowRuns {
    ends: Vec<u32>,
    values: Vec<u8>,
}

impl RowRuns {
    /// The runs of `row` (at most `u32::MAX` states: the caller checks the grid).
    pub(super) fn of(row: &[u8]) -> RowRuns {
        let mut r = RowRuns::default();
        push_runs(row, &mut r.ends, &mut r.values);
        r
    }

    /// Append the decision `v` up to `end`, extending the last run if it has `v`.
    pub(super) fn push(&mut self, end: u32, v: u8) {
        match (self.ends.last_mut(), self.values.last()) {
            (Some(e), Some(&x)) if x == v => *e = end,
            _ => {
                self.ends.push(end);
                self.values.push(v);
            }
        }
    }

    /// Write the decisions densely into `pol`.
    pub(super) fn write(&self, pol: &mut [u8]) {
        let mut r = 0;
        for (&e, &v) in self.ends.iter().zip(&self.values) {
            pol[r..e as usize].fill(v);
            r = e as usize;
        }
    }
}

/// Append the runs of `row` (exclusive ends, decisions).
fn push_runs(row: &[u8], ends: &mut Vec<u32>, values: &mut Vec<u8>) {
    let mut r = 0;
    while r < row.len() {
        let v = row[r];
        r += run_length(&row[r..], v);
        ends.push(r as u32);
        values.push(v);
    }
}

/// Length of the run of `v` at the start of `s` (`s[0] == v`), eight bytes at a time.
fn run_length(s: &[u8], v: u8) -> usize {
    let pattern = u64::from_ne_bytes([v; 8]);
    let mut n = 0;
    let mut chunks = s.chunks_exact(8);
    for c in &mut chunks {
        let x = u64::from_le_bytes(c.try_into().expect("8 bytes")) ^ pattern;
        if x != 0 {
            return n + (x.trailing_zeros() / 8) as usize;
        }
        n += 8;
    }
    n + chunks
        .remainder()
        .iter()
        .position(|&x| x != v)
        .unwrap_or(chunks.remainder().len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_lookups() {
        let mut t = PolicyTable::new(2, 3, 7);
        for (i, d) in t.table.iter_mut().enumerate() {
            *d = [0u8, 0, 1, 1, 1, 2, 0][i % 7] + (i / 21) as u8;
        }
        t.row_mut(1, 2).fill(4);
        let p = RunPolicy::from_table(&t).expect("fits");
        assert_eq!(p.to_table(), t);
        for l in 0..2 {
            for q in 0..3 {
                for r in 0..7 {
                    assert_eq!(p.decide(l, q, r), t.decide(l, q, r), "({l},{q},{r})");
                }
            }
        }
        let long: Vec<u8> = (0..300).map(|i| (i / 37 % 3) as u8).collect();
        let mut t2 = PolicyTable::new(1, 1, long.len());
        t2.table.copy_from_slice(&long);
        assert_eq!(RunPolicy::from_table(&t2).expect("fits").to_table(), t2);
        // 5 rows of 4 runs, one row of 1 run
        assert_eq!(p.runs(), 21);
        assert_eq!(p.bytes(), 7 * 4 + 21 * 5);
    }
}
