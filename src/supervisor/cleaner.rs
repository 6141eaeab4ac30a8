//! The iceoryx2 cleanups of the supervisor, on a worker thread.
//!
//! A cleanup pass opens other processes' shared memory through iceoryx2, and some of
//! those opens wait without a bound (iceoryx2 0.10 retries an object left unsized by
//! a killed creator every 1 ms, forever): a `rover up` whose main loop ran the pass
//! itself was seen silent for 185 s, three roles dead and not restarted, deaf to its
//! own `--timeout-s`. So the pass runs here, on a worker thread, asked for at each
//! death and never waited for by a restart (under a kill storm a restart that
//! waited for it, p50 162 ms, left the set stalled for the whole storm); the start
//! and the stop of the set wait for one at most [`CLEANUP_WAIT`].
//!
//! A worker busy past [`WORKER_STUCK`] is given up on (its thread is left behind; a
//! new worker takes the next pass) and, from the supervisor's own thread, the
//! unsized objects are removed once old enough, which is what releases such a
//! worker (iceoryx2 reopens the object by name on every retry).

use std::collections::HashSet;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TryRecvError};
use iceoryx2::config::Config;

use super::iceoryx;

/// How long the start and the stop of the set wait for a cleanup pass.
pub const CLEANUP_WAIT: Duration = Duration::from_secs(2);
/// A pass running this long is taken as stuck: the next one gets a new worker.
pub const WORKER_STUCK: Duration = Duration::from_secs(5);
/// Stuck workers left behind at most; past that, passes are skipped.
const MAX_ABANDONED: usize = 4;
/// How often the supervisor removes unsized objects itself while a pass is stuck.
const UNSIZED_EVERY: Duration = Duration::from_millis(200);

/// What to clean.
#[derive(Clone)]
pub struct CleanupJob {
    pub config: Config,
    /// Services of the set stuck in creation are also found by name (`rover/<ns>/`).
    pub service_prefix: Option<String>,
    /// Leftovers younger than this may belong to a live creator (at least
    /// iceoryx2's creation timeout).
    pub min_age: Duration,
}

/// What one pass did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CleanupReport {
    pub nodes_removed: u64,
    pub unfinished_nodes_removed: u64,
    pub stuck_services_removed: u64,
    pub unsized_shm_removed: u64,
    /// What could not be removed: (what, why).
    pub failed: iceoryx::Leftovers,
    pub took: Duration,
}

/// One pass, in the order that keeps every step from waiting on a leftover of the
/// next: unsized objects first (the dead-node cleanup would hang opening one), then
/// services stuck in creation (the dead-node cleanup of their creator fails on them
/// and they block every open), then the dead nodes, then node directories no
/// monitor refers to.
pub fn cleanup_pass(job: &CleanupJob) -> CleanupReport {
    let t0 = Instant::now();
    let mut r = CleanupReport::default();
    let (config, f) = (&job.config, &mut r.failed);
    r.unsized_shm_removed = iceoryx::cleanup_unsized_shared_memory(config, job.min_age, f);
    r.stuck_services_removed = stuck_services(job, f);
    let nodes = iceoryx::cleanup_dead_nodes(config);
    r.nodes_removed = nodes.removed;
    r.unfinished_nodes_removed =
        nodes.finished + iceoryx::cleanup_unfinished_node_dirs(config, job.min_age, f);
    let node_dir = config.global.node_dir();
    f.extend(
        nodes
            .failed
            .into_iter()
            .map(|(id, why)| (format!("the dead node {id} (in {node_dir})"), why)),
    );
    r.took = t0.elapsed();
    r
}

/// The services left in creation by dead processes (see
/// [`Cleaner::remove_stuck_services`]).
fn stuck_services(job: &CleanupJob, failed: &mut iceoryx::Leftovers) -> u64 {
    let mut n = iceoryx::cleanup_services_of_dead_creators(&job.config, job.min_age, failed);
    if let Some(prefix) = &job.service_prefix {
        n += iceoryx::cleanup_stuck_services(&job.config, prefix, job.min_age, failed);
    }
    n
}

struct Worker {
    jobs: Sender<CleanupJob>,
    done: Receiver<CleanupReport>,
}

fn spawn_worker(wake: Sender<()>) -> std::io::Result<Worker> {
    let (jobs, job_rx) = crossbeam_channel::unbounded::<CleanupJob>();
    let (done_tx, done) = crossbeam_channel::unbounded();
    std::thread::Builder::new()
        .name("iceoryx2-cleanup".into())
        .spawn(move || {
            for job in job_rx {
                let report = cleanup_pass(&job);
                if done_tx.send(report).is_err() {
                    return; // given up on
                }
                let _ = wake.try_send(());
            }
        })?;
    Ok(Worker { jobs, done })
}

/// The worker and what the supervisor knows of it.
pub struct Cleaner {
    job: CleanupJob,
    wake: Sender<()>,
    worker: Option<Worker>,
    /// When the pass in progress was asked for (`None`: idle).
    busy_since: Option<Instant>,
    /// A pass was asked for while one ran: run it right after.
    again: bool,
    abandoned: usize,
    last_unsized: Instant,
    /// Leftovers already said to be impossible to remove (each said once).
    reported: HashSet<String>,
    /// Passes finished so far.
    pub passes: u64,
}

