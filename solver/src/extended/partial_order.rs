//! The **on-board order choice** of a partially ordered plan: the subset DP's
//! argmax compiled into an order table (`rover_model::order_table`) the executive reads
//! after every activity, with the policy of every (done set, entry) pair.
//!
//! - **Exact**: the DP of [`super::structured::solve_partial`] over every reachable set
//!   of done entries (`V(S, r) = max over ready i of V_i^S(r)`), when it takes at most
//!   [`MAX_EXACT_SOLVES`] activity solves and [`rover_transport::msg::MAX_PLAN`] pairs.
//! - **Banded approximation** (beyond that): the same DP restricted to the sets that
//!   stay within `d` places of one fixed order `O` (the approximate order of
//!   [`super::structured::approximate_order`]): a set `S` of `k` done entries is kept
//!   when it holds every entry of `O`'s first `k - d` and none past its first `k + d`.
//!   `O` itself stays in the band, so the value is never below `O`'s; the policy still
//!   chooses by the resources left among the ready entries that keep it in the band.
//!   The band is the widest `d` ≤ [`MAX_BAND`] whose pairs fit the limits; its loss
//!   against the exact DP is measured on plans small enough for both
//!   (`solver/tests/ext_order.rs`).
//!
//! The pairs are numbered in the order the sets are discovered (breadth first from the
//! empty set, so by size) and by entry within a set: pair `p` is position `p` of the
//! *pair plan* the process set runs (one ordinary plan position per pair).

use std::collections::HashMap;
use std::time::Instant;

use rover_model::library::{LibraryBuilder, LibraryError, LibraryMeta, LibraryMode, TableSpec};
use rover_model::mission::{Extensions, PlanOrder};
use rover_model::order_table::{OrderTable, SetChoice};
use rover_model::{Mission, PlanEntry};

use super::solve::terminal;
use super::structured::{approximate_order, ready, ActPolicy, Activities, MAX_EXACT_SOLVES};
use super::ExtError;

/// Widest band tried by the approximation.
pub const MAX_BAND: usize = 3;

/// How an [`OrderPolicy`] was compiled.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OrderMethod {
    Exact,
    /// Band `band` around the fixed order `base` (entry indices).
    Banded {
        band: usize,
        base: Vec<usize>,
    },
}

impl OrderMethod {
    pub fn name(&self) -> String {
        match self {
            OrderMethod::Exact => "exact subset DP".into(),
            OrderMethod::Banded { band, .. } => {
                format!("banded subset DP (band {band}) around the approximate order")
            }
        }
    }
}

/// The compiled order choice: sets, argmax per set and `r`, pairs and their policies.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderPolicy {
    pub method: OrderMethod,
    pub entries: usize,
    /// Reachable sets that are not the full set, in discovery order.
    pub sets: Vec<u64>,
    /// Per set, per flat `r`: the entry to run next.
    pub next: Vec<Vec<u8>>,
    /// Pair `p` = (index into `sets`, entry).
    pub pairs: Vec<(usize, usize)>,
    /// Policy of each pair.
    pub policies: Vec<ActPolicy>,
    /// The DP's value from the mission's start.
    pub value: f64,
    /// Decision states solved (summed over the activity solves).
    pub states: usize,
    pub seconds: f64,
}

/// The sets kept with band `d` around `base` (see the module doc).
fn in_band(base: &[usize], d: usize) -> impl Fn(u64) -> bool + '_ {
    move |s: u64| {
        let k = s.count_ones() as usize;
        base.iter().enumerate().all(|(p, &i)| {
            let done = s & (1 << i) != 0;
            !(done && p >= k + d || !done && p + d < k)
        })
    }
}

/// Kept sets in discovery order and their pairs (index into the sets, entry).
type Kept = (Vec<u64>, Vec<(usize, usize)>);

/// The kept sets (breadth first from the empty set) and their pairs, or `None` past
/// `limit` pairs.
fn enumerate(
    order: &PlanOrder,
    n: usize,
    keep: &dyn Fn(u64) -> bool,
    limit: usize,
) -> Option<Kept> {
    let full = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
    let mut sets = vec![0u64];
    let mut seen: HashMap<u64, ()> = HashMap::from([(0, ())]);
    let mut pairs = Vec::new();
    let mut k = 0;
    while k < sets.len() {
        let s = sets[k];
        for i in ready(order, n, s) {
            let t = s | (1 << i);
            if !keep(t) {
                continue;
            }
            pairs.push((k, i));
            if pairs.len() > limit {
                return None;
            }
            if t != full && seen.insert(t, ()).is_none() {
                sets.push(t);
            }
        }
        k += 1;
    }
    Some((sets, pairs))
}

