//! The set's status, published by `rover up` on the iceoryx2 service
//! `rover/<ns>/status` for `rover top`, and its event log (`events.jsonl`).
//!
//! Everything here runs in the supervisor's process, from its loop, at most every
//! [`PUBLISH_EVERY`]: per role the pid, state, restarts and heartbeat age (read from
//! the heartbeat files the supervisor watches anyway); where the executive is (its
//! progress messages, which `rover up` receives anyway); decisions, fallbacks and
//! decision latency, from the journal's new records (read incrementally). Nothing of
//! it touches the decision path: the roles publish nothing more than before. The
//! iceoryx2 side (node, publisher) lives on a thread of its own, so the supervisor's
//! loop never waits on iceoryx2 for it: the loop hands it each status over a channel.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;
use rover_executive::record::{DecisionSource, Record};
use rover_model::heartbeat::Beat;
use rover_model::mission::MAX_RESOURCES;
use rover_transport::msg::Progress;
use rover_transport::{create_node, Namespace, Role, Sender, Topic};

use super::{DeathCause, Supervisor, SupervisorEvent, SupervisorStats};
use crate::observe::events::{now_unix, Event, EventLog};
use crate::observe::tail::JournalTail;

/// The status topic (history 1: a late `rover top` gets the last status at once).
pub const STATUS: Topic = Topic {
    name: "status",
    history: 1,
    buffer: 2,
};
pub const STATUS_VERSION: u32 = 1;
pub const MAX_ROLES: usize = 4;
/// How often the status is published.
pub const PUBLISH_EVERY: Duration = Duration::from_millis(200);
/// `heartbeat_age_ms` of a process that has not beaten yet.
pub const NO_HEARTBEAT: u64 = u64::MAX;
/// `region` when no library is known.
pub const NO_REGION: u32 = u32::MAX;

#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoleState {
    Running = 0,
    /// Dead, its restart pending.
    Down = 1,
    /// Killed for a stale heartbeat, its restart pending.
    Hung = 2,
    /// Out of restart budget.
    GaveUp = 3,
    Stopped = 4,
}

impl RoleState {
    pub fn name(v: u32) -> &'static str {
        match v {
            0 => "running",
            1 => "down",
            2 => "hung",
            3 => "gave_up",
            4 => "stopped",
            _ => "unknown",
        }
    }
}

#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetState {
    Starting = 0,
    Running = 1,
    Done = 2,
    Stopped = 3,
}

impl SetState {
    pub fn name(v: u32) -> &'static str {
        match v {
            0 => "starting",
            1 => "running",
            2 => "done",
            3 => "stopped",
            _ => "unknown",
        }
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("rover.RoleStatus.v1")]
pub struct RoleStatus {
    pub name: [u8; 16],
    pub pid: u32,
    pub state: u32,
    pub restarts: u64,
    pub heartbeat_age_ms: u64,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rover.SetStatus.v1")]
pub struct SetStatus {
    pub version: u32,
    pub state: u32,
    pub supervisor_pid: u32,
    pub n_roles: u32,
    /// Wall time of this status, ms since the Unix epoch.
    pub updated_ms: u64,
    pub ns: [u8; 112],
    pub run_dir: [u8; 400],
    pub roles: [RoleStatus; MAX_ROLES],
    pub episode: u64,
    pub episodes_done: u64,
    pub runs: u64,
    /// Plan position of the next activity.
    pub position: u32,
    pub plan_len: u32,
    pub n_resources: u32,
    /// Region of the library in force (`NO_REGION`: none known).
    pub region: u32,
    pub resources: [u64; MAX_RESOURCES],
    pub resource_names: [[u8; 16]; MAX_RESOURCES],
    /// Library epoch of the last decision.
    pub epoch: u64,
    pub decisions: u64,
    pub fallbacks: u64,
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub latency_max_ns: u64,
    pub kills: u64,
    pub hangs: u64,
    pub restarts: u64,
}

/// `s` into a fixed, zero-padded field (cut at a char boundary).
pub fn put_str<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut n = s.len().min(N);
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    out[..n].copy_from_slice(&s.as_bytes()[..n]);
    out
}

pub fn get_str(b: &[u8]) -> String {
    let n = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..n]).into_owned()
}

struct RoleWatch {
    state: RoleState,
    beat: Option<(Beat, Instant)>,
    /// Set on a death, taken by the new process's first heartbeat.
    died_at: Option<Instant>,
}

