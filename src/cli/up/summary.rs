//! The summary of a run, computed from the executive's journal (so it is exactly
//! what was journaled), plus the exact expected value of the policy in force.

use anyhow::Context;
use hdrhistogram::Histogram;
use rover_compiler::process::{region_store_path, Policy};
use rover_executive::record::{DecisionSource, Record, Step};
use rover_journal::Journal;
use rover_model::{Grid, Mission};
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

/// The sim's journal against the executive's. After damage to the executive's
/// journal, the executive resumes from its last good record and runs the steps it
/// lost again with fresh command ids, so the sim executes them a second time: its
/// journal then holds commands the executive's does not. In a sound run it holds
/// none (a command is journaled by the executive before it is sent).
#[derive(Debug, Clone, Serialize)]
pub struct SimAgreement {
    pub agrees: bool,
    /// Commands the sim executed.
    pub sim_commands: u64,
    /// Of them, commands the executive's journal does not hold: steps executed in the
    /// sim again after the executive lost them.
    pub re_executed: u64,
}

fn sim_agreement(set: &Set, records: &[Record]) -> Option<SimAgreement> {
    let sim =
        Journal::<rover_sim::Executed>::read(&set.run_dir.join(rover_sim::SIM_JOURNAL)).ok()?;
    let known: std::collections::HashSet<u64> = records
        .iter()
        .filter_map(|r| match r {
            Record::Commanded { command_id, .. } => Some(*command_id),
            Record::Step(s) => Some(s.command_id),
            Record::Ext(e) => e.step().map(|x| x.step.command_id),
            _ => None,
        })
        .collect();
    let re_executed = sim
        .records
        .iter()
        .filter(|e| !known.contains(&e.command_id))
        .count() as u64;
    Some(SimAgreement {
        agrees: re_executed == 0,
        sim_commands: sim.records.len() as u64,
        re_executed,
    })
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
    /// Share of the decisions served from exact policies (the controller's or the
    /// executive's fallback copy of an exact library).
    pub exact_share: f64,
    /// Kernel limits in force: fractions of a core / MB per role.
    pub cpu_budget: std::collections::BTreeMap<String, f64>,
    pub mem_budget: std::collections::BTreeMap<String, u64>,
    /// Peak resident set per role (the largest VmHWM seen of its processes), MB.
    pub peak_rss_mb: std::collections::BTreeMap<String, f64>,
    /// CPU seconds per role over the run (every process of the role, restarts
    /// included), and the same per decision made, µs: what the decision path costs
    /// in CPU (the controller's and the executive's) under the budgets in force.
    pub cpu_seconds: std::collections::BTreeMap<String, f64>,
    pub cpu_us_per_decision: std::collections::BTreeMap<String, f64>,
    /// Memory-budgeted roles: the peak use of their group (every process of the role,
    /// page cache included, as the limit counts it), MB.
    pub mem_group_peak_mb: std::collections::BTreeMap<String, f64>,
    /// Anytime mode: seconds from the first library published to the first exact one
    /// (`None`: never, or not anytime).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_exact_after_s: Option<f64>,
    /// Anytime mode: the band its value lies in, from the exact value of the region
    /// policy alone to the optimum.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub anytime_band: Option<AnytimeBand>,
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
    /// The sim's journal against the executive's (`None`: no sim journal).
    pub sim_journal: Option<SimAgreement>,
    pub decision_latency_us: Percentiles,
    pub step_us: Percentiles,
    pub wall_seconds: f64,
    pub journal_records: usize,
    pub journal_truncated_bytes: u64,
    pub run_dir: String,
    pub pids: serde_json::Value,
    /// Single run only: what each activity did.
    pub activities: Vec<ActivityLine>,
    /// Missions with renewals, aborts or retries only: what they did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extensions: Option<super::extensions::ExtSummary>,
    /// Plan repairs by the executive, with what was dropped and why.
    pub repairs: Vec<super::repairs::RepairLine>,
    /// Partially ordered plans only: the fixed order run and its values.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partial_order: Option<super::partial_order::OrderFix>,
    /// A run ended early because a role kept failing: which, why, how it last
    /// ended and the last lines of its log.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<FailureLine>,
}

