//! Restart policy: exponential backoff and a restart budget per sliding window.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// How the supervisor restarts roles that die.
#[derive(Debug, Clone)]
pub struct RestartPolicy {
    /// Delay before the first restart after a death.
    pub initial_backoff: Duration,
    /// The delay doubles with each quick death in a row, up to this.
    pub max_backoff: Duration,
    /// A process that ran at least this long before dying was "stable": the backoff
    /// starts again from `initial_backoff`.
    pub stable_after: Duration,
    /// At most `budget` counted failures of one role within `window`; one more and the
    /// supervisor gives up on the role (`SupervisorEvent::GaveUp`).
    pub budget: u32,
    pub window: Duration,
    /// Whether a SIGKILL from outside counts against the budget. By default it does
    /// not: an external kill says nothing about the program (fault injection, the OOM
    /// killer, an operator), and the set must survive any number of them; crashes,
    /// unexpected exits and hangs always count.
    pub budget_counts_kills: bool,
    /// A role whose heartbeat has not advanced for this long is taken as hung,
    /// SIGKILLed and restarted. `None` disables hang detection.
    pub hang_deadline: Option<Duration>,
    /// A process that has not beaten once this long after its start is taken as hung
    /// too (stuck before its main loop, e.g. opening a service). Only with
    /// `hang_deadline` set.
    pub start_deadline: Duration,
    /// The iceoryx2 configuration whose dead nodes are cleaned before each restart
    /// (`None`: the process set's, `rover_transport::ipc_config`).
    pub iceoryx_config: Option<iceoryx2::config::Config>,
    /// Clean dead iceoryx2 nodes before (re)starting anything.
    pub clean_dead_nodes: bool,
    /// Service-name prefix of the set (`rover/<ns>/`): its services left stuck in
    /// creation by a killed process are removed before a restart (see
    /// `cleanup_stuck_services`). `None`: not done.
    pub service_prefix: Option<String>,
}

impl Default for RestartPolicy {
    fn default() -> RestartPolicy {
        RestartPolicy {
            initial_backoff: Duration::from_millis(10),
            max_backoff: Duration::from_secs(1),
            stable_after: Duration::from_millis(500),
            budget: 10,
            window: Duration::from_secs(10),
            budget_counts_kills: false,
            hang_deadline: Some(Duration::from_secs(3)),
            start_deadline: Duration::from_secs(10),
            iceoryx_config: None,
            clean_dead_nodes: true,
            service_prefix: None,
        }
    }
}

impl RestartPolicy {
    /// Delay before restart number `attempt` (1 = first quick death in a row).
    pub fn backoff(&self, attempt: u32) -> Duration {
        let shift = attempt.saturating_sub(1).min(30);
        self.initial_backoff
            .saturating_mul(1u32 << shift)
            .min(self.max_backoff)
    }
}

/// Failures of one role inside the sliding window, and its failed starts in a row.
///
/// A failed start is a life that ended by itself (or hung) before its first
/// heartbeat: the role never reached its main loop. Such a life says the role cannot
/// make progress however long it lasted, so these are also counted in a row, window
/// or not: a role that dies ~1 s after each start (an iceoryx2 service it cannot
/// open) never puts `budget + 1` failures into a 10 s window, but it does fail
/// `budget + 1` starts in a row. A first heartbeat ends the streak; an outside SIGKILL
/// neither counts nor ends it.
#[derive(Debug, Default, Clone)]
pub struct Budget {
    failures: VecDeque<Instant>,
    failed_starts: u32,
}

impl Budget {
    /// Record a failure at `now`; `false` when the budget is exhausted.
    pub fn charge(&mut self, now: Instant, policy: &RestartPolicy) -> bool {
        while let Some(&first) = self.failures.front() {
            if now.duration_since(first) > policy.window {
                self.failures.pop_front();
            } else {
                break;
            }
        }
        self.failures.push_back(now);
        self.failures.len() <= policy.budget as usize
    }

    /// Failures currently inside the window.
    pub fn used(&self) -> usize {
        self.failures.len()
    }

    /// Record a failed start; `false` when more than `policy.budget` in a row.
    pub fn charge_failed_start(&mut self, policy: &RestartPolicy) -> bool {
        self.failed_starts = self.failed_starts.saturating_add(1);
        self.failed_starts <= policy.budget
    }

    /// The role reached its main loop (first heartbeat): the streak ends.
    pub fn started(&mut self) {
        self.failed_starts = 0;
    }

    /// Failed starts in a row so far.
    pub fn failed_starts(&self) -> u32 {
        self.failed_starts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_the_cap() {
        let p = RestartPolicy::default();
        let got: Vec<u64> = (1..=10).map(|a| p.backoff(a).as_millis() as u64).collect();
        assert_eq!(got, vec![10, 20, 40, 80, 160, 320, 640, 1000, 1000, 1000]);
        assert_eq!(p.backoff(0), p.initial_backoff);
        assert_eq!(p.backoff(u32::MAX), p.max_backoff);
    }

    #[test]
    fn budget_allows_n_per_window_and_forgets_old_failures() {
        let p = RestartPolicy {
            budget: 3,
            window: Duration::from_secs(10),
            ..RestartPolicy::default()
        };
        let t0 = Instant::now();
        let mut b = Budget::default();
        assert!(b.charge(t0, &p));
        assert!(b.charge(t0 + Duration::from_secs(1), &p));
        assert!(b.charge(t0 + Duration::from_secs(2), &p));
        assert!(!b.charge(t0 + Duration::from_secs(3), &p));
        // Past the window the first failures no longer count.
        let mut b = Budget::default();
        for i in 0..3 {
            assert!(b.charge(t0 + Duration::from_secs(i), &p));
        }
        assert!(b.charge(t0 + Duration::from_secs(12), &p));
        assert_eq!(b.used(), 2);
    }

    #[test]
    fn failed_starts_in_a_row_exhaust_the_budget_and_a_start_resets_them() {
        let p = RestartPolicy {
            budget: 2,
            ..RestartPolicy::default()
        };
        let mut b = Budget::default();
        assert!(b.charge_failed_start(&p));
        assert!(b.charge_failed_start(&p));
        b.started();
        assert_eq!(b.failed_starts(), 0);
        assert!(b.charge_failed_start(&p));
        assert!(b.charge_failed_start(&p));
        assert!(!b.charge_failed_start(&p));
        assert_eq!(b.failed_starts(), 3);
    }
}
