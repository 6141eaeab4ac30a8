//! The summary of a run, computed from the executive's journal (so it is exactly
//! what was journaled), plus the exact expected value of the policy in force.

use anyhow::Context;
use hdrhistogram::Histogram;
use rover_compiler::process::{region_store_path, Policy};
use rover_executive::journal::Journal;
use rover_executive::record::{DecisionSource, Record, Step};
use rover_model::Grid;
use serde::Serialize;

use super::monitor::SetOutcome;
use super::setup::Set;
use super::Args;

#[derive(Debug, Clone, Serialize)]
pub struct Percentiles {
    pub count: u64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ActivityLine {
    pub position: u32,
    pub activity: String,
    pub modules: Vec<String>,
    pub qualities: Vec<u32>,
    pub quality: u32,
    pub reward: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub mission: String,
    pub policy: String,
    pub runs: u64,
    pub mean_reward: f64,
    pub stderr: f64,
    pub expected_value: Option<f64>,
    pub decisions: u64,
    pub fallback_decisions: u64,
    pub skipped_not_fitting: u64,
    pub library_refreshes: u64,
    pub library_switches: u64,
    pub plan_updates: u64,
    pub restarts: u64,
    pub restarts_by_role: serde_json::Value,
    pub kills: u64,
    pub hangs: u64,
    /// Deaths by a crash signal or an exit (e.g. a role that could not open a service).
    pub crashes: u64,
    /// iceoryx2 services left stuck in creation by a killed process, removed.
    pub stuck_services_removed: u64,
    /// Deaths not restarted because the set was already stopping after the last run.
    pub not_restarted: u64,
    /// Outside SIGKILLs that hit a process during the final stop (not in `kills`).
    pub killed_while_stopping: u64,
    /// Bad input refused at a process boundary: per role, the refusal lines of its
    /// log (messages failing validation, libraries refused), plus `up` (progress).
    pub refusals: serde_json::Value,
    /// Restart recovery times (a death seen -> the new process's first heartbeat), ms.
    pub recovery_ms: serde_json::Value,
    /// `--resume`: what the journal scan found before the set started.
    pub resumed: bool,
    pub journal_recovery: Option<super::options::JournalScan>,
    pub decision_latency_us: Percentiles,
    pub step_us: Percentiles,
    pub wall_seconds: f64,
    pub journal_records: usize,
    pub journal_truncated_bytes: u64,
    pub run_dir: String,
    pub pids: serde_json::Value,
    /// Single run only: what each activity did.
    pub activities: Vec<ActivityLine>,
    /// Extension missions only (issue 8): what renewals, aborts and retries did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extensions: Option<super::ext::ExtSummary>,
    /// Plan repairs by the executive (issue 8), with what was dropped and why.
    pub repairs: Vec<super::ext::RepairLine>,
    /// Partially ordered plans only (issue 8): the fixed order run and its values.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partial_order: Option<super::ext::OrderFix>,
}

fn percentiles(h: &Histogram<u64>) -> Percentiles {
    let us = |v: u64| v as f64 / 1000.0;
    if h.is_empty() {
        return Percentiles {
            count: 0,
            p50: 0.0,
            p90: 0.0,
            p99: 0.0,
            p999: 0.0,
            max: 0.0,
        };
    }
    Percentiles {
        count: h.len(),
        p50: us(h.value_at_quantile(0.5)),
        p90: us(h.value_at_quantile(0.9)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        max: us(h.max()),
    }
}

pub fn build(args: &Args, set: &Set, out: &SetOutcome) -> anyhow::Result<Summary> {
    let jpath = set.run_dir.join(rover_executive::JOURNAL);
    let rec = Journal::<Record>::read(&jpath)
        .with_context(|| format!("reading the journal {}", jpath.display()))?;
    let m = &set.mission;
    let mut rewards = Vec::new();
    let mut decisions = 0u64;
    let mut fallback = 0u64;
    let mut skipped = 0u64;
    let mut switches = 0u64;
    let mut plan_updates = 0u64;
    let mut last_epoch = 0u64;
    let mut lat = Histogram::<u64>::new_with_bounds(1, 3_600_000_000_000, 3)?;
    let mut step = Histogram::<u64>::new_with_bounds(1, 3_600_000_000_000, 3)?;
    let mut activities: Vec<ActivityLine> = Vec::new();
    let mut current: Vec<Step> = Vec::new();
    let mut ext = super::ext::ExtSummary::new(&set.rm);
    let mut repairs = Vec::new();
    for r in &rec.records {
        // An extension step counts as a step; it and a repair also feed the extra keys.
        let r = match r {
            Record::Ext(e) => match super::ext::step_of(e) {
                Some(es) => {
                    if let Some(x) = ext.as_mut() {
                        x.absorb(es);
                    }
                    std::borrow::Cow::Owned(Record::Step(es.step.clone()))
                }
                None => {
                    if let rover_executive::ext::ExtRecord::Repair(rp) = e {
                        plan_updates += 1;
                        repairs.push(super::ext::repair_line(m, rp));
                    }
                    continue;
                }
            },
            other => std::borrow::Cow::Borrowed(other),
        };
        match r.as_ref() {
            Record::Step(s) => {
                decisions += 1;
                if s.source != DecisionSource::Controller {
                    fallback += 1;
                } else if s.decision_ns > 0 {
                    lat.saturating_record(s.decision_ns);
                }
                if s.module != s.proposed {
                    skipped += 1;
                }
                if s.epoch != 0 && s.epoch != last_epoch {
                    if last_epoch != 0 {
                        switches += 1;
                    }
                    last_epoch = s.epoch;
                }
                step.saturating_record(s.step_ns.max(1));
                if s.episode == 0 {
                    current.push(s.clone());
                }
            }
            Record::ActivityDone {
                episode: 0,
                position,
                activity,
                quality,
                reward,
            } => {
                let a = &m.activities[*activity as usize];
                let steps: Vec<&Step> =
                    current.iter().filter(|s| s.position == *position).collect();
                activities.push(ActivityLine {
                    position: *position,
                    activity: a.name.clone(),
                    modules: steps
                        .iter()
                        .map(|s| {
                            a.levels[s.level as usize]
                                .module_name(s.module as usize)
                                .to_string()
                        })
                        .collect(),
                    qualities: steps.iter().map(|s| s.quality_out).collect(),
                    quality: *quality,
                    reward: *reward,
                });
                current.retain(|s| s.position != *position);
            }
            Record::EpisodeEnd { reward, .. } => rewards.push(*reward),
            Record::PlanChange { .. } => plan_updates += 1,
            _ => {}
        }
    }
    let n = rewards.len() as f64;
    let mean = if n > 0.0 {
        rewards.iter().sum::<f64>() / n
    } else {
        0.0
    };
    let stderr = if n > 1.0 {
        let var = rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (var / n).sqrt()
    } else {
        0.0
    };
    let refreshes = std::fs::read_to_string(set.run_dir.join("refreshes.jsonl"))
        .map(|s| s.lines().count() as u64)
        .unwrap_or(0);
    Ok(Summary {
        mission: m.name.clone(),
        policy: args.policy.clone(),
        runs: rewards.len() as u64,
        mean_reward: mean,
        stderr,
        expected_value: expected_value(args, set),
        decisions,
        fallback_decisions: fallback,
        skipped_not_fitting: skipped,
        library_refreshes: refreshes,
        library_switches: switches,
        plan_updates,
        restarts: out.restarts,
        restarts_by_role: out
            .restarts_by_role
            .iter()
            .map(|(r, n)| (r.to_string(), serde_json::json!(n)))
            .collect(),
        kills: out.kills,
        hangs: out.hangs,
        crashes: out.crashes,
        stuck_services_removed: out.stuck_services_removed,
        not_restarted: out.not_restarted,
        killed_while_stopping: out.killed_while_stopping,
        refusals: refusals(set, out),
        recovery_ms: {
            let mut v = out.recovery_ms.clone();
            v.sort_by(f64::total_cmp);
            let q = |q: f64| {
                v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
                    .copied()
                    .unwrap_or(0.0)
            };
            serde_json::json!({"count": v.len(), "p50": q(0.5), "p90": q(0.9), "max": q(1.0)})
        },
        resumed: set.resume.is_some(),
        journal_recovery: set.resume.as_ref().map(|r| r.scan.clone()),
        decision_latency_us: percentiles(&lat),
        step_us: percentiles(&step),
        wall_seconds: out.wall_seconds,
        journal_records: rec.records.len(),
        journal_truncated_bytes: rec.truncated_bytes,
        run_dir: set.run_dir.display().to_string(),
        pids: out
            .pids
            .iter()
            .map(|(r, p)| (r.to_string(), serde_json::json!(p)))
            .collect(),
        activities: if args.runs == 1 {
            activities
        } else {
            Vec::new()
        },
        extensions: ext,
        repairs,
        partial_order: set.order_fix.clone().map(|mut f| {
            if let Some(p) = &set.partial {
                super::ext::orders_run(&mut f, p, &rec.records);
            }
            f
        }),
    })
}

/// Refusal lines (warnings with `rejected` or `refused`) in each role's log. The logs
/// are appended across restarts, so a killed process's refusals are counted too.
fn refusals(set: &Set, out: &SetOutcome) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for r in &set.roles {
        let log = set.run_dir.join("logs").join(format!("{}.log", r.role));
        let n = std::fs::read_to_string(&log)
            .map(|s| {
                s.lines()
                    .filter(|l| {
                        l.contains(" WARN ")
                            && (l.contains(" rejected ") || l.contains(" refused "))
                    })
                    .count()
            })
            .unwrap_or(0);
        m.insert(r.role.to_string(), serde_json::json!(n));
    }
    m.insert("up".into(), serde_json::json!(out.progress_rejected));
    serde_json::Value::Object(m)
}

/// The exact expected value of the policy in force for the mission's plan, from the
/// initial resources: `V*(0, r0)` in exact mode, the exact evaluation of the region
/// controller in regions mode.
fn expected_value(args: &Args, set: &Set) -> Option<f64> {
    let m = &set.mission;
    // A pair plan runs by its order table: the exact value of the table's policy.
    if let Some(v) = set.order_fix.as_ref().and_then(|f| f.dynamic_value) {
        return Some(v);
    }
    if set.rm.extended() {
        return super::ext::expected_value(&set.rm);
    }
    let grid = Grid::new(m);
    let r0 = grid.flat(&grid.point(&m.initial()));
    match Policy::parse(&args.policy).ok()? {
        Policy::Exact => {
            let sol = rover_solver::solve::solve_plan(m, &grid);
            sol.v_star.first().and_then(|v| v.get(r0)).copied()
        }
        Policy::Regions { .. } => {
            let path = args
                .store
                .clone()
                .unwrap_or_else(|| region_store_path(&set.run_dir));
            let store = rover_solver::library::RegionStore::load(&path, m).ok()?;
            let c = rover_solver::region::RegionController::new(store, m);
            Some(rover_solver::evaluate::evaluate_plan(m, &grid, &c))
        }
    }
}
