//! Printing the summary (human or JSON) and writing `summary.json`.

use crate::outln;
use anyhow::Context;

use super::setup::Set;
use super::summary::Summary;
use super::Args;

pub fn write_and_print(args: &Args, set: &Set, s: &Summary) -> anyhow::Result<()> {
    let json = serde_json::to_string_pretty(s)?;
    let path = set.run_dir.join("summary.json");
    std::fs::write(&path, &json).with_context(|| format!("writing {}", path.display()))?;
    if args.json {
        outln!("{json}")?;
        return Ok(());
    }
    print_runs(s)?;
    print_values(s)?;
    print_budgets(s)?;
    print_set(s)?;
    print_latency(s)?;
    super::extensions::print(s.extensions.as_ref(), &s.repairs, s.partial_order.as_ref())?;
    outln!("  run directory    {}", s.run_dir)?;
    Ok(())
}

/// The mission line, an early end and each activity of the last run.
fn print_runs(s: &Summary) -> anyhow::Result<()> {
    outln!(
        "mission {} — policy {} — {} run(s) in {:.2} s",
        s.mission,
        s.policy,
        s.runs,
        s.wall_seconds
    )?;
    if let Some(f) = &s.failure {
        outln!(
            "  ENDED EARLY: the {} process keeps failing ({}); its last life: {}",
            f.role,
            f.reason,
            f.last_exit
        )?;
        for l in &f.log_tail {
            outln!("    | {l}")?;
        }
    }
    for a in &s.activities {
        outln!(
            "  {:>3} {:<16} modules [{}] qualities {:?} -> quality {} reward {:.3}",
            a.position,
            a.activity,
            a.modules.join(", "),
            a.qualities,
            a.quality,
            a.reward
        )?;
    }
    Ok(())
}

/// The values: the mean reward against the exact expected value, decisions, the exact share.
fn print_values(s: &Summary) -> anyhow::Result<()> {
    let ev = s
        .expected_value
        .map(|v| format!("{v:.4}"))
        .unwrap_or_else(|| "n/a".into());
    // One run has no standard error; JSON keeps 0 there (a number), the text says so.
    if s.runs > 1 {
        outln!(
            "  mean reward      {:.4} ± {:.4} (standard error)",
            s.mean_reward,
            s.stderr
        )?;
    } else {
        outln!(
            "  mean reward      {:.4} (one run: no standard error)",
            s.mean_reward
        )?;
    }
    outln!("  expected value   {ev} (exact evaluation of the policy)")?;
    outln!(
        "  decisions        {} ({} by fallback, {} skipped as not fitting)",
        s.decisions,
        s.fallback_decisions,
        s.skipped_not_fitting
    )?;
    if s.policy.starts_with("anytime") || s.exact_share > 0.0 {
        let first = s
            .first_exact_after_s
            .map(|t| format!(", first exact policies {t:.2} s after start-up"))
            .unwrap_or_default();
        outln!(
            "  exact share      {:.1} % of decisions from exact policies{first}",
            s.exact_share * 100.0
        )?;
    }
    if let Some(b) = &s.anytime_band {
        outln!(
            "  anytime band     regions alone {:.4} .. optimum {:.4}",
            b.regions,
            b.optimal
        )?;
    }
    Ok(())
}

/// The CPU and memory budgets in force, each role's peak RSS and CPU time.
fn print_budgets(s: &Summary) -> anyhow::Result<()> {
    let budgets: Vec<String> = s
        .cpu_budget
        .iter()
        .map(|(r, f)| format!("{r} {f} core"))
        .chain(s.mem_budget.iter().map(|(r, m)| format!("{r} {m} MB")))
        .collect();
    if !budgets.is_empty() {
        outln!("  budgets          {}", budgets.join(", "))?;
    }
    let rss: Vec<String> = s
        .peak_rss_mb
        .iter()
        .map(|(r, m)| format!("{r} {m:.0}"))
        .collect();
    if !rss.is_empty() {
        outln!(
            "  peak RSS (MB)    {} (sum {:.0})",
            rss.join(", "),
            s.peak_rss_mb.values().sum::<f64>()
        )?;
    }
    let cpu: Vec<String> = s
        .cpu_seconds
        .iter()
        .map(|(r, c)| match s.cpu_us_per_decision.get(r) {
            Some(u) => format!("{r} {c:.2} ({u:.0} us/decision)"),
            None => format!("{r} {c:.2}"),
        })
        .collect();
    if !cpu.is_empty() {
        outln!("  CPU (s)          {}", cpu.join(", "))?;
    }
    Ok(())
}

/// The set: library refreshes, restarts, refused input, the journals at a resume.
fn print_set(s: &Summary) -> anyhow::Result<()> {
    outln!(
        "  library          {} refreshes published, {} switches served, {} plan updates",
        s.library_refreshes,
        s.library_switches,
        s.plan_updates
    )?;
    outln!(
        "  restarts         {} ({} kills, {} hangs; {} not restarted and {} killed while stopping)",
        s.restarts,
        s.kills,
        s.hangs,
        s.not_restarted,
        s.killed_while_stopping
    )?;
    let refused: Vec<String> = s
        .refusals
        .as_object()
        .map(|m| {
            m.iter()
                .filter(|(_, n)| n.as_u64().unwrap_or(0) > 0)
                .map(|(r, n)| format!("{r} {n}"))
                .collect()
        })
        .unwrap_or_default();
    if !refused.is_empty() {
        outln!("  bad input        refused: {}", refused.join(", "))?;
    }
    if let Some(j) = &s.journal_recovery {
        match &j.reason {
            None => outln!("  resumed          from a clean journal of {} records", j.records)?,
            Some(r) => outln!(
                "  resumed          journal damaged: recovered {} records, discarded {} bytes ({r})",
                j.records, j.truncated_bytes
            )?,
        }
    }
    if let Some(a) = s.sim_journal.as_ref().filter(|a| !a.agrees) {
        outln!(
            "  sim journal      disagrees with the executive's: {} of its {} commands are not in the executive's journal (steps the executive lost, executed in the sim again)",
            a.re_executed, a.sim_commands
        )?;
    }
    Ok(())
}

/// Decision and plan-step latency.
fn print_latency(s: &Summary) -> anyhow::Result<()> {
    let l = &s.decision_latency_us;
    outln!(
        "  decision latency p50 {:.1} us, p90 {:.1} us, p99 {:.1} us, max {:.1} us ({} answered by the controller)",
        l.p50, l.p90, l.p99, l.max, l.count
    )?;
    let t = &s.step_us;
    outln!(
        "  plan step        p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        t.p50,
        t.p99,
        t.max
    )?;
    Ok(())
}
