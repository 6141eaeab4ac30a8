//! On-disk packing of a store's decision tables: region `k`'s table for a type is
//! stored as its XOR with region `k-1`'s table for the same type, run-length coded.
//! Neighbouring regions' policies differ in few states, so the XOR is mostly zero runs
//! (a 222 MB N=32 store of sol-default shrinks to a few MB). In memory the tables stay
//! plain, so nothing on the decision path changes.

use serde::de::{DeserializeSeed, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::solve::{PolicyTable, RunPolicy};

#[derive(Serialize, Deserialize)]
struct Packed {
    levels: usize,
    qualities: usize,
    states: usize,
    /// `(run length, byte)` of the XOR with the reference table (or zeros).
    runs: Vec<(u32, u8)>,
}

fn runs(bytes: impl Iterator<Item = u8>) -> Vec<(u32, u8)> {
    let mut out: Vec<(u32, u8)> = Vec::new();
    for b in bytes {
        match out.last_mut() {
            Some((n, v)) if *v == b && *n < u32::MAX => *n += 1,
            _ => out.push((1, b)),
        }
    }
    out
}

pub fn serialize<S: Serializer>(tables: &[Vec<PolicyTable>], s: S) -> Result<S::Ok, S::Error> {
    let packed: Vec<Vec<Packed>> = tables
        .iter()
        .enumerate()
        .map(|(k, region)| {
            region
                .iter()
                .enumerate()
                .map(|(a, t)| {
                    let reference = k
                        .checked_sub(1)
                        .and_then(|p| tables[p].get(a))
                        .filter(|r| r.table.len() == t.table.len());
                    let bytes: Vec<u8> = match reference {
                        Some(r) => t.table.iter().zip(&r.table).map(|(x, y)| x ^ y).collect(),
                        None => t.table.clone(),
                    };
                    Packed {
                        levels: t.levels,
                        qualities: t.qualities,
                        states: t.states,
                        runs: runs(bytes.into_iter()),
                    }
                })
                .collect()
        })
        .collect();
    packed.serialize(s)
}

pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<PolicyTable>>, D::Error> {
    use serde::de::Error;
    let packed: Vec<Vec<Packed>> = Vec::deserialize(d)?;
    let mut out: Vec<Vec<PolicyTable>> = Vec::with_capacity(packed.len());
    for region in packed {
        let mut tables = Vec::with_capacity(region.len());
        for (a, p) in region.into_iter().enumerate() {
            let len = p
                .levels
                .checked_mul(p.qualities)
                .and_then(|x| x.checked_mul(p.states))
                .ok_or_else(|| D::Error::custom("table size overflows"))?;
            let total: u64 = p.runs.iter().map(|r| r.0 as u64).sum();
            if total != len as u64 {
                return Err(D::Error::custom("packed table has the wrong length"));
            }
            let mut table = Vec::with_capacity(len);
            for (n, b) in p.runs {
                table.extend(std::iter::repeat_n(b, n as usize));
            }
            if let Some(r) = out.last().and_then(|prev| prev.get(a)) {
                if r.table.len() == len {
                    for (x, y) in table.iter_mut().zip(&r.table) {
                        *x ^= y;
                    }
                }
            }
            tables.push(PolicyTable {
                levels: p.levels,
                qualities: p.qualities,
                states: p.states,
                table,
            });
        }
        out.push(tables);
    }
    Ok(out)
}

/// [`deserialize`] straight into runs ([`RunPolicy`]), one table at a time: only the
/// previous region's plain tables (the XOR references) are ever resident, never the
/// whole store's. `states` and `qualities` bound every table before it is allocated
/// (the payload is checked against its checksum only after this pass).
pub(super) struct RunsSeed {
    pub states: usize,
    pub qualities: usize,
}

impl<'de> DeserializeSeed<'de> for RunsSeed {
    type Value = Vec<Vec<RunPolicy>>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for RunsSeed {
    type Value = Vec<Vec<RunPolicy>>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("packed region tables")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut out = Vec::new();
        // The previous region's plain tables, by activity type.
        let mut prev: Vec<Vec<u8>> = Vec::new();
        while let Some(region) = seq.next_element_seed(RegionSeed {
            shape: &self,
            prev: &mut prev,
        })? {
            out.push(region);
        }
        Ok(out)
    }
}

struct RegionSeed<'a> {
    shape: &'a RunsSeed,
    prev: &'a mut Vec<Vec<u8>>,
}

impl<'de> DeserializeSeed<'de> for RegionSeed<'_> {
    type Value = Vec<RunPolicy>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for RegionSeed<'_> {
    type Value = Vec<RunPolicy>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("one region's packed tables")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        use serde::de::Error;
        let mut tables = Vec::new();
        let mut a = 0;
        while let Some(p) = seq.next_element::<Packed>()? {
            if p.states != self.shape.states || p.qualities != self.shape.qualities {
                return Err(A::Error::custom("a table has the wrong shape"));
            }
            let len = p
                .levels
                .checked_mul(p.qualities)
                .and_then(|x| x.checked_mul(p.states))
                .filter(|&n| n <= 256 * p.qualities * p.states)
                .ok_or_else(|| A::Error::custom("table size overflows"))?;
            let total: u64 = p.runs.iter().map(|r| r.0 as u64).sum();
            if total != len as u64 {
                return Err(A::Error::custom("packed table has the wrong length"));
            }
            let mut table = Vec::with_capacity(len);
            for (n, b) in p.runs {
                table.extend(std::iter::repeat_n(b, n as usize));
            }
            // The same reference as `deserialize`: the previous region's table of
            // this type, when it has the same length.
            if let Some(r) = self.prev.get(a).filter(|r| r.len() == len) {
                for (x, y) in table.iter_mut().zip(r) {
                    *x ^= y;
                }
            }
            let t = PolicyTable {
                levels: p.levels,
                qualities: p.qualities,
                states: p.states,
                table,
            };
            let runs = RunPolicy::from_table(&t)
                .ok_or_else(|| A::Error::custom("a table's runs overflow u32 indices"))?;
            tables.push(runs);
            match self.prev.get_mut(a) {
                Some(slot) => *slot = t.table,
                None => self.prev.push(t.table),
            }
            a += 1;
        }
        self.prev.truncate(a);
        Ok(tables)
    }
}

/// Reads the prototypes without keeping them (serving needs none of their values):
/// the length of each.
pub(super) struct SkipCurves;

impl<'de> DeserializeSeed<'de> for SkipCurves {
    type Value = Vec<usize>;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for SkipCurves {
    type Value = Vec<usize>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("prototype curves")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut lens = Vec::new();
        while let Some(n) = seq.next_element_seed(SkipCurve)? {
            lens.push(n);
        }
        Ok(lens)
    }
}

struct SkipCurve;

impl<'de> DeserializeSeed<'de> for SkipCurve {
    type Value = usize;

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<usize, D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for SkipCurve {
    type Value = usize;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("one prototype curve")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<usize, A::Error> {
        let mut n = 0;
        while seq.next_element::<f64>()?.is_some() {
            n += 1;
        }
        Ok(n)
    }
}
