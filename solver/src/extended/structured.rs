//! Missions with task graphs and/or a partially ordered plan: the exact solver, fixed
//! plan orders, and the stated approximation.
//!
//! - **Plan in a fixed order** (a total order, or one linear extension of a partial
//!   order): backward over the positions as in [`super::solve`], each activity solved
//!   by the sequence solver or, for a task graph, by [`super::task_graph::solve_graph`].
//! - **Partially ordered plan, exact**: `V(S, r) = max over ready i of V_i^S(r)`, over
//!   the sets `S` of done entries that respect the order (downward-closed sets, the
//!   "ideals"), where `V_i^S` is entry `i` solved with terminal
//!   `W(q, r) = weight_i·U_i(q) + V(S ∪ {i}, r)`. It costs one activity solve per
//!   (ideal, ready entry); the solver refuses beyond [`MAX_EXACT_SOLVES`] of them.
//! - **Approximation (greedy order)**: a fixed linear extension chosen greedily by
//!   *value per resource*: each entry's optimal value alone from `r0`
//!   (`weight·V_i(r0)` with nothing after it) divided by the expected fraction of the
//!   resources it consumes under that policy (exact evaluation, averaged over the
//!   resources, floored at 1e-9); among the ready entries the highest ratio runs first
//!   (ties: file order). The order is then solved exactly as a fixed plan.
//! - **Approximation used beyond the exact limit ([`approximate_order`])**: the better
//!   of the greedy order and the file order, then improved by adjacent swaps (each
//!   legal swap of two neighbours is solved exactly as a fixed plan; the best strict
//!   improvement is kept; until none improves, at most `n` passes): `O(n)` fixed-plan
//!   solves per pass. The losses of both are measured against the exact solver where
//!   the exact one is feasible (`solver/tests/ext_structured.rs`,
//!   `ext_examples::partial_scaling`).

use std::collections::HashMap;
use std::time::Instant;

use rover_model::mission::{Extensions, PlanOrder};
use rover_model::{Grid, Mission};

use super::model::ExtPru;
use super::solve::{module_value, prepare, solve_pru, terminal};
use super::task_graph::{solve_graph, GraphPolicy, GraphStates};
use super::{unbounded_retry, ExtError, ExtPolicy};

/// Most activity solves (ideal x ready entry) the exact partial-order solver does.
pub const MAX_EXACT_SOLVES: usize = 20_000;

/// The policy of one activity at one place in the plan.
#[derive(Debug, Clone, PartialEq)]
pub enum ActPolicy {
    Linear(ExtPolicy),
    Graph(GraphPolicy),
}

impl ActPolicy {
    pub fn bytes(&self) -> usize {
        match self {
            ActPolicy::Linear(p) => p.table.bytes(),
            ActPolicy::Graph(p) => p.bytes(),
        }
    }
}

/// A solved fixed order: values per position, policies per position, states solved.
pub type Sequence = (Vec<Vec<f64>>, Vec<ActPolicy>, usize);

/// The discretised activities of a mission, with the frontier states of its graphs.
pub struct Activities {
    pub grid: Grid,
    pub start: usize,
    pub prus: Vec<ExtPru>,
    pub graphs: Vec<Option<GraphStates>>,
    points: Vec<Vec<usize>>,
}

impl Activities {
    pub fn new(mission: &Mission, ext: &Extensions) -> Result<Activities, ExtError> {
        let (grid, prus, start) = prepare(mission, ext)?;
        let graphs = ext
            .graphs
            .iter()
            .map(|g| {
                g.as_ref()
                    .map(|g| GraphStates::new(g, mission.quality_levels))
            })
            .collect();
        let points = (0..grid.len()).map(|r| grid.unflat(r)).collect();
        Ok(Activities {
            grid,
            start,
            prus,
            graphs,
            points,
        })
    }

