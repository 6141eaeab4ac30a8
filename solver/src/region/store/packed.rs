//! On-disk packing of a store's decision tables: region `k`'s table for a type is
//! stored as its XOR with region `k-1`'s table for the same type, run-length coded.
//! Neighbouring regions' policies differ in few states, so the XOR is mostly zero runs
//! (a 222 MB N=32 store of sol-default shrinks to a few MB). In memory the tables stay
//! plain, so nothing on the decision path changes.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::solve::PolicyTable;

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