#[derive(Debug, Clone, Serialize)]
pub struct FailureLine {
    pub role: String,
    pub reason: String,
    pub last_exit: String,
    pub log_tail: Vec<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct AnytimeBand {
    /// Exact expected value of the region controller alone.
    pub regions: f64,
    /// `V*(0, r0)`.
    pub optimal: f64,
}

/// What `refreshes.jsonl` says of the libraries published.
struct Refreshes {
    count: u64,
    /// Epochs of the exact libraries.
    exact: std::collections::HashSet<u64>,
    /// Seconds from the first publication to the first exact one.
    first_exact_after_s: Option<f64>,
}

fn refresh_log(set: &Set, policy: Option<Policy>) -> Refreshes {
    let text = std::fs::read_to_string(set.run_dir.join("refreshes.jsonl")).unwrap_or_default();
    let mut r = Refreshes {
        count: 0,
        exact: std::collections::HashSet::new(),
        first_exact_after_s: None,
    };
    let (mut first_ms, mut first_exact_ms) = (None, None);
    for line in text.lines() {
        r.count += 1;
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        let ms = v["unix_ms"].as_f64();
        first_ms = first_ms.or(ms);
        // Lines written before the mode was logged: the policy says.
        let is_exact = match v["mode"].as_str() {
            Some(m) => m == "exact",
            None => matches!(policy, Some(Policy::Exact)),
        };
        if is_exact {
            r.exact.insert(v["epoch"].as_u64().unwrap_or(0));
            first_exact_ms = first_exact_ms.or(ms);
        }
    }
    if let (Some(a), Some(b)) = (first_ms, first_exact_ms) {
        r.first_exact_after_s = Some((b - a) / 1e3);
    }
    r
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

/// What the journal says, tallied record by record.
struct Tally<'m> {
    mission: &'m Mission,
    rewards: Vec<f64>,
    decisions: u64,
    /// Decisions from exact libraries (epochs in `exact_epochs`).
    exact: u64,
    exact_epochs: std::collections::HashSet<u64>,
    fallback: u64,
    skipped: u64,
    switches: u64,
    plan_updates: u64,
    last_epoch: u64,
    /// Decision latency of the controller's decisions, ns.
    latency: Histogram<u64>,
    /// Executive step time, ns.
    step: Histogram<u64>,
    /// Episode 0, activity by activity (the summary shows them for a single run).
    activities: Vec<ActivityLine>,
    /// Episode 0's steps of the activity under way.
    current: Vec<Step>,
    ext: Option<super::extensions::ExtSummary>,
    repairs: Vec<super::repairs::RepairLine>,
}

impl<'m> Tally<'m> {
    fn new(
        set: &'m Set,
        exact_epochs: std::collections::HashSet<u64>,
    ) -> anyhow::Result<Tally<'m>> {
        let hist = || Histogram::<u64>::new_with_bounds(1, 3_600_000_000_000, 3);
        Ok(Tally {
            mission: &set.mission,
            rewards: Vec::new(),
            decisions: 0,
            exact: 0,
            exact_epochs,
            fallback: 0,
            skipped: 0,
            switches: 0,
            plan_updates: 0,
            last_epoch: 0,
            latency: hist()?,
            step: hist()?,
            activities: Vec::new(),
            current: Vec::new(),
            ext: super::extensions::ExtSummary::new(&set.rm),
            repairs: Vec::new(),
        })
    }