    /// Entry of activity type `a` with `weight`, then values `next`: its optimal
    /// values from its start at every `r`, its policy, and the states solved.
    pub fn solve_entry(
        &self,
        a: usize,
        weight: f64,
        next: &[f64],
    ) -> Result<(Vec<f64>, ActPolicy, usize), ExtError> {
        let pru = self.prus.get(a).ok_or(ExtError::Mismatch)?;
        let w = terminal(pru, weight, next);
        match self.graphs.get(a).and_then(Option::as_ref) {
            None => {
                let (v, p, n) = solve_pru(pru, &self.grid, &self.points, &w)?;
                Ok((v, ActPolicy::Linear(p), n))
            }
            Some(gs) => {
                let (mut values, p) = solve_graph(gs, pru, &self.grid, &self.points, &w, None);
                let n = gs.len() * self.grid.len();
                Ok((values.swap_remove(0), ActPolicy::Graph(p), n))
            }
        }
    }

    /// The value of `policy` for activity type `a` with the terminal `w`
    /// (`[q * states + r]`), from its start at every `r`.
    pub fn evaluate_entry(
        &self,
        a: usize,
        policy: &ActPolicy,
        w: &[f64],
    ) -> Result<Vec<f64>, ExtError> {
        let pru = self.prus.get(a).ok_or(ExtError::Mismatch)?;
        match (self.graphs.get(a).and_then(Option::as_ref), policy) {
            (None, ActPolicy::Linear(p)) => {
                let d = |l: usize, att: usize, q: usize, r: usize| p.decide(l, att, q, r);
                evaluate_linear(pru, &self.grid, &self.points, w, &d)
            }
            (Some(gs), ActPolicy::Graph(p)) => {
                let d = |s: usize, r: usize| p.decide(s, r);
                let (mut v, _) = solve_graph(gs, pru, &self.grid, &self.points, w, Some(&d));
                Ok(v.swap_remove(0))
            }
            _ => Err(ExtError::Mismatch),
        }
    }

    /// A fixed plan order (entry indices): values `v[k][r]` from position `k` of the
    /// order, policies per position, states solved.
    pub fn solve_sequence(&self, mission: &Mission, order: &[usize]) -> Result<Sequence, ExtError> {
        let n = order.len();
        let mut v = vec![Vec::new(); n + 1];
        v[n] = vec![0.0; self.grid.len()];
        let mut policies = Vec::with_capacity(n);
        let mut states = 0usize;
        for k in (0..n).rev() {
            let e = mission.plan.get(order[k]).ok_or(ExtError::Mismatch)?;
            let (vk, p, s) = self.solve_entry(e.activity, e.weight, &v[k + 1])?;
            v[k] = vk;
            policies.push(p);
            states = states.saturating_add(s);
        }
        policies.reverse();
        Ok((v, policies, states))
    }

    /// Expected fraction of the resources (mean over resources of used / r0) entry
    /// `i` consumes alone from `r0` under `policy`.
    fn expected_use(
        &self,
        mission: &Mission,
        i: usize,
        policy: &ActPolicy,
    ) -> Result<f64, ExtError> {
        let e = &mission.plan[i];
        let nq = mission.quality_levels;
        let start = self.grid.unflat(self.start);
        let left: Vec<f64> = self
            .points
            .iter()
            .map(|p| {
                let fr: Vec<f64> = p
                    .iter()
                    .zip(&start)
                    .filter(|(_, &s0)| s0 > 0)
                    .map(|(&x, &s0)| (x as f64 / s0 as f64).min(1.0))
                    .collect();
                if fr.is_empty() {
                    1.0
                } else {
                    fr.iter().sum::<f64>() / fr.len() as f64
                }
            })
            .collect();
        let w: Vec<f64> = (0..nq).flat_map(|_| left.iter().copied()).collect();
        let v = self.evaluate_entry(e.activity, policy, &w)?;
        Ok(1.0 - v[self.start])
    }
}

