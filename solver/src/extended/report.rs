//! `solve_file`: the extended optimum of a mission file next to the base model's, for
//! `rover solve` on files that use extension keys and for the extensions' figures.

use std::fmt;
use std::path::Path;
use std::time::Instant;

use anyhow::Context;
use rover_model::mission::Extensions;
use rover_model::{Grid, Mission};

use super::structured::{linearised_in_structured, order_figures, OrderFigures};
use super::{evaluate, solve, solve_structured, BaseInExt};
use crate::solve::solve_plan;

/// The extended optimum against the base model on one mission.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtReport {
    pub mission: String,
    /// Extensions in use (`renewable`, `abort`, `retries`).
    pub extensions: Vec<&'static str>,
    /// Optimal value of the extended model, `V*(1, r0)`.
    pub ext_value: f64,
    /// The base model's optimal value in the base model (renewals, aborts and retries
    /// ignored).
    pub base_model_value: f64,
    /// The base model's optimal policy evaluated in the extended world.
    pub base_in_ext_value: f64,
    /// `ext_value - base_in_ext_value`: what the extended solver adds.
    pub value_added: f64,
    pub ext_seconds: f64,
    pub base_seconds: f64,
    pub ext_policy_bytes: usize,
    pub base_policy_bytes: usize,
    pub ext_states: usize,
    pub base_states: usize,
    /// Task graphs / partial order: how the structured optimum was found (`exact` or
    /// `greedy-order`); `None` for the other extensions.
    pub method: Option<&'static str>,
    /// Partial order: fixed orders against the exact solver.
    pub orders: Option<OrderFigures>,
}

/// Load a mission file (extension keys allowed) and solve it both ways.
pub fn solve_file(path: &Path) -> anyhow::Result<ExtReport> {
    let (mission, ext) = rover_model::mission::load(path)
        .map(rover_model::Mission::into_parts)
        .with_context(|| format!("loading {}", path.display()))?;
    solve_report(&mission, &ext)
}

/// [`solve_file`] on a loaded mission. For task graphs and partially ordered plans the
/// comparison ("base in ext") is the linearised mission's optimal policy (levels as a
/// sequence in file order, plan in file order, the other extensions kept) run in the
/// structured world.
pub fn solve_report(mission: &Mission, ext: &Extensions) -> anyhow::Result<ExtReport> {
    if ext.is_structured() {
        return structured_report(mission, ext);
    }
    let t0 = Instant::now();
    let sol = solve(mission, ext).context("solving the extended model")?;
    let ext_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let base_grid = Grid::new(mission);
    let base = solve_plan(mission, &base_grid);
    let base_seconds = t1.elapsed().as_secs_f64();
    let r0 = base_grid.flat(&base_grid.point(&mission.initial()));
    let base_model_value = base
        .v_star
        .first()
        .and_then(|v| v.get(r0))
        .copied()
        .unwrap_or(0.0);
    let c = BaseInExt {
        base: &base,
        base_grid: &base_grid,
        ext_grid: &sol.grid,
    };
    // The base policy knows nothing of retries: on a failure it moves on. Bounded
    // levels express that by skip at attempts above 0; an unbounded level (one
    // stationary row, no attempt number) is therefore evaluated as `retries = 0`.
    let mut no_unbounded = ext.clone();
    for le in no_unbounded.activities.iter_mut().flatten() {
        le.unbounded = false;
    }
    let base_in_ext_value =
        evaluate(mission, &no_unbounded, &c).context("evaluating the base policy")?;
    Ok(ExtReport {
        mission: mission.name.clone(),
        extensions: ext.keys_used(),
        ext_value: sol.value,
        base_model_value,
        base_in_ext_value,
        value_added: sol.value - base_in_ext_value,
        ext_seconds,
        base_seconds,
        ext_policy_bytes: sol.policy_bytes,
        base_policy_bytes: base.policies.iter().map(|p| p.bytes()).sum(),
        ext_states: sol.states,
        base_states: base.states,
        method: None,
        orders: None,
    })
}

fn structured_report(mission: &Mission, ext: &Extensions) -> anyhow::Result<ExtReport> {
    let sol = solve_structured(mission, ext).context("solving the structured model")?;
    let t1 = Instant::now();
    let base_grid = Grid::new(mission);
    let base = solve_plan(mission, &base_grid);
    let base_seconds = t1.elapsed().as_secs_f64();
    let r0 = base_grid.flat(&base_grid.point(&mission.initial()));
    let base_model_value = base
        .v_star
        .first()
        .and_then(|v| v.get(r0))
        .copied()
        .unwrap_or(0.0);
    let lin = linearised_in_structured(mission, ext).context("evaluating the linearised policy")?;
    let orders = order_figures(mission, ext).context("fixed plan orders")?;
    Ok(ExtReport {
        mission: mission.name.clone(),
        extensions: ext.keys_used(),
        ext_value: sol.value,
        base_model_value,
        base_in_ext_value: lin,
        value_added: sol.value - lin,
        ext_seconds: sol.seconds,
        base_seconds,
        ext_policy_bytes: sol.policy_bytes,
        base_policy_bytes: base.policies.iter().map(|p| p.bytes()).sum(),
        ext_states: sol.states,
        base_states: base.states,
        method: Some(sol.method.name()),
        orders,
    })
}

impl fmt::Display for ExtReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ext = if self.extensions.is_empty() {
            "none".to_string()
        } else {
            self.extensions.join(", ")
        };
        writeln!(f, "mission {:?} (extensions: {ext})", self.mission)?;
        writeln!(
            f,
            "  extended optimum V*(1, r0)           {:.6}",
            self.ext_value
        )?;
        writeln!(
            f,
            "  base optimum, base model             {:.6}",
            self.base_model_value
        )?;
        let what = if self.method.is_some() {
            "linearised policy, structured world "
        } else {
            "base optimal policy, extended world "
        };
        writeln!(f, "  {what} {:.6}", self.base_in_ext_value)?;
        writeln!(
            f,
            "  value added by the extended solver   {:.6}",
            self.value_added
        )?;
        writeln!(
            f,
            "  solve time   extended {:.6} s, base {:.6} s",
            self.ext_seconds, self.base_seconds
        )?;
        writeln!(
            f,
            "  policy size  extended {} B, base {} B",
            self.ext_policy_bytes, self.base_policy_bytes
        )?;
        write!(
            f,
            "  states       extended {}, base {}",
            self.ext_states, self.base_states
        )?;
        if let Some(m) = self.method {
            write!(f, "\n  method       {m}")?;
        }
        if let Some(o) = &self.orders {
            let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.6}"));
            write!(
                f,
                "\n  plan orders  exact {} ({} sets of done entries), file order {:.6}, best fixed order {} (of {} orders), greedy order {:.6} {:?} ({:.6} s), approximate order {:.6} {:?} ({:.6} s)",
                opt(o.exact_value),
                o.exact_sets.map_or("-".to_string(), |n| n.to_string()),
                o.file_order_value,
                opt(o.best_fixed_value),
                o.linear_extensions.map_or("-".to_string(), |n| n.to_string()),
                o.greedy_value,
                o.greedy_order,
                o.greedy_seconds,
                o.approx_value,
                o.approx_order,
                o.approx_seconds
            )?;
        }
        Ok(())
    }
}
