//! One role of the set: its current process, its heartbeat watch, its restart state.

use std::fs::OpenOptions;
use std::io::Write;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use rover_model::heartbeat::Beat;

use super::policy::Budget;
use super::{sys, DeathCause, RoleSpec, HEARTBEAT_ENV, PARENT_ENV, ROLE_ENV, RUN_DIR_ENV};

pub(super) enum SlotState {
    Running(Running),
    /// Dead, restart at `until`.
    Waiting {
        until: Instant,
        after: Duration,
        died_at: Instant,
    },
    GaveUp,
    Stopped,
}

pub(super) struct Running {
    child: Child,
    pid: u32,
    started: Instant,
    hang_killed: bool,
    /// Last heartbeat bytes seen from this pid and when they changed.
    last_beat: Option<Beat>,
    last_change: Instant,
}

pub(super) struct Death {
    pub pid: u32,
    pub status: ExitStatus,
    pub cause: DeathCause,
    pub uptime: Duration,
    /// It beat at least once (reached its main loop).
    pub ready: bool,
}

pub(super) struct Slot {
    pub spec: RoleSpec,
    pub state: SlotState,
    pub budget: Budget,
    pub quick_deaths: u32,
    pub restarts: u64,
    pub stopping: bool,
    /// Death time of the predecessor, until the new process's first heartbeat.
    pub recovering_since: Option<Instant>,
    log: PathBuf,
    heartbeat: PathBuf,
    starts: u64,
    /// How much longer than the set's hang deadline this role may stay silent (its
    /// CPU budget's, fixed for the set's life: `cgroup::hang_scale`).
    pub hang_scale: f64,
}

impl Slot {
    pub fn new(spec: RoleSpec, run_dir: &Path) -> Slot {
        Slot {
            hang_scale: super::cgroup::hang_scale(run_dir, spec.role),
            log: run_dir.join("logs").join(format!("{}.log", spec.role)),
            heartbeat: run_dir.join("heartbeat").join(spec.role),
            spec,
            state: SlotState::Stopped,
            budget: Budget::default(),
            quick_deaths: 0,
            restarts: 0,
            stopping: false,
            recovering_since: None,
            starts: 0,
        }
    }

    pub fn pid(&self) -> Option<u32> {
        match &self.state {
            SlotState::Running(r) => Some(r.pid),
            _ => None,
        }
    }

