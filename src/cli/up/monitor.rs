//! Running the set: start it under the supervisor, follow the executive's progress
//! until every run is complete, stop it.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Context;
use rover_model::msg::{Expect, Progress, RunState};
use rover_model::transport::{create_node, Namespace, Receiver, Role, Topic, WaitMode, Waiter};
use tracing::{info, warn};

use super::setup::Set;
use super::Args;
use crate::supervisor::{install_signal_handlers, RestartPolicy, Supervisor, SupervisorEvent};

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
}

pub fn run_set(args: &Args, set: &Set) -> anyhow::Result<SetOutcome> {
    let stop = install_signal_handlers();
    let ns = Namespace::new(&set.ns)?;
    let node = create_node(Role::Monitor).context("creating the monitor's iceoryx2 node")?;
    let progress = Receiver::<Progress>::open(&node, &ns, Topic::PROGRESS)?;
    let waiter = Waiter::open(&node, &ns, Role::Monitor, WaitMode::Block, Duration::ZERO)?;
    let ex = Expect::new(&set.rm.wire, set.hash);
    let start = Instant::now();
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
    let timeout = Duration::from_secs(args.timeout_s);
    let bar = (args.runs > 1).then(|| crate::progress::Bar::new(args.runs, "runs", args.json));
    let (mut connected, mut done, mut interrupted) = (false, false, false);
    let mut last_done = 0;
    let mut progress_rejected = 0u64;
    while !done {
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
        if sup.gave_up() {
            let _ = sup.stop(Duration::from_secs(2));
            anyhow::bail!(
                "a role exhausted its restart budget; see {}/logs",
                set.run_dir.display()
            );
        }
        if stop.load(Ordering::Relaxed) {
            warn!("signal received: stopping the set");
            interrupted = true;
            break;
        }
        if start.elapsed() > timeout {
            let _ = sup.stop(Duration::from_secs(2));
            anyhow::bail!(
                "the runs did not complete within {timeout:?}; see {}/logs",
                set.run_dir.display()
            );
        }
        while let Some(p) = progress.try_recv()? {
            if let Err(e) = p.validate(&ex) {
                progress_rejected += 1;
                warn!("rover up rejected a progress message: {e}");
                continue;
            }
            status.progress(&p);
            let state = p.run_state();
            if !connected && state != Some(RunState::Starting) {
                connected = true;
                info!("process set connected after {:?}", start.elapsed());
            }
            if p.episodes_done != last_done {
                last_done = p.episodes_done;
                if let Some(b) = &bar {
                    b.set(last_done);
                }
                if last_done % 100 == 0 || last_done == p.runs {
                    info!("{last_done}/{} runs done", p.runs);
                }
            }
            if state == Some(RunState::Done) && p.episodes_done >= args.runs {
                done = true;
            }
        }
        status.tick(&sup);
        waiter.wait_until(Duration::from_millis(20), || {
            progress.has_data().unwrap_or(true)
        })?;
    }
    drop(bar);
    let wall_seconds = start.elapsed().as_secs_f64();
    let restarts_by_role = sup.restarts_by_role();
    let stats = sup
        .stop(Duration::from_secs(3))
        .context("stopping the process set")?;
    status.stopped(&restarts_by_role, &stats);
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
    })
}
