//! What the run report shows, drawn from a run directory: one pass over the journal
//! (steps, activities, episodes), the compiler's refreshes, the supervisor's events
//! and the role logs.

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use rover_executive::record::{plan_entries, DecisionSource, ExtRecord, Record, Step};
use rover_model::{Grid, Mission, PlanEntry};

use crate::observe::logs::LogLine;
use crate::observe::run_dir::RunDir;

/// A level step of either kind of mission (base or extension).
pub fn step_of(r: &Record) -> Option<&Step> {
    match r {
        Record::Step(s) => Some(s),
        Record::Ext(e) => e.step().map(|x| &x.step),
        _ => None,
    }
}

pub struct EpisodeTrace {
    /// (plan position, resources left after it) per activity done, in order; the
    /// first point is the allocation at position 0.
    pub resources: Vec<(f64, Vec<u64>)>,
    pub reward: Option<f64>,
}

/// One activity start in regions mode.
pub struct RegionPoint {
    /// Seconds since the start of the run.
    pub t: f64,
    /// Activity starts before this one in the run (episode after episode).
    pub x: f64,
    /// Library epoch of the activity's first decision.
    pub epoch: u64,
    pub region: Option<u32>,
    /// Estimated value-to-go of the remaining plan from the budget at this boundary.
    pub oc: Option<f64>,
}

pub struct Fault {
    pub t: f64,
    pub role: String,
    pub kind: String,
    pub detail: String,
    pub recovery_ms: Option<f64>,
}

pub struct ReportData {
    pub title: String,
    pub state: String,
    pub live: bool,
    pub regions_mode: bool,
    pub resource_names: Vec<String>,
    pub resource_units: Vec<String>,
    pub limits: Vec<u64>,
    pub plan_len: usize,
    pub episodes: Vec<EpisodeTrace>,
    pub expected_value: Option<f64>,
    /// `(position, level) -> module name -> count`; the order of module names is the
    /// level's (skip first).
    pub modules: BTreeMap<(u32, u32), Vec<(String, u64)>>,
    /// Activity name at each plan position (mission plan).
    pub position_names: Vec<String>,
    pub latency_ns: Vec<u64>,
    pub latency: Option<(f64, f64, f64)>,
    pub by_source: Vec<(&'static str, u64)>,
    pub decisions: u64,
    pub regions: Vec<RegionPoint>,
    /// (t, epoch, region) of every library the compiler published.
    pub refreshes: Vec<(f64, u64, u32)>,
    /// (t, epoch) where the executive's steps first used a new library.
    pub switches: Vec<(f64, u64)>,
    pub oc_note: Option<String>,
    pub faults: Vec<Fault>,
    pub roles: Vec<String>,
    pub duration_s: f64,
    pub truncated_bytes: u64,
}

fn source_name(s: DecisionSource) -> &'static str {
    match s {
        DecisionSource::Controller => "controller",
        DecisionSource::FallbackLibrary => "fallback: library copy",
        DecisionSource::FallbackConservative => "fallback: conservative",
    }
}

/// An activity boundary: when it started, its episode and position, the grid budget
/// and the plan in force there.
type Boundary = (f64, u64, u32, Vec<usize>, Vec<PlanEntry>);

/// What the walk of the journal gathers, record by record.
struct Walk<'a> {
    m: &'a Mission,
    grid: Grid,
    initial: Vec<u64>,
    regions_mode: bool,
    region_of: BTreeMap<u64, u32>,
    episodes: Vec<EpisodeTrace>,
    modules: BTreeMap<(u32, u32), Vec<(String, u64)>>,
    latency_ns: Vec<u64>,
    by_source: [u64; 3],
    decisions: u64,
    last_epoch: u64,
    switches: Vec<(f64, u64)>,
    regions: Vec<RegionPoint>,
    plan: Vec<PlanEntry>,
    budget: Vec<usize>,
    seen_position: Option<(u64, u32)>,
    pending_boundary: Option<Boundary>,
    boundaries: Vec<Boundary>,
    last_after: Option<Vec<u64>>,
}