    fn record(&mut self, r: &Record) {
        match r {
            // An extension step counts as a step; it and a repair also feed the extra keys.
            Record::Ext(e) => match super::extensions::step_of(e) {
                Some(es) => {
                    if let Some(x) = self.ext.as_mut() {
                        x.absorb(es);
                    }
                    self.step(&es.step);
                }
                None => {
                    if let rover_executive::record::ExtRecord::Repair(rp) = e {
                        self.plan_updates += 1;
                        self.repairs
                            .push(super::repairs::repair_line(self.mission, rp));
                    }
                }
            },
            Record::Step(s) => self.step(s),
            Record::ActivityDone {
                episode: 0,
                position,
                activity,
                quality,
                reward,
            } => self.activity_done(*position, *activity, *quality, *reward),
            Record::EpisodeEnd { reward, .. } => self.rewards.push(*reward),
            Record::PlanChange { .. } => self.plan_updates += 1,
            _ => {}
        }
    }

    fn step(&mut self, s: &Step) {
        self.decisions += 1;
        if s.source != DecisionSource::FallbackConservative && self.exact_epochs.contains(&s.epoch)
        {
            self.exact += 1;
        }
        if s.source != DecisionSource::Controller {
            self.fallback += 1;
        } else if s.decision_ns > 0 {
            self.latency.saturating_record(s.decision_ns);
        }
        if s.module != s.proposed {
            self.skipped += 1;
        }
        if s.epoch != 0 && s.epoch != self.last_epoch {
            if self.last_epoch != 0 {
                self.switches += 1;
            }
            self.last_epoch = s.epoch;
        }
        self.step.saturating_record(s.step_ns.max(1));
        if s.episode == 0 {
            self.current.push(s.clone());
        }
    }

    /// Episode 0's activity at `position` is done: its line, from its steps.
    fn activity_done(&mut self, position: u32, activity: u32, quality: u32, reward: f64) {
        let a = &self.mission.activities[activity as usize];
        let steps: Vec<&Step> = self
            .current
            .iter()
            .filter(|s| s.position == position)
            .collect();
        self.activities.push(ActivityLine {
            position,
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
            quality,
            reward,
        });
        self.current.retain(|s| s.position != position);
    }
}

/// Mean and standard error of the episodes' rewards (0 when undefined).
fn mean_and_stderr(rewards: &[f64]) -> (f64, f64) {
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
    (mean, stderr)
}

