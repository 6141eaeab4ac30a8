//! What the supervisor runs and reports: a role of the set, how a life ended, the
//! events of a run, its statistics and the failure that ended it.

use std::process::ExitStatus;
use std::time::Duration;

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
    pub(super) fn of(status: ExitStatus, hang_killed: bool) -> DeathCause {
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
    /// Services left stuck in creation by a killed process, removed.
    pub stuck_services_removed: u64,
    /// Dead nodes left half-removed (or half-created) by a killed process, removed.
    pub unfinished_nodes_removed: u64,
    /// Cleanup passes finished, and starts or stops of the set that went ahead
    /// without waiting longer for a pass that was blocked.
    pub cleanup_passes: u64,
    pub cleanups_not_waited_for: u64,
    /// Lives that died (not by an outside kill) before their first heartbeat.
    pub failed_starts: u64,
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

/// Why the supervisor gave up on a role: what a user needs to see first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RoleFailure {
    pub role: &'static str,
    /// What exhausted the budget, e.g. "11 failures within 10s".
    pub reason: String,
    /// How its last life ended (its exit status, the signal, or the spawn error).
    pub last: String,
    /// The last lines the role wrote to its log.
    pub log_tail: Vec<String>,
}

impl RoleFailure {
    /// One line: the role, why, how it last ended, and its last error line.
    pub fn message(&self) -> String {
        let mut m = format!(
            "the {} process keeps failing ({}); its last life: {}",
            self.role, self.reason, self.last
        );
        if let Some(l) = self.last_error() {
            m.push_str(&format!("; its last error: {}", l.trim()));
        }
        m
    }

    /// The role's last error line in its log tail (`rover: error: ...` as its exit
    /// prints it, else its last ERROR log line, else its last line).
    pub fn last_error(&self) -> Option<&str> {
        let t = &self.log_tail;
        t.iter()
            .rfind(|l| l.starts_with("rover: error:"))
            .or_else(|| t.iter().rfind(|l| l.contains(" ERROR ")))
            .or(t.last())
            .map(String::as_str)
    }
}

/// How a life ended, for a person: "exit status 1 after 1.02s".
pub(super) fn describe(cause: DeathCause, uptime: Duration) -> String {
    let how = match cause {
        DeathCause::Killed => "killed by SIGKILL from outside".to_string(),
        DeathCause::Hung => "killed as hung (no heartbeat)".to_string(),
        DeathCause::Signaled(sig) => format!("died of signal {sig}"),
        DeathCause::Exited(code) => format!("exit status {code}"),
    };
    format!("{how} after {:.2}s", uptime.as_secs_f64())
}
