//! The supervisor of the process set.
//!
//! [`Supervisor::start`] spawns this same executable once per role
//! (`rover <role> <args..>`), all in one process group, each with its stdout and stderr
//! appended to `run_dir/logs/<role>.log`. [`Supervisor::poll`] never blocks: it reaps
//! dead children, detects hung ones by their heartbeat (`rover_model::heartbeat`) or
//! by a start that never reaches the main loop, and restarts with exponential backoff
//! within a restart budget. A death asks for a pass of the iceoryx2 cleanup of dead
//! processes' leftovers (on a worker thread, never waited for by a restart: see
//! `cleaner`); the restart itself only removes first the services the dead process
//! left in creation (files only). The
//! caller's event loop waits on [`Supervisor::wakeups`] (a child died, a cleanup
//! finished) and until [`Supervisor::next_deadline`], then polls; so no wait of the
//! supervisor is unbounded. [`Supervisor::stop`] ends the set (SIGTERM, grace period,
//! SIGKILL). Children never outlive the supervisor: each gets PR_SET_PDEATHSIG and
//! `ROVER_PARENT_PID` (see [`watch_parent`]).
//!
//! The supervisor must be driven from the thread that created it (the kernel's parent
//! death signal follows the thread that forked a child).

pub mod cgroup;
mod cleaner;
mod iceoryx;
mod parent_watch;
mod policy;
mod slot;
mod sys;

pub mod soak;
pub mod status;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use crossbeam_channel::{Receiver, Sender};

#[allow(unused_imports)]
pub use cleaner::{cleanup_pass, CleanupJob, CleanupReport, CLEANUP_WAIT};
#[allow(unused_imports)]
pub use iceoryx::{
    cleanup_dead_nodes, cleanup_services_of_dead_creators, cleanup_stuck_services,
    cleanup_unfinished_node_dirs, cleanup_unsized_shared_memory, NodeCleanup,
};
#[allow(unused_imports)]
pub use parent_watch::{watch_parent, ORPHAN_EXIT, PARENT_ENV};
#[allow(unused_imports)]
pub use policy::{Budget, RestartPolicy};
pub use signals::{install_signal_handlers, signal_channel};

mod events;
mod signals;

use events::describe;
pub use events::{DeathCause, RoleFailure, RoleSpec, SupervisorEvent, SupervisorStats};
use slot::{Slot, SlotState};

