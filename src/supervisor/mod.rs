//! The supervisor of the process set (DESIGN section 5, issue 6).
//!
//! [`Supervisor::start`] spawns this same executable once per role
//! (`rover <role> <args..>`), all in one process group, each with its stdout and stderr
//! appended to `run_dir/logs/<role>.log`. The caller's loop calls [`Supervisor::poll`]
//! (every 10-50 ms): it reaps dead children, detects hung ones by their heartbeat
//! (`rover_model::heartbeat`), cleans the iceoryx2 resources of dead nodes and restarts
//! with exponential backoff within a restart budget. [`Supervisor::stop`] ends the set
//! (SIGTERM, grace period, SIGKILL). Children never outlive the supervisor: each gets
//! PR_SET_PDEATHSIG and `ROVER_PARENT_PID` (see [`watch_parent`]).
//!
//! The supervisor must be driven from the thread that created it (the kernel's parent
//! death signal follows the thread that forked a child).

mod iceoryx;
mod inject;
mod parent_watch;
mod policy;
mod slot;
mod sys;

pub mod soak;
pub mod status;
pub mod test_roles;

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use anyhow::Context;

#[allow(unused_imports)]
pub use iceoryx::{
    cleanup_dead_nodes, cleanup_stuck_services, cleanup_unsized_shared_memory, NodeCleanup,
};
#[allow(unused_imports)]
pub use parent_watch::{watch_parent, ORPHAN_EXIT, PARENT_ENV};
#[allow(unused_imports)]
pub use policy::{Budget, RestartPolicy};
pub use signals::install_signal_handlers;

mod signals;

use slot::{Slot, SlotState};

/// Environment variable naming a role's heartbeat file (see `rover_model::heartbeat`).
pub const HEARTBEAT_ENV: &str = rover_model::heartbeat::ENV;
/// Environment variable holding the role's name.
pub const ROLE_ENV: &str = "ROVER_ROLE";
/// Environment variable holding the run directory.
pub const RUN_DIR_ENV: &str = "ROVER_RUN_DIR";

/// One process of the set: `rover <role> <args..>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RoleSpec {
    pub role: &'static str,
    pub args: Vec<String>,
}

impl RoleSpec {
    pub fn new(role: &'static str, args: impl IntoIterator<Item = impl Into<String>>) -> RoleSpec {
        RoleSpec {
            role,
            args: args.into_iter().map(Into::into).collect(),
        }
    }
}

/// Why a child died.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeathCause {
    /// SIGKILL from outside the supervisor (fault injection, OOM killer, operator).
    Killed,
    /// SIGKILLed by the supervisor because its heartbeat went stale.
    Hung,
    /// Ended by another signal (SIGSEGV, SIGABRT, a SIGTERM not asked for, ...).
    Signaled(i32),
    /// Exited by itself (any status, 0 included: the set never ends on its own).
    Exited(i32),
}

impl DeathCause {
    fn of(status: ExitStatus, hang_killed: bool) -> DeathCause {
        use std::os::unix::process::ExitStatusExt;
        if hang_killed {
            return DeathCause::Hung;
        }
        match (status.code(), status.signal()) {
            (Some(code), _) => DeathCause::Exited(code),
            (None, Some(libc::SIGKILL)) => DeathCause::Killed,
            (None, Some(sig)) => DeathCause::Signaled(sig),
            (None, None) => DeathCause::Signaled(0),
        }
    }
}

/// What [`Supervisor::poll`] saw and did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SupervisorEvent {
    /// A child died (anything but a requested stop).
    Exited {
        role: &'static str,
        pid: u32,
        status: ExitStatus,
        cause: DeathCause,
        uptime: Duration,
    },
    /// A child's heartbeat went stale; it was SIGKILLed (an `Exited` follows).
    HangDetected {
        role: &'static str,
        pid: u32,
        silent_for: Duration,
    },
    /// A dead role was started again, `after` its backoff; `attempt` counts quick
    /// deaths in a row (1 after a stable run).
    Restarted {
        role: &'static str,
        pid: u32,
        attempt: u32,
        after: Duration,
    },
    /// Spawning a role failed (retried with backoff, charged to the budget).
    SpawnFailed { role: &'static str, error: String },
    /// The role exhausted its restart budget; it stays down. Fatal for the set.
    GaveUp {
        role: &'static str,
        failures: usize,
        window: Duration,
    },
}

