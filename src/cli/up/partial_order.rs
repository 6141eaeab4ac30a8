//! `rover up` on a partially ordered plan: the order the process set runs (chosen on
//! board from the compiler's order table, or one fixed order chosen at start), and
//! the orders the journal shows were run.

use rover_model::Mission;
use serde::Serialize;

use crate::cli::user_error;

/// How `rover up` runs a partially ordered plan. `--order dynamic` (the
/// default): the executive chooses the next ready entry on board after every activity
/// from the compiler's order table (`rover_solver::extended::partial_order`), over the *pair
/// plan* the roles run (one position per (done set, entry) pair). `--order fixed`: one
/// fixed order chosen here at start. Every value reported is exact.
#[derive(Debug, Clone, Serialize)]
pub struct OrderFix {
    /// `dynamic` or `fixed` (what runs).
    pub run: String,
    /// How the best fixed order was chosen.
    pub method: String,
    /// File positions of the plan entries, in the best fixed order.
    pub positions: Vec<usize>,
    /// Their `id`s (or activity names), in that order.
    pub order: Vec<String>,
    /// Exact value of the optimal policy of that fixed order.
    pub order_value: f64,
    /// Exact optimum of the dynamic choice (`None` beyond the exact solver's limit).
    pub dynamic_optimum: Option<f64>,
    /// Exact value of the file order (the base model's reading).
    pub file_order_value: f64,
    /// The on-board order table (dynamic only): how it was compiled, the exact value
    /// of running it (evaluated on the table itself), its size and compile time.
    pub dynamic_method: Option<String>,
    pub dynamic_value: Option<f64>,
    pub sets: Option<usize>,
    pub pairs: Option<usize>,
    pub table_runs: Option<usize>,
    pub compile_seconds: Option<f64>,
    /// Episodes per order actually run (dynamic: from the journal's choices).
    pub orders_run: Vec<OrderCount>,
    /// On-board choices journaled, and the wall time of their table lookups (µs).
    pub choices: u64,
    pub choice_us_p50: Option<f64>,
    pub choice_us_max: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct OrderCount {
    pub order: Vec<String>,
    pub episodes: u64,
}

/// A partially ordered plan prepared for the process set.
pub struct OrderRun {
    /// The mission text the roles load (the pair plan, or the fixed order).
    pub text: String,
    /// Dynamic: the original text, given to the compiler (`--partial-order`).
    pub partial: Option<String>,
    pub fix: OrderFix,
}

/// Run-directory file holding the original partially ordered mission (dynamic).
pub const PARTIAL_FILE: &str = "partial-order.toml";

/// Most linear extensions compared exhaustively (beyond: the approximate order).
const MAX_ORDERS: usize = 5040;

/// Name of plan entry `i` (its `id`, else its activity).
fn entry_name(m: &Mission, ids: &[Option<String>], i: usize) -> String {
    ids.get(i).cloned().flatten().unwrap_or_else(|| {
        m.activities
            .get(m.plan[i].activity)
            .map_or_else(|| format!("#{i}"), |a| a.name.clone())
    })
}

/// Prepare a partially ordered mission for the process set (see [`OrderFix`]), or
/// `None` when `text` has no partial order (or also uses task graphs, which the
/// process set refuses later with its own words).
pub fn plan_order(text: &str, origin: &str, dynamic: bool) -> anyhow::Result<Option<OrderRun>> {
    use rover_solver::extended::structured::{self, Activities, Method};
    let Ok((m, ext)) =
        rover_model::mission::parse_str(text, origin).map(rover_model::Mission::into_parts)
    else {
        return Ok(None);
    };
    let Some(po) = &ext.order else {
        return Ok(None);
    };
    if ext.graphs.iter().any(Option::is_some) {
        return Ok(None);
    }
    let err = |e: rover_solver::extended::ExtError| user_error(format!("{origin}: {e}"));
    let acts = Activities::new(&m, &ext).map_err(err)?;
    let n = m.plan.len();
    let value = |o: &[usize]| -> anyhow::Result<f64> {
        Ok(structured::solve_order(&m, &acts, o, Method::Exact)
            .map_err(err)?
            .value)
    };
    let (positions, method) = match structured::linear_extensions(po, n, MAX_ORDERS) {
        Some(all) => {
            let mut best: Option<(Vec<usize>, f64)> = None;
            for o in &all {
                let v = value(o)?;
                if best.as_ref().is_none_or(|b| v > b.1 + 1e-12) {
                    best = Some((o.clone(), v));
                }
            }
            let (o, _) = best.ok_or_else(|| user_error("the plan has no legal order"))?;
            (
                o,
                format!("best fixed order of {} linear extensions", all.len()),
            )
        }
        None => (
            structured::approximate_order(&m, &acts, po).map_err(err)?,
            "approximate order (greedy value per resource, improved by adjacent swaps)".to_string(),
        ),
    };
    let dynamic_optimum = match structured::solve_partial(&m, &acts, po) {
        Ok(s) => Some(s.value),
        Err(rover_solver::extended::ExtError::TooManyStates(_)) => None,
        Err(e) => return Err(err(e)),
    };
    let file: Vec<usize> = (0..n).collect();
    let mut fix = OrderFix {
        run: if dynamic { "dynamic" } else { "fixed" }.into(),
        method,
        order: positions
            .iter()
            .map(|&i| entry_name(&m, &po.ids, i))
            .collect(),
        order_value: value(&positions)?,
        dynamic_optimum,
        file_order_value: value(&file)?,
        positions,
        dynamic_method: None,
        dynamic_value: None,
        sets: None,
        pairs: None,
        table_runs: None,
        compile_seconds: None,
        orders_run: Vec::new(),
        choices: 0,
        choice_us_p50: None,
        choice_us_max: None,
    };
    let (run_text, partial) = if dynamic {
        let op = rover_solver::extended::partial_order::compile(
            &m,
            &ext,
            rover_transport::msg::MAX_PLAN,
        )
        .map_err(err)?;
        let entries: Vec<usize> = op.pairs.iter().map(|&(_, i)| i).collect();
        let pairs = rover_model::wire::pair_plan_text(text, origin, &entries)
            .map_err(|e| user_error(format!("{e}")))?;
        let prm =
            rover_model::wire::parse(&pairs, origin).map_err(|e| user_error(format!("{e}")))?;
        let table = op.table(&m, prm.hash);
        let v =
            rover_solver::extended::partial_order::evaluate_table(&m, &acts, &table, &op.policies)
                .map_err(err)?;
        fix.dynamic_method = Some(op.method.name());
        fix.dynamic_value = Some(v);
        fix.sets = Some(op.sets.len());
        fix.pairs = Some(op.pairs.len());
        fix.table_runs = Some(table.runs());
        fix.compile_seconds = Some(op.seconds);
        (pairs, Some(text.to_string()))
    } else {
        let fixed = rover_model::wire::fixed_order_text(text, origin, &fix.positions)
            .map_err(|e| user_error(format!("{e}")))?;
        (fixed, None)
    };
    tracing::info!(
        "partially ordered plan, run {}: best fixed order [{}] ({}) exact value {:.4}; order table {}; dynamic optimum {}; file order {:.4}",
        fix.run,
        fix.order.join(", "),
        fix.method,
        fix.order_value,
        fix.dynamic_value
            .map_or_else(|| "not used".to_string(), |v| format!("{v:.4}")),
        fix.dynamic_optimum
            .map_or_else(|| "not solved (too large)".to_string(), |v| format!("{v:.4}")),
        fix.file_order_value
    );
    Ok(Some(OrderRun {
        text: run_text,
        partial,
        fix,
    }))
}

/// The orders the journal's choices ran, by episode (entry names), counted.
pub fn orders_run(fix: &mut OrderFix, partial: &str, records: &[rover_executive::record::Record]) {
    use rover_executive::record::ExtRecord;
    use rover_executive::record::Record;
    let Ok((m, ext)) =
        rover_model::mission::parse_str(partial, "partial").map(rover_model::Mission::into_parts)
    else {
        return;
    };
    let ids = ext.order.map(|o| o.ids).unwrap_or_default();
    let mut by_episode: std::collections::BTreeMap<u64, Vec<usize>> = Default::default();
    let mut ns = Vec::new();
    for r in records {
        if let Record::Ext(ExtRecord::Order(c)) = r {
            ns.push(c.ns);
            if let Some(e) = c.entry {
                by_episode.entry(c.episode).or_default().push(e as usize);
            }
        }
    }
    let mut counts: std::collections::BTreeMap<Vec<usize>, u64> = Default::default();
    for o in by_episode.into_values() {
        *counts.entry(o).or_default() += 1;
    }
    let mut v: Vec<OrderCount> = counts
        .into_iter()
        .map(|(o, episodes)| OrderCount {
            order: o.iter().map(|&i| entry_name(&m, &ids, i)).collect(),
            episodes,
        })
        .collect();
    v.sort_by_key(|c| std::cmp::Reverse(c.episodes));
    fix.orders_run = v;
    ns.sort_unstable();
    fix.choices = ns.len() as u64;
    fix.choice_us_p50 = ns.get(ns.len() / 2).map(|&x| x as f64 / 1e3);
    fix.choice_us_max = ns.last().map(|&x| x as f64 / 1e3);
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARTIAL: &str = include_str!("../../../missions/ext-partial.toml");
    const GRAPH: &str = include_str!("../../../missions/ext-graph.toml");

    /// The fixed text is an ordinary mission whose plan is the chosen order, with the
    /// value reported; the dynamic text is the pair plan of the order table; files
    /// without a partial order are left alone.
    #[test]
    fn plan_order_prepares_only_partial_orders() {
        let run = plan_order(PARTIAL, "partial", false).unwrap().unwrap();
        let fix = &run.fix;
        assert!(run.partial.is_none());
        let rm = rover_model::wire::parse(&run.text, "fixed").unwrap();
        assert!(
            !rm.extended(),
            "a fixed partial-only mission is a base mission"
        );
        let (m0, ext0) = rover_model::mission::parse_str(PARTIAL, "p")
            .map(rover_model::Mission::into_parts)
            .unwrap();
        let want: Vec<usize> = fix.positions.iter().map(|&i| m0.plan[i].activity).collect();
        let got: Vec<usize> = rm.mission.plan.iter().map(|e| e.activity).collect();
        assert_eq!(got, want);
        assert!(fix.order_value >= fix.file_order_value - 1e-12);
        assert!(fix.order_value <= fix.dynamic_optimum.unwrap() + 1e-9);
        let dynamic = plan_order(PARTIAL, "partial", true).unwrap().unwrap();
        assert_eq!(dynamic.partial.as_deref(), Some(PARTIAL));
        let pairs = rover_model::wire::parse(&dynamic.text, "pairs").unwrap();
        let op = rover_solver::extended::partial_order::compile(&m0, &ext0, 1024).unwrap();
        assert_eq!(pairs.mission.plan, op.pair_plan(&m0));
        let v = dynamic.fix.dynamic_value.unwrap();
        assert!((v - dynamic.fix.dynamic_optimum.unwrap()).abs() < 1e-9);
        assert!(plan_order(GRAPH, "graph", true).unwrap().is_none());
        assert!(plan_order(rover_model::mission::DEFAULT_MISSION, "d", true)
            .unwrap()
            .is_none());
    }
}