    /// Spawn the role's process, in group `pgid` (a new group when `None` or when the
    /// group is gone). Returns (pid, the group it is in).
    pub fn spawn(
        &mut self,
        exe: &Path,
        run_dir: &Path,
        pgid: Option<u32>,
    ) -> anyhow::Result<(u32, u32)> {
        self.starts += 1;
        let mut log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("cannot open {}", self.log.display()))?;
        let _ = writeln!(
            log,
            "=== rover supervisor: starting `{} {}` (start #{}) ===",
            self.spec.role,
            self.spec.args.join(" "),
            self.starts
        );
        // A fresh heartbeat file: nothing of a predecessor can be taken for ours.
        let _ = std::fs::remove_file(&self.heartbeat);
        let supervisor = std::process::id();
        let mut tries = vec![pgid.unwrap_or(0)];
        if pgid.is_some() {
            // The group disappears with its last member: then start a new one.
            tries.push(0);
        }
        let mut last_err = None;
        for group in tries {
            let mut cmd = Command::new(exe);
            cmd.arg(self.spec.role)
                .args(&self.spec.args)
                .stdin(Stdio::null())
                .stdout(log.try_clone().context("cannot duplicate the log file")?)
                .stderr(log.try_clone().context("cannot duplicate the log file")?)
                .env(PARENT_ENV, supervisor.to_string())
                .env(HEARTBEAT_ENV, &self.heartbeat)
                .env(ROLE_ENV, self.spec.role)
                .env(RUN_DIR_ENV, run_dir)
                .process_group(group as i32);
            super::cgroup::confine(&mut cmd, run_dir, self.spec.role);
            if super::parent_watch::pdeathsig_wanted() {
                // SAFETY: the closure runs between fork and exec; it only calls prctl
                // and getppid (async-signal-safe) and allocates nothing.
                unsafe {
                    cmd.pre_exec(move || sys::pdeathsig_in_child(supervisor));
                }
            }
            match cmd.spawn() {
                Ok(child) => {
                    let pid = child.id();
                    let now = Instant::now();
                    self.state = SlotState::Running(Running {
                        child,
                        pid,
                        started: now,
                        hang_killed: false,
                        last_beat: None,
                        last_change: now,
                    });
                    tracing::info!(role = self.spec.role, pid, "started");
                    return Ok((pid, if group == 0 { pid } else { group }));
                }
                Err(e) => last_err = Some(e),
            }
        }
        Err(last_err.expect("at least one try"))
            .with_context(|| format!("cannot spawn {} {}", exe.display(), self.spec.role))
    }

    /// Reap the process if it died (not during a requested stop).
    pub fn try_reap(&mut self) -> Option<Death> {
        let SlotState::Running(r) = &mut self.state else {
            return None;
        };
        let status = match r.child.try_wait() {
            Ok(Some(status)) => status,
            Ok(None) => return None,
            Err(e) => {
                tracing::error!(role = self.spec.role, "cannot wait for the process: {e}");
                return None;
            }
        };
        let death = Death {
            pid: r.pid,
            status,
            cause: DeathCause::of(status, r.hang_killed),
            uptime: r.started.elapsed(),
            ready: r.last_beat.is_some(),
        };
        self.recovering_since = None;
        self.state = SlotState::Stopped;
        Some(death)
    }

    /// During `stop` (after its SIGTERM, before any SIGKILL of ours): reap if exited.
    /// `None` while still running; `Some(killed)` once nothing runs any more, with
    /// `killed` true when it was just reaped and had died by an outside SIGKILL.
    pub fn try_reap_stopping(&mut self) -> anyhow::Result<Option<bool>> {
        use std::os::unix::process::ExitStatusExt;
        let SlotState::Running(r) = &mut self.state else {
            return Ok(Some(false));
        };
        match r.child.try_wait() {
            Ok(Some(status)) => {
                let killed = status.signal() == Some(libc::SIGKILL);
                if killed {
                    tracing::warn!(
                        role = self.spec.role,
                        pid = r.pid,
                        "killed (SIGKILL from outside) while stopping"
                    );
                } else {
                    tracing::info!(role = self.spec.role, pid = r.pid, "stopped ({status})");
                }
                self.state = SlotState::Stopped;
                Ok(Some(killed))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(e).with_context(|| format!("cannot wait for {}", self.spec.role)),
        }
    }

    /// Read the heartbeat. `None` when nothing new; `Some((first, since))` when it
    /// advanced, `first` on the process's first beat, with `since = Some(death time
    /// of the predecessor)` on a restarted process's first beat.
    pub fn observe_heartbeat(&mut self, now: Instant) -> Option<(bool, Option<Instant>)> {
        let SlotState::Running(r) = &mut self.state else {
            return None;
        };
        let beat = Beat::read(&self.heartbeat)?;
        if beat.pid != r.pid || Some(beat) == r.last_beat {
            return None;
        }
        let first = r.last_beat.is_none();
        r.last_beat = Some(beat);
        r.last_change = now;
        Some((
            first,
            if first {
                self.recovering_since.take()
            } else {
                None
            },
        ))
    }

    /// `Some((pid, silence))` when silent past the deadline plus any announced quiet
    /// time, or, before its first beat, past `start_deadline` since its start.
    pub fn hung(
        &self,
        now: Instant,
        deadline: Duration,
        start_deadline: Duration,
    ) -> Option<(u32, Duration)> {
        let SlotState::Running(r) = &self.state else {
            return None;
        };
        if r.hang_killed {
            return None;
        }
        let Some(beat) = r.last_beat else {
            let silent = now.saturating_duration_since(r.started);
            return (silent > start_deadline).then_some((r.pid, silent));
        };
        let silent = now.saturating_duration_since(r.last_change);
        let allowed = deadline + Duration::from_millis(beat.quiet_ms as u64);
        (silent > allowed).then_some((r.pid, silent))
    }

    pub fn kill_hung(&mut self) {
        if let SlotState::Running(r) = &mut self.state {
            r.hang_killed = true;
            // Child::kill sends SIGKILL (works on a stopped process too).
            let _ = r.child.kill();
        }
    }

    /// The last lines of the role's log that the role itself wrote (not the
    /// supervisor's start banners), at most `n`, read from its last 8 KiB.
    pub fn log_tail(&self, n: usize) -> Vec<String> {
        use std::io::{Read, Seek, SeekFrom};
        let Ok(mut f) = std::fs::File::open(&self.log) else {
            return Vec::new();
        };
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        let _ = f.seek(SeekFrom::Start(len.saturating_sub(8192)));
        let mut buf = Vec::new();
        let _ = f.take(8192).read_to_end(&mut buf);
        let text = String::from_utf8_lossy(&buf);
        let mut lines: Vec<String> = text
            .lines()
            .skip(usize::from(len > 8192)) // a cut first line
            .filter(|l| !l.trim().is_empty() && !l.starts_with("=== rover supervisor"))
            .map(|l| l.chars().take(400).collect())
            .collect();
        let keep = lines.len().saturating_sub(n);
        lines.drain(..keep);
        lines
    }

    pub fn kill_and_reap(&mut self) {
        if let SlotState::Running(r) = &mut self.state {
            let _ = r.child.kill();
            let _ = r.child.wait();
            self.state = SlotState::Stopped;
        }
    }
}