impl Cleaner {
    /// `wake` gets a message whenever a pass finishes.
    pub fn new(job: CleanupJob, wake: Sender<()>) -> Cleaner {
        Cleaner {
            job,
            wake,
            worker: None,
            busy_since: None,
            again: false,
            abandoned: 0,
            last_unsized: Instant::now(),
            reported: HashSet::new(),
            passes: 0,
        }
    }

    /// Ask for a pass (coalesced with one already asked for).
    pub fn request(&mut self) {
        if self.busy_since.is_some() {
            self.again = true;
            return;
        }
        self.send();
    }

    fn send(&mut self) {
        if self.worker.is_none() {
            match spawn_worker(self.wake.clone()) {
                Ok(w) => self.worker = Some(w),
                Err(e) => {
                    tracing::warn!("cannot start the iceoryx2 cleanup thread: {e}");
                    return;
                }
            }
        }
        let sent = self
            .worker
            .as_ref()
            .is_some_and(|w| w.jobs.send(self.job.clone()).is_ok());
        if sent {
            self.busy_since = Some(Instant::now());
            self.again = false;
        } else {
            self.worker = None;
        }
    }

    /// Remove the services left in creation by a dead process, on the caller's
    /// thread: only files are read (and the node list when a service is in
    /// creation), no shared memory is opened, so nothing here can wait on a
    /// leftover. Returns how many were removed.
    pub fn remove_stuck_services(&mut self) -> u64 {
        let mut failed = Vec::new();
        let n = stuck_services(&self.job, &mut failed);
        self.say_failures(&failed);
        n
    }

    /// Whether a pass is in progress.
    pub fn busy(&self) -> bool {
        self.busy_since.is_some()
    }

    /// When [`Cleaner::poll`] has something to do without a message (a stuck worker).
    pub fn next_due(&self) -> Option<Instant> {
        let t = self.busy_since?;
        Some((t + WORKER_STUCK).min(self.last_unsized + UNSIZED_EVERY))
    }

    /// Collect a finished pass (never blocks). Handles a stuck worker.
    pub fn poll(&mut self, now: Instant) -> Option<CleanupReport> {
        let since = self.busy_since?;
        let got = match self.worker.as_ref().map(|w| w.done.try_recv()) {
            Some(Ok(r)) => Some(r),
            Some(Err(TryRecvError::Empty)) => None,
            Some(Err(TryRecvError::Disconnected)) | None => {
                self.worker = None;
                self.busy_since = None;
                return None;
            }
        };
        if let Some(r) = got {
            self.busy_since = None;
            self.passes += 1;
            self.say_failures(&r.failed);
            if self.again {
                self.send();
            }
            return Some(r);
        }
        let busy = now.saturating_duration_since(since);
        if busy >= CLEANUP_WAIT && now.saturating_duration_since(self.last_unsized) >= UNSIZED_EVERY
        {
            // What a stuck pass most likely waits on; only files, never a wait.
            self.last_unsized = now;
            let mut failed = Vec::new();
            iceoryx::cleanup_unsized_shared_memory(&self.job.config, self.job.min_age, &mut failed);
            self.say_failures(&failed);
        }
        if busy >= WORKER_STUCK {
            self.busy_since = None;
            self.worker = None;
            self.abandoned += 1;
            tracing::warn!(
                "the iceoryx2 cleanup has been blocked for {busy:?}; leaving it behind ({} so far)",
                self.abandoned
            );
            if self.abandoned < MAX_ABANDONED && self.again {
                self.send();
            }
        }
        None
    }

    /// Say once what cannot be removed and why: one line for what is new.
    fn say_failures(&mut self, failed: &iceoryx::Leftovers) {
        let new: Vec<String> = failed
            .iter()
            .filter(|(what, _)| self.reported.insert(what.clone()))
            .map(|(what, why)| format!("{what}: {why}"))
            .collect();
        if new.is_empty() {
            return;
        }
        const SHOWN: usize = 8;
        let more = match new.len().saturating_sub(SHOWN) {
            0 => String::new(),
            n => format!("; and {n} more"),
        };
        tracing::warn!(
            "{} iceoryx2 leftover(s) cannot be removed: {}{more}",
            new.len(),
            new[..new.len().min(SHOWN)].join("; ")
        );
    }

    /// Run a pass and wait for it at most `limit` (start and stop of the set).
    pub fn run_bounded(&mut self, limit: Duration) -> Option<CleanupReport> {
        self.request();
        let end = Instant::now() + limit;
        loop {
            let now = Instant::now();
            if let Some(r) = self.poll(now) {
                return Some(r);
            }
            if !self.busy() || now >= end {
                return None;
            }
            let done = self.worker.as_ref().map(|w| w.done.clone());
            match done {
                Some(done) => {
                    if let Ok(r) = done.recv_timeout(end.saturating_duration_since(now)) {
                        // Put it where `poll` finds it.
                        self.busy_since = None;
                        self.passes += 1;
                        self.say_failures(&r.failed);
                        if self.again {
                            self.send();
                        }
                        return Some(r);
                    }
                }
                None => return None,
            }
        }
    }
}