/// Publishes [`SetStatus`] and writes `events.jsonl`, for one set.
pub struct StatusPublisher {
    /// To the publishing thread (`None` once it is gone).
    sender: Option<std::sync::mpsc::SyncSender<SetStatus>>,
    events: EventLog,
    run_dir: PathBuf,
    ns: String,
    roles: Vec<(&'static str, RoleWatch)>,
    names: Vec<String>,
    progress: Option<Progress>,
    done: bool,
    journal: JournalTail,
    epoch: u64,
    decisions: u64,
    fallbacks: u64,
    latency: Histogram<u64>,
    region_of: HashMap<u64, u32>,
    refreshes_read: usize,
    last: Option<Instant>,
}

impl StatusPublisher {
    /// The status of the set of namespace `ns_name`. A status service that cannot be
    /// opened is logged and left out (the set runs without `rover top`); the event
    /// log is still written.
    pub fn new(
        ns_name: &str,
        run_dir: &Path,
        sup: &Supervisor,
        resource_names: Vec<String>,
    ) -> StatusPublisher {
        let sender = spawn_publisher(ns_name);
        let mut events = EventLog::open(run_dir);
        let pids = sup.pids();
        let t = now_unix();
        for (role, pid) in &pids {
            events.push(&Event {
                t,
                kind: "started".into(),
                role: role.to_string(),
                pid: Some(*pid),
                detail: None,
                recovery_ms: None,
            });
        }
        StatusPublisher {
            sender,
            events,
            run_dir: run_dir.to_path_buf(),
            ns: ns_name.to_string(),
            roles: sup
                .restarts_by_role()
                .into_iter()
                .map(|(r, _)| {
                    (
                        r,
                        RoleWatch {
                            state: RoleState::Running,
                            beat: None,
                            died_at: None,
                        },
                    )
                })
                .collect(),
            names: resource_names,
            progress: None,
            done: false,
            journal: JournalTail::new(run_dir.join(rover_executive::JOURNAL)),
            epoch: 0,
            decisions: 0,
            fallbacks: 0,
            latency: Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("static bounds"),
            region_of: HashMap::new(),
            refreshes_read: 0,
            last: None,
        }
    }

    fn watch(&mut self, role: &str) -> Option<&mut RoleWatch> {
        self.roles
            .iter_mut()
            .find(|(r, _)| *r == role)
            .map(|(_, w)| w)
    }

    /// What the supervisor's poll reported: into the event log and the role states.
    pub fn events(&mut self, evs: &[SupervisorEvent]) {
        let now = Instant::now();
        for ev in evs {
            let (kind, role, pid, detail) = match ev {
                SupervisorEvent::Exited {
                    role, pid, cause, ..
                } => {
                    if let Some(w) = self.watch(role) {
                        w.state = if *cause == DeathCause::Hung {
                            RoleState::Hung
                        } else {
                            RoleState::Down
                        };
                        w.died_at = Some(now);
                        w.beat = None;
                    }
                    let d = match cause {
                        DeathCause::Killed => "killed".to_string(),
                        DeathCause::Hung => "hung".to_string(),
                        DeathCause::Signaled(s) => format!("signal {s}"),
                        DeathCause::Exited(c) => format!("exit {c}"),
                    };
                    ("died", *role, Some(*pid), Some(d))
                }
                SupervisorEvent::HangDetected {
                    role,
                    pid,
                    silent_for,
                } => (
                    "hung",
                    *role,
                    Some(*pid),
                    Some(format!("no heartbeat for {} ms", silent_for.as_millis())),
                ),
                SupervisorEvent::Restarted {
                    role,
                    pid,
                    attempt,
                    after,
                } => {
                    if let Some(w) = self.watch(role) {
                        w.state = RoleState::Running;
                    }
                    (
                        "restarted",
                        *role,
                        Some(*pid),
                        Some(format!("attempt {attempt}, after {} ms", after.as_millis())),
                    )
                }
                SupervisorEvent::SpawnFailed { role, error } => {
                    ("spawn_failed", *role, None, Some(error.clone()))
                }
                SupervisorEvent::GaveUp { role, failures, .. } => {
                    if let Some(w) = self.watch(role) {
                        w.state = RoleState::GaveUp;
                    }
                    ("gave_up", *role, None, Some(format!("{failures} failures")))
                }
            };
            self.events.push(&Event {
                t: now_unix(),
                kind: kind.into(),
                role: role.into(),
                pid,
                detail,
                recovery_ms: None,
            });
        }
    }

