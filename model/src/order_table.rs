//! The on-board **order table** of a partially ordered plan: which ready plan
//! entry runs next, as a function of the set of done entries and the resources left,
//! and where the policy of each (done set, entry) pair sits in the library.
//!
//! The process set runs a partially ordered plan as a *pair plan*: one ordinary plan
//! position per (reachable done set, ready entry) pair, in the order of
//! [`OrderTable::pairs`], so the library is an ordinary exact-mode library (one table
//! per position, keyed by the position) and every message keeps its meaning. After
//! each activity the executive looks up the next entry here with the done set and the
//! flat grid point of its conservative budget (the state the policies were compiled
//! for) and jumps to that pair's position.
//!
//! The choice per set is stored run-length along the flat resource index (like the
//! policy tables), so a lookup is a hash of the set and a binary search over its runs:
//! microseconds. The file is written once by the compiler process (`ORDER_TABLE` in the
//! run directory, atomically) and read by the executive; it carries the hash of the
//! pair mission and an xxh3 checksum, and a table of another mission or a damaged file
//! is refused.

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use xxhash_rust::xxh3::xxh3_64;

/// File name of the order table in the run directory.
pub const ORDER_TABLE: &str = "order-table";

const MAGIC: &[u8; 8] = b"ROVORD01";

/// Why an order table cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum OrderTableError {
    #[error("order table {0}: {1}")]
    Io(String, std::io::Error),
    #[error("order table: {0}")]
    Format(String),
    #[error("order table belongs to another mission (hash {found:#x}, expected {expected:#x})")]
    Mission { found: u64, expected: u64 },
}

/// The next entry for one done set: runs `(end, entry)` over the flat resource index,
/// `end` exclusive, ascending; `entry` is a plan entry of the partial order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SetChoice {
    /// Done entries (bitmask over the partial order's entries).
    pub done: u64,
    pub runs: Vec<(u32, u8)>,
    /// Pair-plan position of each ready entry `(entry, position)`, ascending by entry.
    pub positions: Vec<(u8, u32)>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderTable {
    /// Hash of the pair mission the roles run (its model hash).
    pub mission_hash: u64,
    /// Entries of the partial order.
    pub entries: u32,
    /// Flat resource states the runs cover.
    pub states: u32,
    /// How the table was compiled (`exact`, or the banded approximation).
    pub method: String,
    /// Every reachable set that is not the full set.
    pub sets: Vec<SetChoice>,
    /// Pair-plan position -> (done set, entry).
    pub pairs: Vec<(u64, u8)>,
    /// The pair plan itself, `(activity, weight bits)` per position: the model hash
    /// does not cover the plan, so the executive checks its plan against this.
    pub plan: Vec<(u32, u64)>,
    #[serde(skip)]
    index: HashMap<u64, usize>,
}

impl OrderTable {
    pub fn new(
        mission_hash: u64,
        entries: u32,
        states: u32,
        method: String,
        sets: Vec<SetChoice>,
        pairs: Vec<(u64, u8)>,
        plan: Vec<(u32, u64)>,
    ) -> OrderTable {
        let mut t = OrderTable {
            mission_hash,
            entries,
            states,
            method,
            sets,
            pairs,
            plan,
            index: HashMap::new(),
        };
        t.reindex();
        t
    }

    fn reindex(&mut self) {
        self.index = self
            .sets
            .iter()
            .enumerate()
            .map(|(k, s)| (s.done, k))
            .collect();
    }

    /// Mask of every entry.
    pub fn full(&self) -> u64 {
        if self.entries >= 64 {
            u64::MAX
        } else {
            (1u64 << self.entries) - 1
        }
    }

    /// The entry to run next when `done` are done at flat resource index `r`, and its
    /// pair-plan position; `None` when `done` is the full set or not in the table, or
    /// `r` is out of range.
    pub fn next(&self, done: u64, r: usize) -> Option<(usize, usize)> {
        let s = &self.sets[*self.index.get(&done)?];
        let k = s.runs.partition_point(|&(end, _)| (end as usize) <= r);
        let &(_, entry) = s.runs.get(k)?;
        let pos = s
            .positions
            .iter()
            .find(|&&(e, _)| e == entry)
            .map(|&(_, p)| p as usize)?;
        Some((usize::from(entry), pos))
    }

    /// The (done set, entry) of pair-plan position `p`.
    pub fn pair(&self, p: usize) -> Option<(u64, usize)> {
        self.pairs.get(p).map(|&(s, e)| (s, usize::from(e)))
    }

    /// Runs stored over every set (the table's size, with the positions).
    pub fn runs(&self) -> usize {
        self.sets.iter().map(|s| s.runs.len()).sum()
    }