/// Environment variable naming a role's heartbeat file (see `rover_model::heartbeat`).
pub const HEARTBEAT_ENV: &str = rover_model::heartbeat::ENV;
/// Environment variable holding the role's name.
pub const ROLE_ENV: &str = "ROVER_ROLE";
/// Environment variable holding the run directory.
pub const RUN_DIR_ENV: &str = "ROVER_RUN_DIR";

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
    failure: Option<RoleFailure>,
    cleaner: Option<cleaner::Cleaner>,
    wake_rx: Receiver<()>,
    /// Forwards SIGCHLD to `wake_rx` (closed on drop).
    sigchld: Option<signal_hook::iterator::Handle>,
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
        let (wake_tx, wake_rx) = crossbeam_channel::bounded(1);
        let sigchld = forward_sigchld(wake_tx.clone());
        let cleaner = policy
            .clean_dead_nodes
            .then(|| cleaner::Cleaner::new(cleanup_job(&policy), wake_tx));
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
            failure: None,
            cleaner,
            wake_rx,
            sigchld,
        };
        // Leftovers of a set that died before us (a killed supervisor, a crash).
        sup.clean_bounded();
        for i in 0..sup.slots.len() {
            let role = sup.slots[i].spec.role;
            if let Err(e) = sup.spawn_slot(i) {
                sup.kill_all();
                return Err(e).with_context(|| format!("cannot start the {role} process"));
            }
        }
        Ok(sup)
    }

    /// Reap, detect hangs, collect cleanups, restart. Never blocks; call it when
    /// [`Supervisor::wakeups`] has a message or at [`Supervisor::next_deadline`]
    /// (or simply every 10-50 ms).
    pub fn poll(&mut self) -> Vec<SupervisorEvent> {
        let mut events = Vec::new();
        let now = Instant::now();
        self.reap(now, &mut events);
        if now.duration_since(self.last_heartbeat_check) >= HEARTBEAT_CHECK_EVERY {
            self.last_heartbeat_check = now;
            self.check_heartbeats(now, &mut events);
        }
        self.collect_cleanup(now);
        self.restart_due(&mut events);
        events
    }

    /// A message whenever something may need [`Supervisor::poll`] before
    /// [`Supervisor::next_deadline`]: a child died (SIGCHLD), a cleanup finished.
    pub fn wakeups(&self) -> &Receiver<()> {
        &self.wake_rx
    }

    /// The latest time the next [`Supervisor::poll`] should run: the next heartbeat
    /// check, restart or cleanup bound.
    pub fn next_deadline(&self) -> Instant {
        let mut next = self.last_heartbeat_check + HEARTBEAT_CHECK_EVERY;
        for slot in &self.slots {
            if let SlotState::Waiting { until, .. } = slot.state {
                next = next.min(until);
            }
        }
        if let Some(t) = self.cleaner.as_ref().and_then(|c| c.next_due()) {
            next = next.min(t);
        }
        next
    }

    /// Why the supervisor gave up, once it did.
    pub fn failure(&self) -> Option<&RoleFailure> {
        self.failure.as_ref()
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
    #[cfg_attr(not(test_hooks), allow(dead_code))] // read by the test roles' supervisor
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
            self.clean_bounded();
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
        self.clean_bounded();
        Ok(self.stats.clone())
    }

    /// A cleanup pass, waited for at most [`CLEANUP_WAIT`] (start and stop).
    fn clean_bounded(&mut self) {
        let Some(c) = self.cleaner.as_mut() else {
            return;
        };
        match c.run_bounded(CLEANUP_WAIT) {
            Some(r) => self.account(&r),
            None => {
                self.stats.cleanups_not_waited_for += 1;
                tracing::warn!(
                    "the iceoryx2 cleanup did not finish within {CLEANUP_WAIT:?}; going on without it"
                );
            }
        }
    }

    fn account(&mut self, r: &CleanupReport) {
        tracing::debug!(
            took_ms = r.took.as_secs_f64() * 1e3,
            nodes = r.nodes_removed,
            stuck = r.stuck_services_removed,
            "iceoryx2 cleanup pass done"
        );
        self.stats.cleanup_passes += 1;
        self.stats.nodes_cleaned += r.nodes_removed;
        self.stats.unfinished_nodes_removed += r.unfinished_nodes_removed;
        self.stats.stuck_services_removed += r.stuck_services_removed;
        self.stats.unsized_shm_removed += r.unsized_shm_removed;
    }

    fn collect_cleanup(&mut self, now: Instant) {
        if let Some(r) = self.cleaner.as_mut().and_then(|c| c.poll(now)) {
            self.account(&r);
        }
    }

    fn give_up(
        &mut self,
        i: usize,
        reason: String,
        last: String,
        events: &mut Vec<SupervisorEvent>,
    ) {
        let slot = &mut self.slots[i];
        let role = slot.spec.role;
        let failures = slot.budget.used();
        slot.state = SlotState::GaveUp;
        let failure = RoleFailure {
            role,
            reason,
            last,
            log_tail: slot.log_tail(12),
        };
        tracing::error!(role, "giving up: {}", failure.message());
        self.gave_up = true;
        if self.failure.is_none() {
            self.failure = Some(failure);
        }
        events.push(SupervisorEvent::GaveUp {
            role,
            failures,
            window: self.policy.window,
        });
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
            // Its leftovers, on the cleaner's thread, while its restart goes ahead.
            if let Some(c) = self.cleaner.as_mut() {
                c.request();
            }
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
            // A life that never reached its main loop made no progress, however long
            // it lasted (an outside kill says nothing either way).
            let failed_start = !death.ready && death.cause != DeathCause::Killed;
            let in_window = !counted || slot.budget.charge(now, &self.policy);
            let starts_ok = !failed_start || slot.budget.charge_failed_start(&self.policy);
            if failed_start {
                self.stats.failed_starts += 1;
            }
            if !in_window || !starts_ok {
                let reason = if !starts_ok {
                    format!(
                        "{} starts in a row died before reaching its main loop",
                        slot.budget.failed_starts()
                    )
                } else {
                    format!(
                        "{} failures within {:?}",
                        slot.budget.used(),
                        self.policy.window
                    )
                };
                let last = describe(death.cause, death.uptime);
                self.give_up(i, reason, last, events);
                continue;
            }
            // An outside SIGKILL says nothing about the role, so it neither grows nor
            // resets the backoff: under a kill storm (a kill every 30-100 ms) lives
            // are short through no fault of the role's, and a backoff doubled by each
            // kill reached 640 ms to 1 s per restart and tripled the storm's runs.
            slot.quick_deaths = if death.cause == DeathCause::Killed {
                slot.quick_deaths.max(1)
            } else if death.uptime < self.policy.stable_after || !death.ready {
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
        let start_deadline = self.policy.start_deadline;
        for slot in &mut self.slots {
            if let Some((first, since)) = slot.observe_heartbeat(now) {
                if first {
                    slot.budget.started();
                }
                if let Some(died_at) = since {
                    self.stats
                        .recovery_times
                        .push(now.saturating_duration_since(died_at));
                }
            }
            let Some(deadline) = deadline else { continue };
            let (deadline, start_deadline) = (
                deadline.mul_f64(slot.hang_scale),
                start_deadline.mul_f64(slot.hang_scale),
            );
            if let Some((pid, silent_for)) = slot.hung(now, deadline, start_deadline) {
                tracing::warn!(
                    role = slot.spec.role,
                    pid,
                    "no heartbeat for {silent_for:?} (deadline {deadline:?}, {start_deadline:?} after a start): killing the hung process"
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
        // A service the dead process was creating blocks every later open of it
        // (`HangsInCreation`), its new incarnation's included: those go first, here
        // (files only, and nothing to do unless a service is in creation). The rest
        // of its leftovers (its ports, its node) does not hold up the restart: the
        // pass asked for at its death removes them on the cleaner's thread, and a
        // role opening a service removes that service's dead nodes itself. A
        // restart that waited for the whole pass (p50 162 ms under a kill storm)
        // left the set stalled for the whole storm.
        if let Some(c) = self.cleaner.as_mut() {
            self.stats.stuck_services_removed += c.remove_stuck_services();
        }
        let now = Instant::now();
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
                    events.push(SupervisorEvent::SpawnFailed {
                        role,
                        error: error.clone(),
                    });
                    let slot = &mut self.slots[i];
                    if !slot.budget.charge(now, &self.policy) {
                        let reason = format!(
                            "{} failures within {:?}",
                            slot.budget.used(),
                            self.policy.window
                        );
                        self.give_up(i, reason, format!("cannot be started: {error}"), events);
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
        if let Some(h) = self.sigchld.take() {
            h.close();
        }
    }
}

/// The cleanup the policy asks for.
fn cleanup_job(policy: &RestartPolicy) -> CleanupJob {
    let config = policy
        .iceoryx_config
        .clone()
        .or_else(|| rover_transport::ipc_config().ok().cloned())
        .unwrap_or_else(|| iceoryx2::config::Config::global_config().clone());
    let min_age = config
        .global
        .creation_timeout
        .max(Duration::from_millis(500));
    CleanupJob {
        config,
        service_prefix: policy.service_prefix.clone(),
        min_age,
    }
}

/// A thread turning SIGCHLD into a message on `wake` (coalesced), so that a death is
/// handled as soon as it happens rather than at the next deadline.
fn forward_sigchld(wake: Sender<()>) -> Option<signal_hook::iterator::Handle> {
    let mut signals = match signal_hook::iterator::Signals::new([libc::SIGCHLD]) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!("cannot watch SIGCHLD ({e}); deaths are seen at the next deadline");
            return None;
        }
    };
    let handle = signals.handle();
    let spawned = std::thread::Builder::new()
        .name("sigchld".into())
        .spawn(move || {
            for _ in signals.forever() {
                let _ = wake.try_send(());
            }
        });
    match spawned {
        Ok(_) => Some(handle),
        Err(e) => {
            tracing::warn!("cannot start the SIGCHLD thread ({e})");
            None
        }
    }
}