/// Counters of a supervisor's life.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SupervisorStats {
    pub restarts: u64,
    /// Deaths by an outside SIGKILL.
    pub kills: u64,
    /// Deaths by hang detection.
    pub hangs: u64,
    /// Other deaths (crash signals, exits).
    pub crashes: u64,
    pub spawn_failures: u64,
    /// Dead iceoryx2 nodes cleaned.
    pub nodes_cleaned: u64,
    /// Services of the set left stuck in creation by a killed process, removed.
    pub stuck_services_removed: u64,
    /// iceoryx2 shared memory objects left unsized by a killed creator, removed.
    pub unsized_shm_removed: u64,
    /// For each restart: from the death being seen to the new process's first
    /// heartbeat (its main loop running again).
    pub recovery_times: Vec<Duration>,
    /// Deaths not followed by a restart because the set was being stopped: the
    /// process died (and was counted in `kills`/`hangs`/`crashes`) but its restart
    /// was still in its backoff, or its death was only seen by `stop`.
    pub not_restarted: u64,
    /// Children ended by an outside SIGKILL while `stop` was waiting for them to
    /// exit after its SIGTERM (not counted in `kills`: the set was ending anyway).
    pub killed_while_stopping: u64,
}

/// The running process set.
pub struct Supervisor {
    run_dir: PathBuf,
    exe: PathBuf,
    policy: RestartPolicy,
    slots: Vec<Slot>,
    /// The set's process group (the pid of its first member).
    pgid: Option<u32>,
    stats: SupervisorStats,
    last_heartbeat_check: Instant,
    gave_up: bool,
}

/// How often `poll` reads the heartbeat files.
const HEARTBEAT_CHECK_EVERY: Duration = Duration::from_millis(25);

impl Supervisor {
    /// Start every role of `roles` (this executable, `<role> <args..>`).
    pub fn start(
        run_dir: &Path,
        roles: Vec<RoleSpec>,
        policy: RestartPolicy,
    ) -> anyhow::Result<Supervisor> {
        let exe = std::env::current_exe().context("cannot find the rover executable")?;
        Supervisor::start_exe(&exe, run_dir, roles, policy)
    }

    /// Like [`Supervisor::start`] with another executable (tests).
    pub fn start_exe(
        exe: &Path,
        run_dir: &Path,
        roles: Vec<RoleSpec>,
        policy: RestartPolicy,
    ) -> anyhow::Result<Supervisor> {
        for sub in ["logs", "heartbeat"] {
            let d = run_dir.join(sub);
            std::fs::create_dir_all(&d)
                .with_context(|| format!("cannot create {}", d.display()))?;
        }
        let mut sup = Supervisor {
            run_dir: run_dir.to_path_buf(),
            exe: exe.to_path_buf(),
            slots: roles
                .into_iter()
                .map(|spec| Slot::new(spec, run_dir))
                .collect(),
            policy,
            pgid: None,
            stats: SupervisorStats::default(),
            last_heartbeat_check: Instant::now(),
            gave_up: false,
        };
        // Leftovers of a set that died before us (a killed supervisor, a crash).
        sup.clean_nodes();
        for i in 0..sup.slots.len() {
            let role = sup.slots[i].spec.role;
            if let Err(e) = sup.spawn_slot(i) {
                sup.kill_all();
                return Err(e).with_context(|| format!("cannot start the {role} process"));
            }
        }
        Ok(sup)
    }

    /// Reap, detect hangs, restart. Cheap; call it every 10-50 ms.
    pub fn poll(&mut self) -> Vec<SupervisorEvent> {
        let mut events = Vec::new();
        let now = Instant::now();
        self.reap(now, &mut events);
        if now.duration_since(self.last_heartbeat_check) >= HEARTBEAT_CHECK_EVERY {
            self.last_heartbeat_check = now;
            self.check_heartbeats(now, &mut events);
        }
        self.restart_due(&mut events);
        events
    }

    /// Total restarts so far.
    #[allow(dead_code)]
    pub fn restarts(&self) -> u64 {
        self.stats.restarts
    }

    /// Restarts of each role.
    pub fn restarts_by_role(&self) -> Vec<(&'static str, u64)> {
        self.slots
            .iter()
            .map(|s| (s.spec.role, s.restarts))
            .collect()
    }

    /// All counters.
    pub fn stats(&self) -> &SupervisorStats {
        &self.stats
    }