/// The DP over the kept sets: argmax per set and `r`, the policy of every pair.
fn solve_kept(
    mission: &Mission,
    acts: &Activities,
    n: usize,
    sets: Vec<u64>,
    pairs: Vec<(usize, usize)>,
    method: OrderMethod,
) -> Result<OrderPolicy, ExtError> {
    let t0 = Instant::now();
    let states = acts.grid.len();
    let index: HashMap<u64, usize> = sets.iter().enumerate().map(|(k, &s)| (s, k)).collect();
    let zero = vec![0.0; states];
    let mut value: Vec<Vec<f64>> = vec![Vec::new(); sets.len()];
    let mut next = vec![Vec::new(); sets.len()];
    let mut policies: Vec<Option<ActPolicy>> = vec![None; pairs.len()];
    let mut by_set: Vec<Vec<usize>> = vec![Vec::new(); sets.len()];
    for (p, &(k, _)) in pairs.iter().enumerate() {
        by_set[k].push(p);
    }
    let mut order: Vec<usize> = (0..sets.len()).collect();
    order.sort_by_key(|&k| std::cmp::Reverse(sets[k].count_ones()));
    let mut solved = 0usize;
    for k in order {
        let s = sets[k];
        let mut best = vec![f64::NEG_INFINITY; states];
        let mut arg = vec![0u8; states];
        for &p in &by_set[k] {
            let i = pairs[p].1;
            let t = s | (1 << i);
            let after = match index.get(&t) {
                Some(&u) => &value[u],
                None => &zero, // the full set
            };
            let e = mission.plan.get(i).ok_or(ExtError::Mismatch)?;
            let (v, pol, c) = acts.solve_entry(e.activity, e.weight, after)?;
            solved = solved.saturating_add(c);
            // Ties go to the lowest entry (pairs are by entry), as in `solve_partial`.
            for r in 0..states {
                if v[r] > best[r] {
                    best[r] = v[r];
                    arg[r] = u8::try_from(i).map_err(|_| ExtError::Mismatch)?;
                }
            }
            policies[p] = Some(pol);
        }
        if by_set[k].is_empty() {
            return Err(ExtError::Mismatch); // a kept set with no way on
        }
        value[k] = best;
        next[k] = arg;
    }
    Ok(OrderPolicy {
        method,
        entries: n,
        value: value[0][acts.start],
        sets,
        next,
        pairs,
        policies: policies
            .into_iter()
            .map(|p| p.ok_or(ExtError::Mismatch))
            .collect::<Result<_, _>>()?,
        states: solved,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The exact order choice, or `None` past `max_pairs` pairs or [`MAX_EXACT_SOLVES`].
pub fn solve_exact(
    mission: &Mission,
    acts: &Activities,
    order: &PlanOrder,
    max_pairs: usize,
) -> Result<Option<OrderPolicy>, ExtError> {
    let n = mission.plan.len();
    let Some((sets, pairs)) = enumerate(order, n, &|_| true, max_pairs.min(MAX_EXACT_SOLVES))
    else {
        return Ok(None);
    };
    solve_kept(mission, acts, n, sets, pairs, OrderMethod::Exact).map(Some)
}

/// The banded order choice around `base` with band `d`, or `None` past `max_pairs`.
pub fn solve_banded(
    mission: &Mission,
    acts: &Activities,
    order: &PlanOrder,
    base: &[usize],
    d: usize,
    max_pairs: usize,
) -> Result<Option<OrderPolicy>, ExtError> {
    let n = mission.plan.len();
    let keep = in_band(base, d);
    let Some((sets, pairs)) = enumerate(order, n, &keep, max_pairs) else {
        return Ok(None);
    };
    let method = OrderMethod::Banded {
        band: d,
        base: base.to_vec(),
    };
    solve_kept(mission, acts, n, sets, pairs, method).map(Some)
}

/// The order choice of a partially ordered mission: exact when it fits, else the
/// widest band around the approximate order that fits (see the module doc).
pub fn compile(
    mission: &Mission,
    ext: &Extensions,
    max_pairs: usize,
) -> Result<OrderPolicy, ExtError> {
    let t0 = Instant::now();
    let order = ext.order.as_ref().ok_or(ExtError::Mismatch)?;
    let acts = Activities::new(mission, ext)?;
    if let Some(p) = solve_exact(mission, &acts, order, max_pairs)? {
        return Ok(p);
    }
    let base = approximate_order(mission, &acts, order)?;
    let limit = max_pairs.min(MAX_EXACT_SOLVES);
    for d in (0..=MAX_BAND).rev() {
        if let Some(mut p) = solve_banded(mission, &acts, order, &base, d, limit)? {
            p.seconds = t0.elapsed().as_secs_f64();
            return Ok(p);
        }
    }
    Err(ExtError::TooManyStates(format!(
        "a plan of {} entries does not fit {limit} plan positions even in one fixed order",
        mission.plan.len()
    )))
}

impl OrderPolicy {
    /// The pair plan the process set runs: entry `i` of pair `p` at position `p`.
    pub fn pair_plan(&self, mission: &Mission) -> Vec<PlanEntry> {
        self.pairs
            .iter()
            .map(|&(_, i)| mission.plan[i].clone())
            .collect()
    }

    /// The on-board order table, for the pair mission of hash `hash`.
    pub fn table(&self, mission: &Mission, hash: u64) -> OrderTable {
        let mut positions: Vec<Vec<(u8, u32)>> = vec![Vec::new(); self.sets.len()];
        for (p, &(k, i)) in self.pairs.iter().enumerate() {
            positions[k].push((i as u8, p as u32));
        }
        let sets = self
            .sets
            .iter()
            .zip(&self.next)
            .zip(positions)
            .map(|((&done, next), positions)| {
                let mut runs: Vec<(u32, u8)> = Vec::new();
                for (r, &e) in next.iter().enumerate() {
                    match runs.last_mut() {
                        Some(last) if last.1 == e => last.0 = r as u32 + 1,
                        _ => runs.push((r as u32 + 1, e)),
                    }
                }
                SetChoice {
                    done,
                    runs,
                    positions,
                }
            })
            .collect();
        let pairs = self
            .pairs
            .iter()
            .map(|&(k, i)| (self.sets[k], i as u8))
            .collect();
        let plan = self
            .pair_plan(mission)
            .iter()
            .map(|e| (e.activity as u32, e.weight.to_bits()))
            .collect();
        OrderTable::new(
            hash,
            self.entries as u32,
            self.next.first().map_or(0, Vec::len) as u32,
            self.method.name(),
            sets,
            pairs,
            plan,
        )
    }

    /// The exact-mode library of the pair plan: the policy of pair `p` keyed `p`.
    /// `wire` is the pair mission; task-graph policies have no library form.
    pub fn library(&self, wire: &Mission, hash: u64, epoch: u64) -> Result<Vec<u8>, LibraryError> {
        let dims = rover_model::Grid::new(wire).dims;
        let mut b = LibraryBuilder::new(LibraryMeta {
            mission_hash: hash,
            region: 0,
            epoch,
            mode: LibraryMode::ExactPerPosition,
            qualities: wire.quality_levels,
            dims,
        })?;
        let counts: Vec<Vec<usize>> = wire
            .activities
            .iter()
            .map(|a| a.levels.iter().map(|l| l.module_count()).collect())
            .collect();
        for (p, pol) in self.policies.iter().enumerate() {
            let e = wire.plan.get(p).ok_or_else(|| {
                LibraryError::Build(format!("pair {p} has no position in the pair plan"))
            })?;
            let ActPolicy::Linear(pol) = pol else {
                return Err(LibraryError::Build(format!(
                    "pair {p}: a task-graph policy has no library form"
                )));
            };
            let module_counts = counts.get(e.activity).ok_or_else(|| {
                LibraryError::Build(format!("pair {p}: unknown activity {}", e.activity))
            })?;
            b.add_table(TableSpec {
                key: p as u32,
                activity: e.activity as u32,
                levels: pol.table.levels,
                table: &pol.table.table,
                module_counts,
            })?;
        }
        Ok(b.finish())
    }
}

/// The exact value, from the mission's start, of running `table` with the pair
/// policies `policies` (indexed by pair position): the order chosen by the table at
/// every (done set, `r`), each activity by its pair's policy. This evaluates the
/// on-board artefact itself (run-length runs included), not the DP's own numbers.
pub fn evaluate_table(
    mission: &Mission,
    acts: &Activities,
    table: &OrderTable,
    policies: &[ActPolicy],
) -> Result<f64, ExtError> {
    let states = acts.grid.len();
    let full = table.full();
    let mut sets: Vec<u64> = table.sets.iter().map(|s| s.done).collect();
    sets.sort_by_key(|&s| std::cmp::Reverse(s.count_ones()));
    let mut value: HashMap<u64, Vec<f64>> = HashMap::from([(full, vec![0.0; states])]);
    for s in sets {
        let choice = table
            .sets
            .iter()
            .find(|c| c.done == s)
            .ok_or(ExtError::Mismatch)?;
        // The value of every ready pair of the set, then the table's pick per r.
        let mut by_entry: HashMap<usize, Vec<f64>> = HashMap::new();
        for &(e, p) in &choice.positions {
            let i = usize::from(e);
            let after = value.get(&(s | (1 << i))).ok_or(ExtError::Mismatch)?;
            let entry = mission.plan.get(i).ok_or(ExtError::Mismatch)?;
            let pru = acts.prus.get(entry.activity).ok_or(ExtError::Mismatch)?;
            let w = terminal(pru, entry.weight, after);
            let pol = policies.get(p as usize).ok_or(ExtError::Mismatch)?;
            by_entry.insert(i, acts.evaluate_entry(entry.activity, pol, &w)?);
        }
        let mut v = vec![0.0; states];
        for (r, x) in v.iter_mut().enumerate() {
            let (i, _) = table.next(s, r).ok_or(ExtError::Mismatch)?;
            *x = by_entry.get(&i).ok_or(ExtError::Mismatch)?[r];
        }
        value.insert(s, v);
    }
    Ok(value.get(&0).ok_or(ExtError::Mismatch)?[acts.start])
}