/// The value of a linear (sequence) activity under `decide(l, a, q, r)`.
pub(crate) fn evaluate_linear(
    pru: &ExtPru,
    grid: &Grid,
    points: &[Vec<usize>],
    w: &[f64],
    decide: &dyn Fn(usize, usize, usize, usize) -> u8,
) -> Result<Vec<f64>, ExtError> {
    let states = grid.len();
    let nq = pru.reward.len();
    let mut next = w.to_vec();
    for (l, level) in pru.levels.iter().enumerate().rev() {
        if level.unbounded {
            let choose = |q: usize, r: usize| decide(l, 0, q, r);
            let (values, _, _) =
                unbounded_retry::solve_level(level, grid, points, &next, Some(&choose))?;
            next = values;
            continue;
        }
        let mut by_attempt = vec![vec![0.0; nq * states]; level.retries + 1];
        for a in (0..=level.retries).rev() {
            let (done, later) = by_attempt.split_at_mut(a + 1);
            let retry = later.first().map(|v| v.as_slice());
            for q in 0..nq {
                for (r, point) in points.iter().enumerate() {
                    let mut j = usize::from(decide(l, a, q, r));
                    if !level.admits(j, q, point) {
                        j = 0;
                    }
                    done[a][q * states + r] = module_value(level, grid, point, q, j, &next, retry);
                }
            }
        }
        next = by_attempt.swap_remove(0);
    }
    next.truncate(states);
    Ok(next)
}

/// How the plan of a [`StructuredSolution`] is run.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanPolicy {
    /// A fixed order of plan entries, with one policy per position.
    Sequence {
        order: Vec<usize>,
        policies: Vec<ActPolicy>,
    },
    /// The exact partially ordered plan: per set of done entries (bitmask), per flat
    /// `r`, the entry to run next, and the policy of each (set, entry).
    Partial {
        sets: Vec<u64>,
        index: HashMap<u64, usize>,
        next: Vec<Vec<u8>>,
        policies: HashMap<(usize, usize), ActPolicy>,
    },
}

impl PlanPolicy {
    /// The entry to run when `done` (bitmask) are done, at flat `r`.
    pub fn next_entry(&self, done: u64, r: usize) -> Option<usize> {
        match self {
            PlanPolicy::Sequence { order, .. } => order.get(done.count_ones() as usize).copied(),
            PlanPolicy::Partial { index, next, .. } => {
                let s = *index.get(&done)?;
                next[s].get(r).map(|&i| usize::from(i))
            }
        }
    }

    /// The policy of entry `i` started when `done` are done.
    pub fn policy(&self, done: u64, i: usize) -> Option<&ActPolicy> {
        match self {
            PlanPolicy::Sequence { order, policies } => {
                let k = done.count_ones() as usize;
                (order.get(k) == Some(&i)).then(|| &policies[k])
            }
            PlanPolicy::Partial {
                index, policies, ..
            } => policies.get(&(*index.get(&done)?, i)),
        }
    }
}

/// Which solver produced a [`StructuredSolution`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Exact (a totally ordered plan, or the exact partial-order solver).
    Exact,
    /// The approximate order ([`approximate_order`]), solved exactly as a fixed plan.
    GreedyOrder,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Exact => "exact",
            Method::GreedyOrder => "approximate-order",
        }
    }
}

/// The solution of a mission with task graphs and/or a partially ordered plan.
#[derive(Debug, Clone, PartialEq)]
pub struct StructuredSolution {
    pub value: f64,
    pub method: Method,
    pub plan: PlanPolicy,
    pub grid: Grid,
    pub start: usize,
    /// Decision states solved (summed over every activity solve).
    pub states: usize,
    pub policy_bytes: usize,
    pub seconds: f64,
}

/// The downward-closed sets of done entries of `order` over `n` entries, in discovery
/// order, and the sum of their ready counts (the exact solver's activity solves), or
/// `None` once that sum passes `limit`.
pub fn ideals(order: &PlanOrder, n: usize, limit: usize) -> Option<(Vec<u64>, usize)> {
    let full = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
    let mut sets = vec![0u64];
    let mut seen: HashMap<u64, ()> = HashMap::from([(0, ())]);
    let mut solves = 0usize;
    let mut k = 0;
    while k < sets.len() {
        let s = sets[k];
        k += 1;
        if s == full {
            continue;
        }
        for i in ready(order, n, s) {
            solves += 1;
            if solves > limit {
                return None;
            }
            let t = s | (1 << i);
            if seen.insert(t, ()).is_none() {
                sets.push(t);
            }
        }
    }
    Some((sets, solves))
}

/// The entries ready when `done` are done.
pub fn ready(order: &PlanOrder, n: usize, done: u64) -> Vec<usize> {
    (0..n)
        .filter(|&i| {
            let p = order.pred_mask(i);
            done & (1 << i) == 0 && done & p == p
        })
        .collect()
}

