//! Finding the running process sets and reading their status: every set's `rover up`
//! publishes a `SetStatus` on `rover/<ns>/status` (`src/supervisor/status.rs`).
//! Sets are found by listing iceoryx2's services; a service left behind by a
//! supervisor that died (its pid gone) is not a running set.

use std::time::{Duration, Instant};

use iceoryx2::prelude::CallbackProgression;
use iceoryx2::service::Service;
use rover_transport::{IpcNode, IpcService, Namespace, Receiver};
use serde_json::{json, Value};

use crate::supervisor::status::{
    get_str, RoleState, SetState, SetStatus, NO_HEARTBEAT, NO_REGION, STATUS,
};

/// Namespaces that have a status service, sorted.
pub fn list_namespaces() -> anyhow::Result<Vec<String>> {
    let mut out = Vec::new();
    // The sets' services live under rover's own iceoryx2 configuration (its private
    // directory), not iceoryx2's default one.
    let config = rover_transport::ipc_config()
        .map_err(|e| anyhow::anyhow!("rover's iceoryx2 configuration: {e}"))?;
    IpcService::list(config, |details| {
        let name = details.static_details.name().to_string();
        if let Some(ns) = name
            .strip_prefix("rover/")
            .and_then(|r| r.strip_suffix(&format!("/{}", STATUS.name)))
        {
            out.push(ns.to_string());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| anyhow::anyhow!("cannot list the iceoryx2 services: {e:?}"))?;
    out.sort();
    out.dedup();
    Ok(out)
}

fn pid_alive(pid: u32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}

/// A subscription to one set's status.
pub struct SetWatch {
    pub ns: String,
    receiver: Receiver<SetStatus>,
    pub last: Option<SetStatus>,
}

impl SetWatch {
    pub fn open(node: &IpcNode, ns: &str) -> anyhow::Result<SetWatch> {
        let n = Namespace::new(ns)?;
        Ok(SetWatch {
            ns: ns.to_string(),
            receiver: Receiver::open(node, &n, STATUS)?,
            last: None,
        })
    }

    /// Take every status waiting; true when one came.
    pub fn poll(&mut self) -> bool {
        let mut got = false;
        while let Ok(Some(s)) = self.receiver.try_recv() {
            if s.version == crate::supervisor::status::STATUS_VERSION {
                self.last = Some(s);
                got = true;
            }
        }
        got
    }

    /// Its supervisor still runs (a stopped set's last status says so too).
    pub fn alive(&self) -> bool {
        self.last
            .as_ref()
            .is_some_and(|s| pid_alive(s.supervisor_pid) && s.state != SetState::Stopped as u32)
    }
}

/// Subscribe to every set whose supervisor is alive and wait up to `wait` for their
/// first status (the publisher sends the history to a new subscriber on its next
/// publication).
pub fn watch_all(node: &IpcNode, wait: Duration) -> anyhow::Result<Vec<SetWatch>> {
    let mut watches: Vec<SetWatch> = Vec::new();
    for ns in list_namespaces()? {
        let alive = crate::observe::run_dir::supervisor_pid(&ns).is_none_or(pid_alive);
        if !alive {
            continue;
        }
        match SetWatch::open(node, &ns) {
            Ok(w) => watches.push(w),
            Err(e) => tracing::debug!("set {ns}: {e:#}"),
        }
    }
    let until = Instant::now() + wait;
    while Instant::now() < until && watches.iter().any(|w| w.last.is_none()) {
        for w in &mut watches {
            w.poll();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for w in &mut watches {
        w.poll();
    }
    watches.retain(|w| w.alive());
    Ok(watches)
}

/// The `rover top --once --json` form of one status (see `docs/operator.md`).
pub fn to_json(ns: &str, s: &SetStatus) -> Value {
    let roles: Vec<Value> = s.roles[..s.n_roles as usize]
        .iter()
        .map(|r| {
            json!({
                "role": get_str(&r.name),
                "pid": r.pid,
                "state": RoleState::name(r.state),
                "restarts": r.restarts,
                "heartbeat_age_ms": (r.heartbeat_age_ms != NO_HEARTBEAT).then_some(r.heartbeat_age_ms),
            })
        })
        .collect();
    let n = (s.n_resources as usize).min(s.resources.len());
    let resources: serde_json::Map<String, Value> = (0..n)
        .map(|i| (get_str(&s.resource_names[i]), json!(s.resources[i])))
        .collect();
    let us = |ns: u64| ns as f64 / 1e3;
    json!({
        "ns": ns,
        "run_dir": get_str(&s.run_dir),
        "state": SetState::name(s.state),
        "supervisor_pid": s.supervisor_pid,
        "age_ms": ((crate::observe::events::now_unix() * 1e3) as u64).saturating_sub(s.updated_ms),
        "roles": roles,
        "episode": s.episode,
        "episodes_done": s.episodes_done,
        "runs": s.runs,
        "position": s.position,
        "plan_len": s.plan_len,
        "resources": resources,
        "region": (s.region != NO_REGION).then_some(s.region),
        "epoch": s.epoch,
        "decisions": s.decisions,
        "fallbacks": s.fallbacks,
        "decision_latency_us": {"p50": us(s.latency_p50_ns), "p99": us(s.latency_p99_ns), "max": us(s.latency_max_ns)},
        "restarts": s.restarts,
        "kills": s.kills,
        "hangs": s.hangs,
    })
}