impl<'a> Walk<'a> {
    fn new(run: &'a RunDir) -> Walk<'a> {
        let m = run.mission();
        let initial = m.initial();
        let grid = Grid::new(m);
        let budget = grid.point(&initial);
        Walk {
            m,
            grid,
            initial,
            regions_mode: run.options.policy.starts_with("regions"),
            region_of: run.refreshes.iter().map(|r| (r.epoch, r.region)).collect(),
            episodes: Vec::new(),
            modules: BTreeMap::new(),
            latency_ns: Vec::new(),
            by_source: [0; 3],
            decisions: 0,
            last_epoch: 0,
            switches: Vec::new(),
            regions: Vec::new(),
            plan: m.plan.clone(),
            budget,
            seen_position: None,
            pending_boundary: None,
            boundaries: Vec::new(),
            last_after: None,
        }
    }

    /// One journal record at time `t` (seconds into the run).
    fn record(&mut self, t: f64, r: &Record) {
        match r {
            Record::EpisodeStart { .. } => {
                self.episodes.push(EpisodeTrace {
                    resources: vec![(0.0, self.initial.clone())],
                    reward: None,
                });
                self.plan = self.m.plan.clone();
                self.budget = self.grid.point(&self.initial);
            }
            Record::PlanChange { plan: p, .. } => self.plan = plan_entries(p),
            Record::ActivityDone { position, .. } => {
                if let (Some(e), Some(last)) = (self.episodes.last_mut(), &self.last_after) {
                    e.resources.push((*position as f64 + 1.0, last.clone()));
                }
            }
            Record::EpisodeEnd { reward, .. } => {
                if let Some(e) = self.episodes.last_mut() {
                    e.reward = Some(*reward);
                }
            }
            Record::Ext(ExtRecord::Repair(rp)) => self.plan = plan_entries(&rp.plan),
            _ => {}
        }
        if let Some(s) = step_of(r) {
            self.step(t, s);
        }
    }

    /// One step: its decision, the region and boundary it starts, the module it ran.
    fn step(&mut self, t: f64, s: &Step) {
        self.decisions += 1;
        self.by_source[s.source as usize] += 1;
        if s.source == DecisionSource::Controller && s.decision_ns > 0 {
            self.latency_ns.push(s.decision_ns);
        }
        if s.epoch != 0 && s.epoch != self.last_epoch {
            if self.last_epoch != 0 {
                self.switches.push((t, s.epoch));
            }
            self.last_epoch = s.epoch;
        }
        if self.seen_position != Some((s.episode, s.position)) {
            self.seen_position = Some((s.episode, s.position));
            if let Some(b) = self.pending_boundary.take() {
                self.boundaries.push(b);
            }
            self.pending_boundary = Some((
                t,
                s.episode,
                s.position,
                self.budget.clone(),
                self.plan.clone(),
            ));
            if self.regions_mode {
                self.regions.push(RegionPoint {
                    t,
                    x: self.regions.len() as f64,
                    epoch: s.epoch,
                    region: self.region_of.get(&s.epoch).copied(),
                    oc: None,
                });
            }
        }
        self.last_after = Some(s.resources_after.clone());
        self.budget = s.budget_after.iter().map(|&b| b as usize).collect();
        let a = self.m.activities.get(s.activity as usize);
        let counts = self
            .modules
            .entry((s.position, s.level))
            .or_insert_with(|| {
                a.and_then(|a| a.levels.get(s.level as usize))
                    .map(|l| {
                        (0..l.module_count())
                            .map(|j| (l.module_name(j).to_string(), 0))
                            .collect()
                    })
                    .unwrap_or_default()
            });
        if let Some(c) = counts.get_mut(s.module as usize) {
            c.1 += 1;
        }
    }
}

/// p50, p99 and max of the controller's decision round trips, microseconds.
fn latency_summary(latency_ns: &[u64]) -> Option<(f64, f64, f64)> {
    if latency_ns.is_empty() {
        return None;
    }
    let mut h = Histogram::<u64>::new_with_bounds(1, 3_600_000_000_000, 3).expect("bounds");
    for &v in latency_ns {
        h.saturating_record(v);
    }
    let us = |v: u64| v as f64 / 1e3;
    Some((
        us(h.value_at_quantile(0.5)),
        us(h.value_at_quantile(0.99)),
        us(h.max()),
    ))
}

pub fn build(run: &RunDir, logs: &[LogLine]) -> anyhow::Result<ReportData> {
    let m = run.mission();
    let start_us = crate::observe::timeline::start_us(logs);
    let times = crate::observe::timeline::record_times(&run.records, logs, start_us);
    let secs = |t_us: u64| t_us.saturating_sub(start_us) as f64 / 1e6;
    let mut walk = Walk::new(run);
    for (i, r) in run.records.iter().enumerate() {
        walk.record(secs(times[i]), r);
    }
    if let Some(b) = walk.pending_boundary.take() {
        walk.boundaries.push(b);
    }
    let mut oc_note = None;
    if walk.regions_mode {
        match oc_estimates(run, &walk.boundaries) {
            Ok(v) => {
                for (p, oc) in walk.regions.iter_mut().zip(v) {
                    p.oc = Some(oc);
                }
            }
            Err(e) => oc_note = Some(format!("OC estimate not shown: {e:#}")),
        }
    }
    let refreshes = refresh_times(run, logs, start_us);
    let (faults, roles) = faults(run, logs, start_us);
    let end_us = logs
        .iter()
        .map(|l| l.t_us)
        .chain(times.iter().copied())
        .max()
        .unwrap_or(start_us);
    let sources = [
        DecisionSource::Controller,
        DecisionSource::FallbackLibrary,
        DecisionSource::FallbackConservative,
    ];
    Ok(ReportData {
        title: format!(
            "{} — policy {} — {}",
            run.options.mission_name,
            run.options.policy,
            run.dir.display()
        ),
        state: run.state_line(),
        live: run.live,
        regions_mode: walk.regions_mode,
        resource_names: m.resources.iter().map(|r| r.name.clone()).collect(),
        resource_units: m.resources.iter().map(|r| r.unit.clone()).collect(),
        limits: walk.initial,
        plan_len: m.plan.len(),
        episodes: walk.episodes,
        expected_value: run
            .summary
            .as_ref()
            .and_then(|s| s.get("expected_value"))
            .and_then(|v| v.as_f64()),
        modules: walk.modules,
        position_names: m
            .plan
            .iter()
            .map(|e| m.activities[e.activity].name.clone())
            .collect(),
        latency: latency_summary(&walk.latency_ns),
        latency_ns: walk.latency_ns,
        by_source: sources
            .iter()
            .zip(walk.by_source)
            .map(|(&s, n)| (source_name(s), n))
            .collect(),
        decisions: walk.decisions,
        regions: walk.regions,
        refreshes,
        switches: walk.switches,
        oc_note,
        faults,
        roles,
        duration_s: secs(end_us),
        truncated_bytes: run.truncated_bytes,
    })
}

/// The compiler's estimator (from the run's region store) at each activity start:
/// `V_hat(plan[p..] | budget)`, the value it expects of the rest of the plan, which
/// is what it picks the region by.
fn oc_estimates(
    run: &RunDir,
    boundaries: &[(f64, u64, u32, Vec<usize>, Vec<PlanEntry>)],
) -> anyhow::Result<Vec<f64>> {
    let path = run
        .options
        .store
        .clone()
        .unwrap_or_else(|| rover_compiler::process::region_store_path(&run.dir));
    let store = rover_solver::region::store::RegionStore::load(&path, run.mission())
        .map_err(|e| anyhow::anyhow!("cannot load the region store {}: {e}", path.display()))?;
    Ok(boundaries
        .iter()
        .map(|(_, _, p, budget, plan)| {
            let rest = plan.get(*p as usize..).unwrap_or(&[]);
            let summary = rover_solver::estimator::PlanSummary::new(rest);
            store.estimator.value_to_go(&summary, budget)
        })
        .collect())
}

/// Publication times of the libraries: the compiler's `published library epoch N`
/// log lines, joined with `refreshes.jsonl` for the region.
fn refresh_times(run: &RunDir, logs: &[LogLine], start_us: u64) -> Vec<(f64, u64, u32)> {
    let mut out = Vec::new();
    for l in logs.iter().filter(|l| l.role == "compiler" && l.stamped) {
        let Some(rest) = l.message.split("published library epoch ").nth(1) else {
            continue;
        };
        let Some(epoch) = rest.split(' ').next().and_then(|e| e.parse::<u64>().ok()) else {
            continue;
        };
        let region = run
            .refreshes
            .iter()
            .find(|r| r.epoch == epoch)
            .map_or(0, |r| r.region);
        out.push((l.t_us.saturating_sub(start_us) as f64 / 1e6, epoch, region));
    }
    out
}

/// Deaths, hangs, restarts and recoveries: the supervisor's event log when the run
/// has one, else the start banners of the role logs.
fn faults(run: &RunDir, logs: &[LogLine], start_us: u64) -> (Vec<Fault>, Vec<String>) {
    let mut roles: Vec<String> = crate::observe::logs::log_files(&run.dir)
        .into_iter()
        .map(|(r, _)| r)
        .collect();
    let rel = |t_us: u64| t_us.saturating_sub(start_us) as f64 / 1e6;
    let mut out = Vec::new();
    if !run.events.is_empty() {
        for e in &run.events {
            if !roles.contains(&e.role) {
                roles.push(e.role.clone());
            }
            out.push(Fault {
                t: rel((e.t * 1e6) as u64),
                role: e.role.clone(),
                kind: e.kind.clone(),
                detail: e.detail.clone().unwrap_or_default(),
                recovery_ms: e.recovery_ms,
            });
        }
    } else {
        for l in logs
            .iter()
            .filter(|l| !l.stamped && l.message.starts_with("=== rover supervisor"))
        {
            let first = l.message.contains("(start #1)");
            out.push(Fault {
                t: rel(l.t_us),
                role: l.role.clone(),
                kind: if first { "started" } else { "restarted" }.into(),
                detail: String::new(),
                recovery_ms: None,
            });
        }
    }
    (out, roles)
}

impl ReportData {
    /// Where time `t` falls along the run's activity starts (`RegionPoint::x`): half
    /// a step before the first start at or after it.
    pub fn x_at(&self, t: f64) -> f64 {
        self.regions.iter().take_while(|p| p.t < t).count() as f64 - 0.5
    }

    /// Where a library published at `t` shows: just before the first activity that
    /// ran on it (the executive waits for it at that boundary; the wall times of
    /// journal records are estimates, the epochs are exact), else by its time.
    pub fn refresh_x(&self, t: f64, epoch: u64) -> f64 {
        self.regions
            .iter()
            .find(|p| p.epoch == epoch)
            .map_or_else(|| self.x_at(t), |p| p.x - 0.3)
    }
}