/// Restart recovery times: count, median, 90th percentile and maximum, ms.
fn recovery_ms(out: &SetOutcome) -> serde_json::Value {
    let mut v = out.recovery_ms.clone();
    v.sort_by(f64::total_cmp);
    let q = |q: f64| {
        v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    serde_json::json!({"count": v.len(), "p50": q(0.5), "p90": q(0.9), "max": q(1.0)})
}

/// A JSON object keyed by role.
fn by_role<T: Serialize>(m: &[(&'static str, T)]) -> serde_json::Value {
    m.iter()
        .map(|(r, n)| (r.to_string(), serde_json::json!(n)))
        .collect()
}

pub fn build(args: &Args, set: &Set, out: &SetOutcome) -> anyhow::Result<Summary> {
    let jpath = set.run_dir.join(rover_executive::JOURNAL);
    let rec = Journal::<Record>::read(&jpath)
        .with_context(|| format!("reading the journal {}", jpath.display()))?;
    let policy = Policy::parse(&args.policy).ok();
    let refreshes = refresh_log(set, policy);
    let mut t = Tally::new(set, refreshes.exact.clone())?;
    for r in &rec.records {
        t.record(r);
    }
    let (mean_reward, stderr) = mean_and_stderr(&t.rewards);
    let anytime = matches!(policy, Some(Policy::Anytime { .. }));
    Ok(Summary {
        mission: set.mission.name.clone(),
        policy: args.policy.clone(),
        runs: t.rewards.len() as u64,
        mean_reward,
        stderr,
        expected_value: expected_value(args, set),
        decisions: t.decisions,
        exact_share: if t.decisions > 0 {
            t.exact as f64 / t.decisions as f64
        } else {
            0.0
        },
        cpu_budget: set.cgroups.budgets.cpu.clone(),
        mem_budget: set.cgroups.budgets.mem.clone(),
        peak_rss_mb: out
            .peak_rss_kb
            .iter()
            .map(|(r, kb)| (r.to_string(), *kb as f64 / 1024.0))
            .collect(),
        cpu_seconds: out
            .cpu_seconds
            .iter()
            .map(|(r, s)| (r.to_string(), *s))
            .collect(),
        cpu_us_per_decision: out
            .cpu_seconds
            .iter()
            .filter(|_| t.decisions > 0)
            .map(|(r, s)| (r.to_string(), s * 1e6 / t.decisions as f64))
            .collect(),
        mem_group_peak_mb: set
            .cgroups
            .memory_peaks()
            .into_iter()
            .map(|(r, b)| (r, b as f64 / (1 << 20) as f64))
            .collect(),
        first_exact_after_s: refreshes.first_exact_after_s.filter(|_| anytime),
        anytime_band: if anytime && !set.rm.extended() {
            anytime_band(args, set)
        } else {
            None
        },
        fallback_decisions: t.fallback,
        skipped_not_fitting: t.skipped,
        library_refreshes: refreshes.count,
        library_switches: t.switches,
        plan_updates: t.plan_updates,
        restarts: out.restarts,
        restarts_by_role: by_role(&out.restarts_by_role),
        kills: out.kills,
        hangs: out.hangs,
        crashes: out.crashes,
        stuck_services_removed: out.stuck_services_removed,
        not_restarted: out.not_restarted,
        killed_while_stopping: out.killed_while_stopping,
        refusals: refusals(set, out),
        recovery_ms: recovery_ms(out),
        resumed: set.resume.is_some(),
        journal_recovery: set.resume.as_ref().map(|r| r.scan.clone()),
        sim_journal: sim_agreement(set, &rec.records),
        decision_latency_us: percentiles(&t.latency),
        step_us: percentiles(&t.step),
        wall_seconds: out.wall_seconds,
        journal_records: rec.records.len(),
        journal_truncated_bytes: rec.truncated_bytes,
        run_dir: set.run_dir.display().to_string(),
        pids: by_role(&out.pids),
        activities: if args.runs == 1 {
            t.activities
        } else {
            Vec::new()
        },
        extensions: t.ext,
        repairs: t.repairs,
        partial_order: set.order_fix.clone().map(|mut f| {
            if let Some(p) = &set.partial {
                super::partial_order::orders_run(&mut f, p, &rec.records);
            }
            f
        }),
        failure: out.failure.as_ref().map(|f| FailureLine {
            role: f.role.to_string(),
            reason: f.reason.clone(),
            last_exit: f.last.clone(),
            log_tail: f.log_tail.clone(),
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
        return super::extensions::expected_value(&set.rm);
    }
    let grid = Grid::new(m);
    let r0 = grid.flat(&grid.point(&m.initial()));
    match Policy::parse(&args.policy).ok()? {
        Policy::Exact => {
            let sol = rover_solver::solve::solve_plan(m, &grid);
            sol.v_star.first().and_then(|v| v.get(r0)).copied()
        }
        Policy::Regions { .. } => regions_value(args, set, &grid),
        // Exact policies from the moment they are solved: no single policy's value
        // (see `anytime_band`).
        Policy::Anytime { .. } => None,
    }
}

/// The exact expected value of the region controller of the store in force.
fn regions_value(args: &Args, set: &Set, grid: &Grid) -> Option<f64> {
    let m = &set.mission;
    let path = args
        .store
        .clone()
        .unwrap_or_else(|| region_store_path(&set.run_dir));
    let store = rover_solver::region::store::RegionStore::load(&path, m).ok()?;
    let c = rover_solver::region::RegionController::new(store, m);
    Some(rover_solver::evaluate::evaluate_plan(m, grid, &c))
}

fn anytime_band(args: &Args, set: &Set) -> Option<AnytimeBand> {
    let m = &set.mission;
    let grid = Grid::new(m);
    let r0 = grid.flat(&grid.point(&m.initial()));
    let regions = regions_value(args, set, &grid)?;
    let sol = rover_solver::solve::solve_plan_policy(m, &grid);
    Some(AnytimeBand {
        regions,
        optimal: *sol.value0.get(r0)?,
    })
}