    /// A progress message `rover up` accepted.
    pub fn progress(&mut self, p: &Progress) {
        self.progress = Some(*p);
    }

    /// Publish if [`PUBLISH_EVERY`] has passed. Cheap otherwise.
    pub fn tick(&mut self, sup: &Supervisor) {
        let now = Instant::now();
        if self
            .last
            .is_some_and(|l| now.duration_since(l) < PUBLISH_EVERY)
        {
            return;
        }
        self.last = Some(now);
        self.read_heartbeats(sup, now);
        self.read_journal();
        self.read_refreshes();
        let st = self.status(sup, now, None);
        self.send(&st);
    }

    /// The set stopped: last status, with every role stopped.
    pub fn stopped(&mut self, restarts_by_role: &[(&'static str, u64)], stats: &SupervisorStats) {
        self.done = true;
        self.read_journal();
        for (_, w) in &mut self.roles {
            if w.state != RoleState::GaveUp {
                w.state = RoleState::Stopped;
            }
        }
        let mut st = self.status_with(Instant::now(), &[], stats, Some(SetState::Stopped));
        for r in st.roles.iter_mut() {
            if let Some((_, n)) = restarts_by_role
                .iter()
                .find(|(x, _)| *x == get_str(&r.name))
            {
                r.restarts = *n;
            }
        }
        self.send(&st);
    }

    fn send(&mut self, st: &SetStatus) {
        let Some(s) = &self.sender else { return };
        match s.try_send(*st) {
            // Full: the thread is behind; the next status replaces this one anyway.
            Ok(()) | Err(std::sync::mpsc::TrySendError::Full(_)) => {}
            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => self.sender = None,
        }
    }

    fn read_heartbeats(&mut self, sup: &Supervisor, now: Instant) {
        let pids = sup.pids();
        let mut recovered = Vec::new();
        for (role, w) in &mut self.roles {
            let Some(pid) = pids.iter().find(|(r, _)| r == role).map(|(_, p)| *p) else {
                continue;
            };
            let Some(b) = Beat::read(&self.run_dir.join("heartbeat").join(*role)) else {
                continue;
            };
            if b.pid != pid {
                continue;
            }
            match w.beat {
                Some((old, _)) if old == b => {}
                _ => {
                    if w.beat.is_none() {
                        if let Some(d) = w.died_at.take() {
                            recovered.push((*role, pid, now.duration_since(d)));
                        }
                    }
                    w.beat = Some((b, now));
                }
            }
        }
        for (role, pid, d) in recovered {
            self.events.push(&Event {
                t: now_unix(),
                kind: "recovered".into(),
                role: role.into(),
                pid: Some(pid),
                detail: Some("first heartbeat of the new process".into()),
                recovery_ms: Some(d.as_secs_f64() * 1e3),
            });
        }
    }

    fn read_journal(&mut self) {
        let polled = self.journal.poll();
        if polled.restarted {
            self.decisions = 0;
            self.fallbacks = 0;
            self.latency.reset();
        }
        for r in &polled.records {
            let s = match r {
                Record::Step(s) => s,
                Record::Ext(e) => match e.step() {
                    Some(x) => &x.step,
                    None => continue,
                },
                _ => continue,
            };
            self.decisions += 1;
            if s.source != DecisionSource::Controller {
                self.fallbacks += 1;
            } else if s.decision_ns > 0 {
                self.latency.saturating_record(s.decision_ns);
            }
            if s.epoch != 0 {
                self.epoch = s.epoch;
            }
        }
    }

    /// New lines of `refreshes.jsonl`: the region of each library epoch.
    fn read_refreshes(&mut self) {
        let Ok(text) = std::fs::read_to_string(self.run_dir.join("refreshes.jsonl")) else {
            return;
        };
        for line in text.lines().skip(self.refreshes_read) {
            if !line.ends_with('}') {
                break; // being written
            }
            self.refreshes_read += 1;
            if let Ok(r) = serde_json::from_str::<crate::observe::run_dir::Refresh>(line) {
                self.region_of.insert(r.epoch, r.region);
            }
        }
    }

    fn status(&self, sup: &Supervisor, now: Instant, state: Option<SetState>) -> SetStatus {
        let pids = sup.pids();
        let mut st = self.status_with(now, &pids, sup.stats(), state);
        for (i, (role, n)) in sup
            .restarts_by_role()
            .into_iter()
            .enumerate()
            .take(MAX_ROLES)
        {
            if get_str(&st.roles[i].name) == role {
                st.roles[i].restarts = n;
            }
        }
        st
    }

    fn status_with(
        &self,
        now: Instant,
        pids: &[(&'static str, u32)],
        stats: &SupervisorStats,
        state: Option<SetState>,
    ) -> SetStatus {
        let empty = RoleStatus {
            name: [0; 16],
            pid: 0,
            state: RoleState::Stopped as u32,
            restarts: 0,
            heartbeat_age_ms: NO_HEARTBEAT,
        };
        let mut roles = [empty; MAX_ROLES];
        for (i, (role, w)) in self.roles.iter().enumerate().take(MAX_ROLES) {
            roles[i] = RoleStatus {
                name: put_str(role),
                pid: pids.iter().find(|(r, _)| r == role).map_or(0, |(_, p)| *p),
                state: w.state as u32,
                restarts: 0,
                heartbeat_age_ms: w.beat.map_or(NO_HEARTBEAT, |(_, t)| {
                    now.duration_since(t).as_millis() as u64
                }),
            };
        }
        let p = self.progress.as_ref();
        let run_state = p.and_then(|p| p.run_state());
        let state = state.unwrap_or(match run_state {
            None | Some(rover_transport::msg::RunState::Starting) => SetState::Starting,
            Some(rover_transport::msg::RunState::Running) => SetState::Running,
            Some(rover_transport::msg::RunState::Done) => SetState::Done,
        });
        let q = |v: f64| {
            if self.latency.is_empty() {
                0
            } else {
                self.latency.value_at_quantile(v)
            }
        };
        let mut names = [[0u8; 16]; MAX_RESOURCES];
        for (i, n) in self.names.iter().enumerate().take(MAX_RESOURCES) {
            names[i] = put_str(n);
        }
        SetStatus {
            version: STATUS_VERSION,
            state: state as u32,
            supervisor_pid: std::process::id(),
            n_roles: self.roles.len().min(MAX_ROLES) as u32,
            updated_ms: (now_unix() * 1e3) as u64,
            ns: put_str(&self.ns),
            run_dir: put_str(&self.run_dir.display().to_string()),
            roles,
            episode: p.map_or(0, |p| p.episode),
            episodes_done: p.map_or(0, |p| p.episodes_done),
            runs: p.map_or(0, |p| p.runs),
            position: p.map_or(0, |p| p.plan_position),
            plan_len: p.map_or(0, |p| p.plan.len),
            n_resources: p.map_or(self.names.len().min(MAX_RESOURCES) as u32, |p| {
                p.n_resources
            }),
            region: self
                .region_of
                .get(&self.epoch)
                .copied()
                .unwrap_or(NO_REGION),
            resources: p.map_or([0; MAX_RESOURCES], |p| p.resources),
            resource_names: names,
            epoch: self.epoch,
            decisions: self.decisions,
            fallbacks: self.fallbacks,
            latency_p50_ns: q(0.5),
            latency_p99_ns: q(0.99),
            latency_max_ns: if self.latency.is_empty() {
                0
            } else {
                self.latency.max()
            },
            kills: stats.kills,
            hangs: stats.hangs,
            restarts: stats.restarts,
        }
    }
}

/// The thread that owns the status service's node and publisher: it publishes what the
/// channel brings, and ends when the [`StatusPublisher`] is dropped.
fn spawn_publisher(ns_name: &str) -> Option<std::sync::mpsc::SyncSender<SetStatus>> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<SetStatus>(2);
    let ns_name = ns_name.to_string();
    let spawned = std::thread::Builder::new()
        .name("status".into())
        .spawn(move || {
            let open = || -> anyhow::Result<_> {
                let ns = Namespace::new(&ns_name)?;
                let node = create_node(Role::Monitor)?;
                let sender = Sender::<SetStatus>::open(&node, &ns, STATUS, &[])?;
                Ok((node, sender))
            };
            let (_node, sender) = match open() {
                Ok(x) => x,
                Err(e) => {
                    tracing::warn!("rover top will not see this set: status service: {e:#}");
                    return;
                }
            };
            while let Ok(st) = rx.recv() {
                if let Err(e) = sender.update_connections().and_then(|()| sender.send(&st)) {
                    tracing::warn!("cannot publish the set's status (rover top): {e}");
                    return;
                }
            }
        });
    match spawned {
        Ok(_) => Some(tx),
        Err(e) => {
            tracing::warn!("rover top will not see this set: cannot start its thread: {e}");
            None
        }
    }
}
