//! `rover up` on extension missions (renewable resources, aborts, retries, task
//! graphs): the policy check, the exact extended value, the summary's `extensions`
//! key read from the executive's `Record::Ext` journal records, and the human lines
//! of the summary's extra keys (extensions, repairs, partial order).

use crate::outln;
use rover_compiler::process::Policy;
use rover_executive::record::{ExtRecord, ExtStep};
use rover_model::wire::RoleMission;
use rover_transport::msg::OutcomeStatus;
use serde::Serialize;

use crate::cli::user_error;

use super::partial_order::OrderFix;
use super::repairs::RepairLine;

/// `--policy regions:N` is refused on an extension file (region libraries are built
/// for the base model only).
pub fn check_policy(rm: &RoleMission, policy: Policy) -> anyhow::Result<()> {
    match policy {
        Policy::Regions { .. } | Policy::Anytime { .. } if rm.extended() => Err(user_error(
            rover_compiler::process::exact_extended::REGIONS_REFUSED,
        )),
        _ => Ok(()),
    }
}

/// `V*(r0)` of the extended model as the process set runs it (task graphs included).
pub fn expected_value(rm: &RoleMission) -> Option<f64> {
    rover_compiler::process::exact_extended::expected_value(rm).ok()
}

/// What the extensions did over all runs.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ExtSummary {
    /// Extension keys the mission uses.
    pub keys: Vec<&'static str>,
    /// Level attempts journaled (every decision of an extension mission).
    pub attempts: u64,
    /// Attempts after the first at a level (`retries`).
    pub retries: u64,
    /// Modules cut short by an exhausted resource (`abort`).
    pub aborted: u64,
    /// Outcomes that renewed something, and the total renewed per resource (base
    /// units, before the capacity clamp).
    pub renewals: u64,
    pub renewed: Vec<u64>,
}

impl ExtSummary {
    pub fn new(rm: &RoleMission) -> Option<ExtSummary> {
        rm.extended().then(|| ExtSummary {
            keys: rm.ext.keys_used(),
            renewed: vec![0; rm.mission.resources.len()],
            ..ExtSummary::default()
        })
    }

    pub fn absorb(&mut self, e: &ExtStep) {
        self.attempts += 1;
        if e.attempt > 0 {
            self.retries += 1;
        }
        if e.step.status == OutcomeStatus::Aborted as u32 {
            self.aborted += 1;
        }
        if e.renewed.iter().any(|&x| x > 0) {
            self.renewals += 1;
        }
        for (t, &x) in self.renewed.iter_mut().zip(&e.renewed) {
            *t = t.saturating_add(x);
        }
    }
}

/// The step of an extension record, if it is one (the summary counts it as a step).
pub fn step_of(e: &ExtRecord) -> Option<&ExtStep> {
    e.step()
}

/// The human lines of the extra keys.
pub fn print(
    ext: Option<&ExtSummary>,
    repairs: &[RepairLine],
    order: Option<&OrderFix>,
) -> anyhow::Result<()> {
    if let Some(o) = order {
        let optimum = o.dynamic_optimum.map_or_else(
            || "not solved (too large)".to_string(),
            |v| format!("{v:.4}"),
        );
        match (o.dynamic_value, &o.dynamic_method) {
            (Some(v), Some(how)) => {
                outln!(
                    "  partial order    next entry chosen on board ({how}; {} sets, {} pairs, {} runs): exact value {v:.4}; dynamic optimum {optimum}; best fixed order [{}] {:.4}; file order {:.4}",
                    o.sets.unwrap_or(0),
                    o.pairs.unwrap_or(0),
                    o.table_runs.unwrap_or(0),
                    o.order.join(", "),
                    o.order_value,
                    o.file_order_value
                )?;
                if let (Some(p50), Some(max)) = (o.choice_us_p50, o.choice_us_max) {
                    outln!(
                        "                   {} choices on board, table lookup p50 {p50:.2} us, max {max:.2} us",
                        o.choices
                    )?;
                }
                for c in o.orders_run.iter().take(6) {
                    outln!(
                        "                   {:>6} episodes ran [{}]",
                        c.episodes,
                        c.order.join(", ")
                    )?;
                }
            }
            _ => outln!(
                "  partial order    run in one fixed order [{}] ({}): exact value {:.4}; dynamic optimum {optimum}; file order {:.4}",
                o.order.join(", "),
                o.method,
                o.order_value,
                o.file_order_value
            )?,
        }
    }
    if let Some(e) = ext {
        outln!(
            "  extensions       {} — {} attempts, {} retries, {} aborted, {} renewals (renewed {:?})",
            e.keys.join(", "),
            e.attempts,
            e.retries,
            e.aborted,
            e.renewals,
            e.renewed
        )?;
    }
    for r in repairs {
        outln!(
            "  plan repair      episode {} position {}: {}{}",
            r.episode,
            r.at_position,
            r.reason,
            if r.reordered {
                "; reordered by value per resource"
            } else {
                ""
            }
        )?;
        for d in &r.dropped {
            outln!(
                "                   dropped {} (position {}): {}",
                d.activity,
                d.position,
                d.why
            )?;
        }
        outln!(
            "                   [{}] -> [{}]; exact value of the rest {:.4} unrepaired, {:.4} repaired",
            r.before.join(", "),
            r.after.join(", "),
            r.value_unrepaired,
            r.value_repaired
        )?;
    }
    Ok(())
}
