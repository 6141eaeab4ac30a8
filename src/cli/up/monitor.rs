//! Running the set: start it under the supervisor, follow the executive's progress
//! until every run is complete, stop it.
//!
//! One event loop (`crossbeam-channel` `select!`) over everything that can happen:
//! a stop signal, a progress message (from a thread of its own), a child's death or
//! a finished cleanup (the supervisor's wakeups), the supervisor's next deadline and
//! the run's `--timeout-s`. No wait of the loop is unbounded, so `--timeout-s` is a
//! hard limit on the run; a watchdog thread exits the process if, all the same, the
//! set has not stopped shortly after it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use crossbeam_channel::{after, at, never, select, Receiver};
use rover_model::Mission;
use rover_transport::msg::{Expect, Progress, RunState};
use rover_transport::{
    create_node, Namespace, Receiver as TReceiver, Role, Topic, WaitMode, Waiter,
};
use tracing::{info, warn};

use super::setup::Set;
use super::Args;
use crate::supervisor::{signal_channel, RestartPolicy, RoleFailure, Supervisor, SupervisorEvent};

/// Grace period of the set's final stop (SIGTERM, then SIGKILL).
const STOP_GRACE: Duration = Duration::from_secs(3);
/// How long past `--timeout-s` the watchdog lets the run go before it exits.
const WATCHDOG_MARGIN: Duration = Duration::from_secs(10);