    /// Pids of the running children.
    pub fn pids(&self) -> Vec<(&'static str, u32)> {
        self.slots
            .iter()
            .filter_map(|s| s.pid().map(|p| (s.spec.role, p)))
            .collect()
    }

    /// True once a role exhausted its budget (the set cannot go on).
    pub fn gave_up(&self) -> bool {
        self.gave_up
    }

    /// The run directory.
    #[allow(dead_code)]
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    /// The log file of a role.
    #[allow(dead_code)]
    pub fn log_path(&self, role: &str) -> PathBuf {
        self.run_dir.join("logs").join(format!("{role}.log"))
    }

    /// Stop the set: SIGTERM to every child, wait up to `grace`, SIGKILL the
    /// stragglers, reap everything, clean their iceoryx2 resources. Returns the final
    /// counters (deaths seen only now are counted, see
    /// [`SupervisorStats::not_restarted`]).
    pub fn stop(mut self, grace: Duration) -> anyhow::Result<SupervisorStats> {
        // Deaths since the last poll: count them like `poll` would, but restart none.
        let mut events = Vec::new();
        self.reap(Instant::now(), &mut events);
        for slot in &mut self.slots {
            slot.stopping = true;
            if let SlotState::Waiting { .. } = slot.state {
                slot.state = SlotState::Stopped;
                self.stats.not_restarted += 1;
                tracing::info!(role = slot.spec.role, "not restarted: the set is stopping");
            }
        }
        let running: Vec<u32> = self.pids().into_iter().map(|(_, p)| p).collect();
        if running.is_empty() {
            return Ok(self.stats.clone());
        }
        if let Some(g) = self.pgid {
            // SIGCONT first so that a stopped child can act on its SIGTERM.
            let _ = sys::killpg(g, libc::SIGCONT);
            let _ = sys::killpg(g, libc::SIGTERM);
        }
        for &pid in &running {
            let _ = sys::kill(pid, libc::SIGCONT);
            let _ = sys::kill(pid, libc::SIGTERM);
        }
        let deadline = Instant::now() + grace;
        loop {
            let mut left = 0;
            for slot in &mut self.slots {
                match slot.try_reap_stopping()? {
                    Some(true) => self.stats.killed_while_stopping += 1,
                    Some(false) => {}
                    None => left += 1,
                }
            }
            if left == 0 || Instant::now() >= deadline {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let stragglers: Vec<&'static str> = self
            .slots
            .iter()
            .filter(|s| s.pid().is_some())
            .map(|s| s.spec.role)
            .collect();
        if !stragglers.is_empty() {
            tracing::warn!(
                "still running after the {grace:?} grace period, killing: {}",
                stragglers.join(", ")
            );
        }
        self.kill_all();
        self.clean_nodes();
        Ok(self.stats.clone())
    }

    fn clean_nodes(&mut self) {
        if !self.policy.clean_dead_nodes {
            return;
        }
        let config = self
            .policy
            .iceoryx_config
            .clone()
            .unwrap_or_else(|| iceoryx2::config::Config::global_config().clone());
        let min_age = config
            .global
            .creation_timeout
            .max(Duration::from_millis(500));
        // First: the dead-node cleanup would hang opening one of them.
        self.stats.unsized_shm_removed += cleanup_unsized_shared_memory(&config, min_age);
        let c = cleanup_dead_nodes(&config);
        self.stats.nodes_cleaned += c.removed;
        if let Some(prefix) = &self.policy.service_prefix {
            self.stats.stuck_services_removed += cleanup_stuck_services(&config, prefix, min_age);
        }
    }

    fn spawn_slot(&mut self, i: usize) -> anyhow::Result<u32> {
        let (pid, pgid) = self.slots[i].spawn(&self.exe, &self.run_dir, self.pgid)?;
        self.pgid = Some(pgid);
        Ok(pid)
    }

    fn reap(&mut self, now: Instant, events: &mut Vec<SupervisorEvent>) {
        for i in 0..self.slots.len() {
            let Some(death) = self.slots[i].try_reap() else {
                continue;
            };
            let slot = &mut self.slots[i];
            let role = slot.spec.role;
            let counted = match death.cause {
                DeathCause::Killed => {
                    self.stats.kills += 1;
                    self.policy.budget_counts_kills
                }
                DeathCause::Hung => {
                    self.stats.hangs += 1;
                    true
                }
                DeathCause::Signaled(_) | DeathCause::Exited(_) => {
                    self.stats.crashes += 1;
                    true
                }
            };
            tracing::warn!(
                role,
                pid = death.pid,
                uptime_ms = death.uptime.as_millis() as u64,
                "process died: {:?} ({})",
                death.cause,
                death.status
            );
            events.push(SupervisorEvent::Exited {
                role,
                pid: death.pid,
                status: death.status,
                cause: death.cause,
                uptime: death.uptime,
            });
            if counted && !slot.budget.charge(now, &self.policy) {
                let failures = slot.budget.used();
                tracing::error!(
                    role,
                    "giving up: {failures} failures within {:?}",
                    self.policy.window
                );
                slot.state = SlotState::GaveUp;
                self.gave_up = true;
                events.push(SupervisorEvent::GaveUp {
                    role,
                    failures,
                    window: self.policy.window,
                });
                continue;
            }
            slot.quick_deaths = if death.uptime < self.policy.stable_after {
                slot.quick_deaths.saturating_add(1)
            } else {
                1
            };
            let after = self.policy.backoff(slot.quick_deaths);
            slot.state = SlotState::Waiting {
                until: now + after,
                after,
                died_at: now,
            };
        }
    }

    fn check_heartbeats(&mut self, now: Instant, events: &mut Vec<SupervisorEvent>) {
        let deadline = self.policy.hang_deadline;
        for slot in &mut self.slots {
            if let Some(Some(died_at)) = slot.observe_heartbeat(now) {
                self.stats
                    .recovery_times
                    .push(now.saturating_duration_since(died_at));
            }
            let Some(deadline) = deadline else { continue };
            if let Some((pid, silent_for)) = slot.hung(now, deadline) {
                tracing::warn!(
                    role = slot.spec.role,
                    pid,
                    "no heartbeat for {silent_for:?} (deadline {deadline:?}): killing the hung process"
                );
                slot.kill_hung();
                events.push(SupervisorEvent::HangDetected {
                    role: slot.spec.role,
                    pid,
                    silent_for,
                });
            }
        }
    }

    fn restart_due(&mut self, events: &mut Vec<SupervisorEvent>) {
        let now = Instant::now();
        let due: Vec<usize> = (0..self.slots.len())
            .filter(|&i| matches!(self.slots[i].state, SlotState::Waiting { until, .. } if until <= now))
            .collect();
        if due.is_empty() {
            return;
        }
        self.clean_nodes();
        for i in due {
            let SlotState::Waiting { after, died_at, .. } = self.slots[i].state else {
                continue;
            };
            let role = self.slots[i].spec.role;
            let attempt = self.slots[i].quick_deaths;
            match self.spawn_slot(i) {
                Ok(pid) => {
                    let slot = &mut self.slots[i];
                    slot.restarts += 1;
                    slot.recovering_since = Some(died_at);
                    self.stats.restarts += 1;
                    tracing::info!(
                        role,
                        pid,
                        attempt,
                        "restarted after {after:?} (restart #{} of this role)",
                        slot.restarts
                    );
                    events.push(SupervisorEvent::Restarted {
                        role,
                        pid,
                        attempt,
                        after,
                    });
                }
                Err(e) => {
                    self.stats.spawn_failures += 1;
                    let error = format!("{e:#}");
                    tracing::error!(role, "cannot restart: {error}");
                    events.push(SupervisorEvent::SpawnFailed { role, error });
                    let slot = &mut self.slots[i];
                    if !slot.budget.charge(now, &self.policy) {
                        slot.state = SlotState::GaveUp;
                        self.gave_up = true;
                        events.push(SupervisorEvent::GaveUp {
                            role,
                            failures: slot.budget.used(),
                            window: self.policy.window,
                        });
                    } else {
                        slot.quick_deaths = slot.quick_deaths.saturating_add(1);
                        let after = self.policy.backoff(slot.quick_deaths);
                        slot.state = SlotState::Waiting {
                            until: now + after,
                            after,
                            died_at,
                        };
                    }
                }
            }
        }
    }

    fn kill_all(&mut self) {
        if let Some(g) = self.pgid {
            if self.slots.iter().any(|s| s.pid().is_some()) {
                let _ = sys::killpg(g, libc::SIGKILL);
            }
        }
        for slot in &mut self.slots {
            slot.kill_and_reap();
        }
    }
}

impl Drop for Supervisor {
    /// A supervisor dropped without `stop` (an error path) takes its children along.
    fn drop(&mut self) {
        self.kill_all();
    }
}