/// The exact solver of a partially ordered plan (see the module doc).
pub fn solve_partial(
    mission: &Mission,
    acts: &Activities,
    order: &PlanOrder,
) -> Result<StructuredSolution, ExtError> {
    let t0 = Instant::now();
    let n = mission.plan.len();
    let (sets, solves) = ideals(order, n, MAX_EXACT_SOLVES).ok_or_else(|| {
        ExtError::TooManyStates(format!(
            "more than {MAX_EXACT_SOLVES} activity solves over the sets of done plan entries"
        ))
    })?;
    let _ = solves;
    let index: HashMap<u64, usize> = sets.iter().enumerate().map(|(k, &s)| (s, k)).collect();
    let states = acts.grid.len();
    let mut value = vec![Vec::new(); sets.len()];
    let mut next = vec![Vec::new(); sets.len()];
    let mut policies = HashMap::new();
    let mut solved = 0usize;
    let mut by_size: Vec<usize> = (0..sets.len()).collect();
    by_size.sort_by_key(|&k| std::cmp::Reverse(sets[k].count_ones()));
    for k in by_size {
        let s = sets[k];
        let r_list = ready(order, n, s);
        if r_list.is_empty() {
            value[k] = vec![0.0; states];
            next[k] = vec![0; states];
            continue;
        }
        let mut best = vec![f64::NEG_INFINITY; states];
        let mut arg = vec![0u8; states];
        for i in r_list {
            let t = index[&(s | (1 << i))];
            let e = &mission.plan[i];
            let (v, p, c) = acts.solve_entry(e.activity, e.weight, &value[t])?;
            solved = solved.saturating_add(c);
            for r in 0..states {
                if v[r] > best[r] {
                    best[r] = v[r];
                    arg[r] = u8::try_from(i).unwrap_or(u8::MAX);
                }
            }
            policies.insert((k, i), p);
        }
        value[k] = best;
        next[k] = arg;
    }
    let policy_bytes = policies.values().map(ActPolicy::bytes).sum::<usize>()
        + next.iter().map(Vec::len).sum::<usize>();
    Ok(StructuredSolution {
        value: value[index[&0]][acts.start],
        method: Method::Exact,
        plan: PlanPolicy::Partial {
            sets,
            index,
            next,
            policies,
        },
        grid: acts.grid.clone(),
        start: acts.start,
        states: solved,
        policy_bytes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// A fixed order solved exactly, as a [`StructuredSolution`].
pub fn solve_order(
    mission: &Mission,
    acts: &Activities,
    order: &[usize],
    method: Method,
) -> Result<StructuredSolution, ExtError> {
    let t0 = Instant::now();
    let (v, policies, states) = acts.solve_sequence(mission, order)?;
    let policy_bytes = policies.iter().map(ActPolicy::bytes).sum();
    Ok(StructuredSolution {
        value: v[0][acts.start],
        method,
        plan: PlanPolicy::Sequence {
            order: order.to_vec(),
            policies,
        },
        grid: acts.grid.clone(),
        start: acts.start,
        states,
        policy_bytes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The greedy value-per-resource linear extension of `order` (see the module doc).
pub fn greedy_order(
    mission: &Mission,
    acts: &Activities,
    order: &PlanOrder,
) -> Result<Vec<usize>, ExtError> {
    let n = mission.plan.len();
    let zero = vec![0.0; acts.grid.len()];
    let mut density = Vec::with_capacity(n);
    for (i, e) in mission.plan.iter().enumerate() {
        let (v, p, _) = acts.solve_entry(e.activity, e.weight, &zero)?;
        let used = acts.expected_use(mission, i, &p)?.max(1e-9);
        density.push(v[acts.start] / used);
    }
    let mut done = 0u64;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let r = ready(order, n, done);
        let Some(&best) = r
            .iter()
            .max_by(|&&a, &&b| density[a].total_cmp(&density[b]).then_with(|| b.cmp(&a)))
        else {
            break;
        };
        out.push(best);
        done |= 1 << best;
    }
    Ok(out)
}

/// The approximation used beyond the exact limit (see the module doc): the better of
/// the greedy and the file order, improved by legal adjacent swaps.
pub fn approximate_order(
    mission: &Mission,
    acts: &Activities,
    order: &PlanOrder,
) -> Result<Vec<usize>, ExtError> {
    let n = mission.plan.len();
    let value = |o: &[usize]| -> Result<f64, ExtError> {
        Ok(acts.solve_sequence(mission, o)?.0[0][acts.start])
    };
    let greedy = greedy_order(mission, acts, order)?;
    let file: Vec<usize> = (0..n).collect();
    let (gv, fv) = (value(&greedy)?, value(&file)?);
    let (mut cur, mut best) = if gv >= fv { (greedy, gv) } else { (file, fv) };
    for _ in 0..n {
        let mut found: Option<(Vec<usize>, f64)> = None;
        for k in 0..n.saturating_sub(1) {
            // Swapping neighbours is legal unless the second must follow the first.
            if order.after[cur[k + 1]].contains(&cur[k]) {
                continue;
            }
            let mut o = cur.clone();
            o.swap(k, k + 1);
            let v = value(&o)?;
            let bar = found.as_ref().map_or(best, |f| f.1);
            if v > bar + 1e-12 * bar.abs().max(1.0) {
                found = Some((o, v));
            }
        }
        match found {
            Some((o, v)) => {
                cur = o;
                best = v;
            }
            None => break,
        }
    }
    Ok(cur)
}

/// Every linear extension of `order`, or `None` beyond `limit` of them.
pub fn linear_extensions(order: &PlanOrder, n: usize, limit: usize) -> Option<Vec<Vec<usize>>> {
    fn rec(
        order: &PlanOrder,
        n: usize,
        done: u64,
        cur: &mut Vec<usize>,
        out: &mut Vec<Vec<usize>>,
        limit: usize,
    ) -> bool {
        if cur.len() == n {
            out.push(cur.clone());
            return out.len() <= limit;
        }
        for i in ready(order, n, done) {
            cur.push(i);
            if !rec(order, n, done | (1 << i), cur, out, limit) {
                return false;
            }
            cur.pop();
        }
        true
    }
    let mut out = Vec::new();
    rec(order, n, 0, &mut Vec::new(), &mut out, limit).then_some(out)
}

/// Solve a mission that may use task graphs and a partially ordered plan: exactly
/// when the partial order allows it (or the plan is totally ordered), otherwise by the
/// greedy order. Also accepts unstructured missions (then it is [`super::solve`]'s
/// optimum, with the general state layout).
pub fn solve_structured(
    mission: &Mission,
    ext: &Extensions,
) -> Result<StructuredSolution, ExtError> {
    let acts = Activities::new(mission, ext)?;
    match &ext.order {
        None => {
            let order: Vec<usize> = (0..mission.plan.len()).collect();
            solve_order(mission, &acts, &order, Method::Exact)
        }
        Some(order) => match solve_partial(mission, &acts, order) {
            Err(ExtError::TooManyStates(_)) => {
                let t0 = Instant::now();
                let g = approximate_order(mission, &acts, order)?;
                let mut sol = solve_order(mission, &acts, &g, Method::GreedyOrder)?;
                sol.seconds = t0.elapsed().as_secs_f64();
                Ok(sol)
            }
            other => other,
        },
    }
}

/// The mission's structure removed: plan in file order, task-graph activities read as
/// the sequence of their levels in file order (what the base loader would read).
pub fn linearised(ext: &Extensions) -> Extensions {
    let mut e = ext.clone();
    e.graphs = vec![None; e.graphs.len()];
    e.order = None;
    e
}

/// The value, in the true (structured) world, of the linearised mission's optimal
/// policy run in file order: in a task graph it runs the first unfinished level in
/// file order with the module the sequence policy picks for that level's input
/// quality. This is "the same mission linearised" the figures compare against.
pub fn linearised_in_structured(mission: &Mission, ext: &Extensions) -> Result<f64, ExtError> {
    let lin = linearised(ext);
    let lin_sol = super::solve(mission, &lin)?;
    let acts = Activities::new(mission, ext)?;
    let n = mission.plan.len();
    let states = acts.grid.len();
    let mut v = vec![0.0; states];
    for i in (0..n).rev() {
        let e = &mission.plan[i];
        let pru = acts.prus.get(e.activity).ok_or(ExtError::Mismatch)?;
        let w = terminal(pru, e.weight, &v);
        let pol = &lin_sol.policies[i];
        v = match acts.graphs.get(e.activity).and_then(Option::as_ref) {
            None => {
                let d = |l: usize, a: usize, q: usize, r: usize| pol.decide(l, a, q, r);
                evaluate_linear(pru, &acts.grid, &acts.points, &w, &d)?
            }
            Some(gs) => {
                let d = |s: usize, r: usize| {
                    let l = (0..pru.levels.len()).find(|&l| gs.ready(s, l)).unwrap_or(0);
                    let j = pol.decide(l, 0, gs.input(s, l), r);
                    (u8::try_from(l).unwrap_or(0), j)
                };
                let (mut vals, _) = solve_graph(gs, pru, &acts.grid, &acts.points, &w, Some(&d));
                vals.swap_remove(0)
            }
        };
    }
    Ok(v[acts.start])
}

/// Fixed orders against the exact partial-order solver, for reports.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderFigures {
    /// The exact partial-order optimum (`None` when too large to solve exactly).
    pub exact_value: Option<f64>,
    pub exact_seconds: Option<f64>,
    /// Sets of done entries the exact solver went through.
    pub exact_sets: Option<usize>,
    /// The plan in file order (the base model's reading), solved exactly.
    pub file_order_value: f64,
    /// The greedy value-per-resource order, solved exactly, and its order.
    pub greedy_value: f64,
    pub greedy_order: Vec<usize>,
    pub greedy_seconds: f64,
    /// The approximation used beyond the exact limit, solved exactly, and its order.
    pub approx_value: f64,
    pub approx_order: Vec<usize>,
    pub approx_seconds: f64,
    /// The best of all linear extensions (when there are at most 5040) and their count.
    pub best_fixed_value: Option<f64>,
    pub linear_extensions: Option<usize>,
}

/// [`OrderFigures`] of a partially ordered mission.
pub fn order_figures(
    mission: &Mission,
    ext: &Extensions,
) -> Result<Option<OrderFigures>, ExtError> {
    let Some(order) = &ext.order else {
        return Ok(None);
    };
    let acts = Activities::new(mission, ext)?;
    let n = mission.plan.len();
    let exact = match solve_partial(mission, &acts, order) {
        Ok(s) => Some(s),
        Err(ExtError::TooManyStates(_)) => None,
        Err(e) => return Err(e),
    };
    let exact_sets = exact.as_ref().and_then(|s| match &s.plan {
        PlanPolicy::Partial { sets, .. } => Some(sets.len()),
        PlanPolicy::Sequence { .. } => None,
    });
    let file: Vec<usize> = (0..n).collect();
    let file_order_value = solve_order(mission, &acts, &file, Method::Exact)?.value;
    let t0 = Instant::now();
    let greedy = greedy_order(mission, &acts, order)?;
    let greedy_value = solve_order(mission, &acts, &greedy, Method::GreedyOrder)?.value;
    let greedy_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let approx = approximate_order(mission, &acts, order)?;
    let approx_value = solve_order(mission, &acts, &approx, Method::GreedyOrder)?.value;
    let approx_seconds = t1.elapsed().as_secs_f64();
    let (best_fixed_value, linear_extensions) = match linear_extensions(order, n, 5040) {
        Some(all) => {
            let mut best = f64::NEG_INFINITY;
            for o in &all {
                best = best.max(solve_order(mission, &acts, o, Method::Exact)?.value);
            }
            (Some(best), Some(all.len()))
        }
        None => (None, None),
    };
    Ok(Some(OrderFigures {
        exact_value: exact.as_ref().map(|s| s.value),
        exact_seconds: exact.as_ref().map(|s| s.seconds),
        exact_sets,
        file_order_value,
        greedy_value,
        greedy_order: greedy,
        greedy_seconds,
        approx_value,
        approx_order: approx,
        approx_seconds,
        best_fixed_value,
        linear_extensions,
    }))
}