pub struct SetOutcome {
    pub restarts: u64,
    pub restarts_by_role: Vec<(&'static str, u64)>,
    pub kills: u64,
    pub hangs: u64,
    pub interrupted: bool,
    pub pids: Vec<(&'static str, u32)>,
    pub wall_seconds: f64,
    pub recovery_ms: Vec<f64>,
    /// Deaths not restarted because the set was stopping (see `SupervisorStats`).
    pub not_restarted: u64,
    /// Outside SIGKILLs during the final stop (after its SIGTERM).
    pub killed_while_stopping: u64,
    /// Progress messages `rover up` refused (failed validation).
    pub progress_rejected: u64,
    /// Deaths by crash signals or exits.
    pub crashes: u64,
    /// iceoryx2 services of the set left stuck in creation by a killed process.
    pub stuck_services_removed: u64,
    /// Peak resident set of each role's processes (VmHWM), kB.
    pub peak_rss_kb: std::collections::BTreeMap<&'static str, u64>,
    /// CPU seconds of each role's processes (restarts included).
    pub cpu_seconds: std::collections::BTreeMap<&'static str, f64>,
    /// The role the supervisor gave up on, and why: the run ended unfinished.
    pub failure: Option<RoleFailure>,
}

/// What the progress thread passes to the event loop.
enum FromProgress {
    /// A progress message that passed validation.
    Progress(Progress),
    /// One that did not (counted, logged).
    Rejected(String),
    /// The thread could not follow the run (its iceoryx2 ports failed).
    Failed(String),
}

/// Follow the executive's progress on a thread of its own: iceoryx2 calls (node
/// creation runs iceoryx2's own cleanup of dead nodes, which can wait on a leftover
/// without a bound) never run on the event loop's thread. The thread ends when the
/// loop drops its receiver; nobody waits for it.
fn follow_progress(ns: Namespace, wire: Mission, hash: u64) -> Receiver<FromProgress> {
    let (tx, rx) = crossbeam_channel::unbounded();
    let spawned = std::thread::Builder::new()
        .name("progress".into())
        .spawn(move || {
            let run = || -> anyhow::Result<()> {
                let node =
                    create_node(Role::Monitor).context("creating the monitor's iceoryx2 node")?;
                let progress = TReceiver::<Progress>::open(&node, &ns, Topic::PROGRESS)?;
                let waiter =
                    Waiter::open(&node, &ns, Role::Monitor, WaitMode::Block, Duration::ZERO)?;
                let ex = Expect::new(&wire, hash);
                loop {
                    while let Some(p) = progress.try_recv()? {
                        let msg = match p.validate(&ex) {
                            Ok(_) => FromProgress::Progress(p),
                            Err(e) => FromProgress::Rejected(e.to_string()),
                        };
                        if tx.send(msg).is_err() {
                            return Ok(());
                        }
                    }
                    waiter.wait_until(Duration::from_millis(20), || {
                        progress.has_data().unwrap_or(true)
                    })?;
                }
            };
            if let Err(e) = run() {
                let _ = tx.send(FromProgress::Failed(format!("{e:#}")));
            }
        });
    if let Err(e) = spawned {
        let (tx, rx) = crossbeam_channel::bounded(1);
        let _ = tx.send(FromProgress::Failed(format!(
            "cannot start the progress thread: {e}"
        )));
        return rx;
    }
    rx
}

/// Exit the process if the set has not stopped `limit` after the start: the last
/// resort behind the event loop's own bounds (the children die with us: their
/// parent-death signal and parent watch).
fn arm_watchdog(limit: Duration) -> Arc<AtomicBool> {
    let stopped = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stopped);
    let spawned = std::thread::Builder::new()
        .name("watchdog".into())
        .spawn(move || {
            std::thread::sleep(limit);
            if !flag.load(Ordering::SeqCst) {
                tracing::error!("the set has not stopped {limit:?} after its start; exiting");
                eprintln!(
                    "rover: error: the run did not end within its --timeout-s (plus {WATCHDOG_MARGIN:?}); exiting"
                );
                std::process::exit(2);
            }
        });
    if let Err(e) = spawned {
        warn!("cannot start the watchdog thread: {e}");
    }
    stopped
}

/// Fold each running role's peak resident set (VmHWM: the kernel's own high-water
/// mark of the process, so sampling now and then misses nothing but the peak of a
/// process that dies between two samples).
fn sample_peaks(sup: &Supervisor, peaks: &mut std::collections::BTreeMap<&'static str, u64>) {
    for (role, pid) in sup.pids() {
        let kb = std::fs::read_to_string(format!("/proc/{pid}/status"))
            .ok()
            .and_then(|s| {
                s.lines()
                    .find_map(|l| l.strip_prefix("VmHWM:"))
                    .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            });
        if let Some(kb) = kb {
            let e = peaks.entry(role).or_insert(0);
            *e = (*e).max(kb);
        }
    }
}

/// What `rover up` follows of the executive's progress: the set connected, runs done.
struct Follow {
    connected: bool,
    last_done: u64,
    bar: Option<crate::progress::Bar>,
}

impl Follow {
    /// Take in one progress message; true once every run is done.
    fn progress(&mut self, p: &Progress, runs: u64, start: Instant) -> bool {
        let state = p.run_state();
        if !self.connected && state != Some(RunState::Starting) {
            self.connected = true;
            info!("process set connected after {:?}", start.elapsed());
        }
        if p.episodes_done != self.last_done {
            self.last_done = p.episodes_done;
            if let Some(b) = &self.bar {
                b.set(self.last_done);
            }
            if self.last_done % 100 == 0 || self.last_done == p.runs {
                info!("{}/{} runs done", self.last_done, p.runs);
            }
        }
        state == Some(RunState::Done) && p.episodes_done >= runs
    }
}

/// The supervisor's events into the status and the log.
fn log_events(sup: &mut Supervisor, status: &mut crate::supervisor::status::StatusPublisher) {
    let events = sup.poll();
    status.events(&events);
    for ev in events {
        match &ev {
            SupervisorEvent::GaveUp { .. } | SupervisorEvent::SpawnFailed { .. } => {
                warn!("{ev:?}")
            }
            _ => info!("{ev:?}"),
        }
    }
}

/// What stopping the set cleaned up and what it saw.
fn log_stop(stats: &crate::supervisor::SupervisorStats) {
    if stats.stuck_services_removed > 0 {
        info!(
            "{} iceoryx2 service(s) stuck in creation by a killed process were removed",
            stats.stuck_services_removed
        );
    }
    if stats.unsized_shm_removed > 0 {
        info!(
            "{} iceoryx2 shared memory object(s) left unsized by a killed process were removed",
            stats.unsized_shm_removed
        );
    }
    if stats.not_restarted > 0 || stats.killed_while_stopping > 0 {
        info!(
            "{} death(s) not restarted and {} outside kill(s) while the set was stopping",
            stats.not_restarted, stats.killed_while_stopping
        );
    }
}

pub fn run_set(args: &Args, set: &Set) -> anyhow::Result<SetOutcome> {
    let signals = signal_channel();
    let ns = Namespace::new(&set.ns)?;
    let start = Instant::now();
    let timeout = Duration::from_secs(args.timeout_s);
    let watchdog = arm_watchdog(timeout + WATCHDOG_MARGIN);
    let progress = follow_progress(ns.clone(), set.rm.wire.clone(), set.hash);
    let policy = RestartPolicy {
        service_prefix: Some(format!("{}/", ns.as_str())),
        ..RestartPolicy::default()
    };
    let mut sup = Supervisor::start(&set.run_dir, set.roles.clone(), policy)
        .context("starting the process set")?;
    let pids = sup.pids();
    // For `rover top` and the run's event log; reads only what the supervisor has.
    let mut status = crate::supervisor::status::StatusPublisher::new(
        &set.ns,
        &set.run_dir,
        &sup,
        set.mission
            .resources
            .iter()
            .map(|r| r.name.clone())
            .collect(),
    );
    info!(
        "process set started in {} ({})",
        set.run_dir.display(),
        pids.iter()
            .map(|(r, p)| format!("{r} {p}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let limit = after(timeout.saturating_sub(start.elapsed()));
    let (mut done, mut interrupted) = (false, false);
    let mut progress_rejected = 0u64;
    let mut signals = Some(signals);
    let mut progress = Some(progress);
    let mut follow = Follow {
        connected: false,
        last_done: 0,
        bar: (args.runs > 1).then(|| crate::progress::Bar::new(args.runs, "runs", args.json)),
    };
    let mut peaks = std::collections::BTreeMap::new();
    let mut cpu = super::cpu::CpuTimes::default();
    let mut last_sample = Instant::now();
    while !done {
        if last_sample.elapsed() >= Duration::from_millis(250) {
            last_sample = Instant::now();
            sample_peaks(&sup, &mut peaks);
            cpu.sample(&sup.pids());
        }
        status.tick(&sup);
        let wake = sup.wakeups().clone();
        let deadline = at(sup.next_deadline());
        let sig_rx = signals.clone().unwrap_or_else(never);
        let prog_rx = progress.clone().unwrap_or_else(never);
        select! {
            recv(sig_rx) -> sig => match sig {
                Ok(sig) => {
                    warn!("signal {sig} received: stopping the set");
                    interrupted = true;
                    break;
                }
                Err(_) => signals = None,
            },
            recv(prog_rx) -> msg => match msg {
                Ok(FromProgress::Progress(p)) => {
                    status.progress(&p);
                    done = follow.progress(&p, args.runs, start);
                }
                Ok(FromProgress::Rejected(e)) => {
                    progress_rejected += 1;
                    warn!("rover up rejected a progress message: {e}");
                }
                Ok(FromProgress::Failed(e)) => {
                    let _ = sup.stop(Duration::from_secs(2));
                    watchdog.store(true, Ordering::SeqCst);
                    anyhow::bail!("cannot follow the run's progress: {e}");
                }
                Err(_) => progress = None,
            },
            recv(wake) -> _ => {},
            recv(deadline) -> _ => {},
            recv(limit) -> _ => {
                let _ = sup.stop(Duration::from_secs(2));
                watchdog.store(true, Ordering::SeqCst);
                anyhow::bail!(
                    "the runs did not complete within {timeout:?}; see {}/logs",
                    set.run_dir.display()
                );
            },
        }
        log_events(&mut sup, &mut status);
        if sup.gave_up() {
            break;
        }
    }
    drop(follow);
    let wall_seconds = start.elapsed().as_secs_f64();
    sample_peaks(&sup, &mut peaks);
    cpu.sample(&sup.pids());
    let restarts_by_role = sup.restarts_by_role();
    let failure = sup.failure().cloned();
    let stats = sup.stop(STOP_GRACE);
    watchdog.store(true, Ordering::SeqCst);
    let stats = stats.context("stopping the process set")?;
    status.stopped(&restarts_by_role, &stats);
    log_stop(&stats);
    Ok(SetOutcome {
        restarts: stats.restarts,
        restarts_by_role,
        kills: stats.kills,
        hangs: stats.hangs,
        interrupted,
        pids,
        wall_seconds,
        recovery_ms: stats
            .recovery_times
            .iter()
            .map(|d| d.as_secs_f64() * 1e3)
            .collect(),
        not_restarted: stats.not_restarted,
        killed_while_stopping: stats.killed_while_stopping,
        progress_rejected,
        crashes: stats.crashes,
        stuck_services_removed: stats.stuck_services_removed,
        peak_rss_kb: peaks,
        cpu_seconds: cpu.seconds(),
        failure,
    })
}