    /// Structural checks a decoded table must pass before the executive trusts it.
    fn check(&self) -> Result<(), OrderTableError> {
        let bad = |m: String| Err(OrderTableError::Format(m));
        if self.entries == 0 || self.entries > 64 {
            return bad(format!("{} entries", self.entries));
        }
        if self.plan.len() != self.pairs.len() {
            return bad(format!(
                "{} plan positions for {} pairs",
                self.plan.len(),
                self.pairs.len()
            ));
        }
        for s in &self.sets {
            let mut prev = 0u32;
            for &(end, e) in &s.runs {
                if end <= prev || u32::from(e) >= self.entries {
                    return bad(format!("set {:#x}: bad run ({end}, {e})", s.done));
                }
                if !s.positions.iter().any(|&(x, _)| x == e) {
                    return bad(format!("set {:#x}: entry {e} has no position", s.done));
                }
                prev = end;
            }
            if prev != self.states {
                return bad(format!(
                    "set {:#x}: runs cover {prev} of {} states",
                    s.done, self.states
                ));
            }
            for &(e, p) in &s.positions {
                if self.pairs.get(p as usize) != Some(&(s.done, e)) {
                    return bad(format!("set {:#x}: position {p} is not its pair", s.done));
                }
            }
        }
        Ok(())
    }

    /// The file bytes: magic, xxh3 of the body, postcard body.
    pub fn encode(&self) -> Result<Vec<u8>, OrderTableError> {
        let body =
            postcard::to_allocvec(self).map_err(|e| OrderTableError::Format(e.to_string()))?;
        let mut out = Vec::with_capacity(body.len() + 16);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&xxh3_64(&body).to_le_bytes());
        out.extend_from_slice(&body);
        Ok(out)
    }

    /// Decode and check a table, refusing one of another mission.
    pub fn decode(bytes: &[u8], mission_hash: u64) -> Result<OrderTable, OrderTableError> {
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(OrderTableError::Format("not an order table".into()));
        }
        let sum = u64::from_le_bytes(bytes[8..16].try_into().unwrap_or_default());
        if xxh3_64(&bytes[16..]) != sum {
            return Err(OrderTableError::Format("checksum mismatch".into()));
        }
        let mut t: OrderTable = postcard::from_bytes(&bytes[16..])
            .map_err(|e| OrderTableError::Format(e.to_string()))?;
        if t.mission_hash != mission_hash {
            return Err(OrderTableError::Mission {
                found: t.mission_hash,
                expected: mission_hash,
            });
        }
        t.check()?;
        t.reindex();
        Ok(t)
    }

    /// Write atomically (temporary file, fsync, rename).
    pub fn write(&self, path: &Path) -> Result<(), OrderTableError> {
        let io = |e| OrderTableError::Io(path.display().to_string(), e);
        let bytes = self.encode()?;
        let tmp = path.with_extension("tmp");
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        std::io::Write::write_all(&mut f, &bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    pub fn read(path: &Path, mission_hash: u64) -> Result<OrderTable, OrderTableError> {
        let bytes =
            std::fs::read(path).map_err(|e| OrderTableError::Io(path.display().to_string(), e))?;
        OrderTable::decode(&bytes, mission_hash)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> OrderTable {
        // Two entries, no order: {} chooses 1 below r = 3, else 0.
        OrderTable::new(
            7,
            2,
            5,
            "exact".into(),
            vec![
                SetChoice {
                    done: 0,
                    runs: vec![(3, 1), (5, 0)],
                    positions: vec![(0, 0), (1, 1)],
                },
                SetChoice {
                    done: 1,
                    runs: vec![(5, 1)],
                    positions: vec![(1, 2)],
                },
                SetChoice {
                    done: 2,
                    runs: vec![(5, 0)],
                    positions: vec![(0, 3)],
                },
            ],
            vec![(0, 0), (0, 1), (1, 1), (2, 0)],
            vec![(0, 0), (1, 0), (1, 0), (0, 0)],
        )
    }

    #[test]
    fn lookup_round_trip_and_refusals() {
        let t = table();
        assert_eq!(t.next(0, 0), Some((1, 1)));
        assert_eq!(t.next(0, 2), Some((1, 1)));
        assert_eq!(t.next(0, 3), Some((0, 0)));
        assert_eq!(t.next(1, 4), Some((1, 2)));
        assert_eq!(t.next(3, 0), None);
        assert_eq!(t.next(0, 5), None);
        let bytes = t.encode().unwrap();
        let back = OrderTable::decode(&bytes, 7).unwrap();
        assert_eq!(back.next(2, 1), Some((0, 3)));
        assert_eq!(back, t);
        assert!(matches!(
            OrderTable::decode(&bytes, 8),
            Err(OrderTableError::Mission { .. })
        ));
        let mut bad = bytes.clone();
        let last = bad.len() - 1;
        bad[last] ^= 1;
        assert!(OrderTable::decode(&bad, 7).is_err());
        let mut short = t.clone();
        short.sets[0].runs = vec![(3, 1)];
        assert!(OrderTable::decode(&short.encode().unwrap(), 7).is_err());
    }
}
