//! Cleaning the iceoryx2 resources (shared memory, service registrations) of nodes whose
//! process died without releasing them (SIGKILL, a crash). iceoryx2 sees such a node as
//! `NodeState::Dead` as soon as the process is gone.

use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::node::{NodeCleanupFailure, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, Node};
use rover_transport::IpcService;

/// What a cleanup could not remove: (what, why), for the caller to say once (a
/// leftover that cannot be removed stays so, and a message per pass repeated it at
/// every restart).
pub type Leftovers = Vec<(String, String)>;

/// What one cleanup of dead nodes did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NodeCleanup {
    /// Dead nodes whose resources were removed (by us or by a concurrent cleaner).
    pub removed: u64,
    /// Dead nodes left half-removed by a cleaner that was itself killed (no details
    /// left, only a directory and a monitor), whose removal was finished here.
    pub finished: u64,
    /// Dead nodes that could not be removed: (node id, why).
    pub failed: Vec<(u128, String)>,
}

/// Remove the resources of every dead node under `config`.
///
/// A dead node without its details (a process killed while creating its node, or a
/// cleaner killed while removing one) is removed here, not by iceoryx2: iceoryx2
/// cleans such a node under its *global* configuration (the node's own is in the
/// details), so under rover's private root it found nothing, reported the node as
/// already cleaned up and left it, and every later pass and `rover up` met it again
/// (hundreds after a few storms, 50-160 ms per pass). See
/// [`remove_node_without_details`]. What still cannot be removed is returned in
/// `failed`, not logged: the caller says it once.
pub fn cleanup_dead_nodes(config: &Config) -> NodeCleanup {
    let mut out = NodeCleanup::default();
    for view in dead_nodes(config) {
        let id = view.id().value();
        let Some(name) = view.details().as_ref().map(|d| d.name().to_string()) else {
            match remove_node_without_details(config, view.id()) {
                Ok(true) => out.finished += 1,
                Ok(false) => {}
                Err(why) => out.failed.push((id, why)),
            }
            continue;
        };
        match view.try_remove_stale_resources() {
            Ok(()) | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {
                tracing::debug!(node = %name, "removed the iceoryx2 resources of a dead node");
                out.removed += 1;
            }
            // Its cleaner holds it; whether that one finishes is its business.
            Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {}
            Err(e) => out.failed.push((id, format!("{e:?}"))),
        }
    }
    out
}

fn dead_nodes(config: &Config) -> Vec<iceoryx2::node::DeadNodeView<IpcService>> {
    let mut dead = Vec::new();
    let listed = Node::<IpcService>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("cannot list iceoryx2 nodes: {e:?}");
    }
    dead
}

/// The directory of node `id` (`<root>/nodes/<id>`).
fn node_dir(config: &Config, id: u128) -> PathBuf {
    PathBuf::from(config.global.node_dir().to_string()).join(id.to_string())
}

/// The service hashes tagged in a node directory (`<prefix><hash>.service_tag`): the
/// services the node opened or was creating (iceoryx2 writes the tag before it
/// creates a service). None at all when the directory is gone (the node was removed
/// meanwhile); `None` when it cannot be read.
fn service_tags(config: &Config, dir: &Path) -> Option<Vec<String>> {
    let prefix = config.global.prefix.to_string();
    let suffix = config.global.node.service_tag_suffix.to_string();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Some(Vec::new()),
        Err(_) => return None,
    };
    Some(
        entries
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().into_string().ok()?;
                let hash = name.strip_prefix(&prefix)?.strip_suffix(&suffix)?;
                Some(hash.to_string())
            })
            .collect(),
    )
}

/// Remove dead node `id`, which has no details, under rover's `config`: under its
/// cleaner lock (no other process cleans it meanwhile), take it out of every service
/// it tags (iceoryx2's own removal of a node from a service, which also drops the
/// tag), then remove its directory; dropping the cleaner removes its monitor.
/// `Ok(false)`: another cleaner holds it, or it is gone already. A node that still
/// tags ports cannot be removed so: their resources are known only to iceoryx2's
/// cleanup of a node with details.
fn remove_node_without_details(
    config: &Config,
    id: &iceoryx2::identifiers::UniqueNodeId,
) -> Result<bool, String> {
    use iceoryx2::prelude::FileName;
    use iceoryx2::prelude::SemanticString;
    use iceoryx2::service::internal::ServiceInternal;
    use iceoryx2::service::service_hash::ServiceHash;
    use iceoryx2_cal::monitoring::{
        Monitoring, MonitoringBuilder, MonitoringCleaner, MonitoringCreateCleanerError,
    };
    use iceoryx2_cal::named_concept::{
        NamedConceptBuilder, NamedConceptConfiguration, NamedConceptMgmt,
    };
    type Mon = iceoryx2_cal::monitoring::file_lock::FileLockMonitoring;
    let dir = node_dir(config, id.value());
    let name = FileName::new(id.value().to_string().as_bytes()).map_err(|e| format!("{e:?}"))?;
    let mon_config = <Mon as NamedConceptMgmt>::Configuration::default()
        .prefix(&config.global.prefix)
        .suffix(&config.global.node.monitor_suffix)
        .path_hint(&config.global.node_dir());
    let cleaner = match <Mon as Monitoring>::Builder::new(&name)
        .config(&mon_config)
        .cleaner()
    {
        Ok(c) => c,
        Err(MonitoringCreateCleanerError::DoesNotExist) => return Ok(false),
        Err(MonitoringCreateCleanerError::AlreadyOwnedByAnotherInstance)
        | Err(MonitoringCreateCleanerError::IsBeingCleanedUpOrAnotherCleanerCrashedDuringCleanup) => {
            return Ok(false)
        }
        Err(e) => return Err(format!("its monitor: {e:?}")),
    };
    // Its ports: a port's resources are shared memory objects named after the port
    // (its data segment, its connections); a tag whose port left none refers to
    // nothing any more.
    let port_suffix = config.global.node.port_tag_suffix.to_string();
    let shm = shm_names(&config.global.prefix.to_string());
    for (file, port) in tagged(&dir, &config.global.prefix.to_string(), &port_suffix) {
        if shm.iter().any(|n| names_port(n, &port)) {
            cleaner.relinquish();
            return Err(format!(
                "it has no details and its port {port} still has shared memory"
            ));
        }
        if let Err(e) = remove_if_there(&file) {
            cleaner.relinquish();
            return Err(format!("removing {}: {e}", file.display()));
        }
    }
    let service_dir = PathBuf::from(config.global.service_dir().to_string());
    let service_suffix = config
        .global
        .service
        .static_config_storage_suffix
        .to_string();
    let tag_suffix = config.global.node.service_tag_suffix.to_string();
    for (file, hash) in tagged(&dir, &config.global.prefix.to_string(), &tag_suffix) {
        let service = service_dir.join(format!("{}{hash}{service_suffix}", config.global.prefix));
        if !service.exists() {
            // The service is gone: only the tag is left.
            if let Err(e) = remove_if_there(&file) {
                cleaner.relinquish();
                return Err(format!("removing {}: {e}", file.display()));
            }
            continue;
        }
        let Ok(hash) = ServiceHash::try_from(hash.as_str()) else {
            continue;
        };
        if let Err(e) = <rover_transport::IpcService as ServiceInternal<
            rover_transport::IpcService,
        >>::__internal_remove_node_from_service(id, &hash, config)
        {
            cleaner.relinquish();
            return Err(format!("removing it from service {hash}: {e:?}"));
        }
    }
    match std::fs::remove_dir_all(&dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => {
            cleaner.relinquish();
            return Err(format!("removing {}: {e}", dir.display()));
        }
    }
    drop(cleaner);
    Ok(true)
}

/// The files `<prefix><what><suffix>` of `dir`: (path, what).
fn tagged(dir: &Path, prefix: &str, suffix: &str) -> Vec<(PathBuf, String)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let what = name.strip_prefix(prefix)?.strip_suffix(suffix)?.to_string();
            Some((e.path(), what))
        })
        .collect()
}

fn remove_if_there(path: &Path) -> std::io::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// The names of the shared memory objects starting with `prefix`.
fn shm_names(prefix: &str) -> Vec<String> {
    std::fs::read_dir(SHM_DIR).map_or(Vec::new(), |entries| {
        entries
            .flatten()
            .filter_map(|e| e.file_name().into_string().ok())
            .filter(|n| n.starts_with(prefix))
            .collect()
    })
}

/// Whether shared memory object `name` belongs to port `port` (iceoryx2 names a
/// port's data segment `<prefix><port>.<kind>` and a connection
/// `<prefix><sender>_<receiver>.<kind>`).
fn names_port(name: &str, port: &str) -> bool {
    name.split(['_', '.']).any(|part| part == port)
}

/// Node directories no monitor refers to, with no service tag, unchanged for
/// `min_age`: left by a process killed while creating its node (iceoryx2 writes the
/// node's directory and details first, then the monitor that makes it a node; a
/// live creator does that within microseconds). iceoryx2 never lists them, so
/// nothing else removes them. Returns how many were removed.
pub fn cleanup_unfinished_node_dirs(
    config: &Config,
    min_age: Duration,
    failed: &mut Leftovers,
) -> u64 {
    let root = PathBuf::from(config.global.node_dir().to_string());
    let prefix = config.global.prefix.to_string();
    let suffix = config.global.node.monitor_suffix.to_string();
    let Ok(entries) = std::fs::read_dir(&root) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let Some(id) = e.file_name().to_str().and_then(|n| n.parse::<u128>().ok()) else {
            continue;
        };
        let Ok(meta) = e.metadata() else { continue };
        let old = meta
            .modified()
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age >= min_age);
        let monitor = root.join(format!("{prefix}{id}{suffix}"));
        // A monitor still in creation (write-only and empty, as its creator makes it
        // before it takes its lock) counts as none once old: its creator was killed
        // in between, iceoryx2 lists such a node as neither alive nor dead, and one
        // was left by about every storm.
        let unfinished_monitor = left_in_creation(&root, 0o200, min_age, |name, meta| {
            meta.len() == 0 && monitor.file_name().is_some_and(|m| m == name)
        });
        if !meta.is_dir() || !old || (monitor.exists() && unfinished_monitor.is_empty()) {
            continue;
        }
        if service_tags(config, &e.path()).is_none_or(|t| !t.is_empty()) {
            continue;
        }
        match std::fs::remove_dir_all(e.path()) {
            Ok(()) => removed += 1,
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
            Err(err) => failed.push((e.path().display().to_string(), err.to_string())),
        }
        if !unfinished_monitor.is_empty() {
            for end in ["", "_context", "_owner_lock"] {
                let f = root.join(format!("{prefix}{id}{suffix}{end}"));
                if let Err(err) = remove_if_there(&f) {
                    failed.push((f.display().to_string(), err.to_string()));
                }
            }
        }
    }
    if removed > 0 {
        tracing::info!("removed {removed} iceoryx2 node directories left by processes killed while creating their node");
    }
    removed
}

/// Remove the static service files (`<prefix><hash>.service`) still in iceoryx2's
/// initial state (owner read-write, not yet made read-only) whose creator is gone:
/// a process SIGKILLed while it was creating a service leaves the file so (often
/// empty), and every later open of the service fails with `HangsInCreation`,
/// forever. The creator is known to be gone when a dead node tags the service
/// (iceoryx2 writes a node's service tag before it creates the service) and no
/// other node does, or when no node at all tags it and the file is at least
/// `min_age` old (a live creator finishes within iceoryx2's creation timeout, which
/// `min_age` is at least). Returns how many were removed.
pub fn cleanup_services_of_dead_creators(
    config: &Config,
    min_age: Duration,
    failed: &mut Leftovers,
) -> u64 {
    use std::collections::HashSet;
    let started = std::time::SystemTime::now();
    let dir = PathBuf::from(config.global.service_dir().to_string());
    let prefix = config.global.prefix.to_string();
    let suffix = config
        .global
        .service
        .static_config_storage_suffix
        .to_string();
    // 0o600: iceoryx2's INIT_PERMISSIONS; a finished service file is 0o400.
    let in_creation = left_in_creation(&dir, 0o600, Duration::ZERO, |name, _| {
        name.starts_with(&prefix) && name.ends_with(&suffix)
    });
    if in_creation.is_empty() {
        return 0; // the common case: one directory read
    }
    let root = PathBuf::from(config.global.node_dir().to_string());
    let dead: HashSet<u128> = dead_nodes(config).iter().map(|v| v.id().value()).collect();
    let (mut by_dead, mut by_other) = (HashSet::new(), HashSet::new());
    let mut all_read = true;
    if let Ok(entries) = std::fs::read_dir(&root) {
        for e in entries.flatten() {
            let Some(id) = e.file_name().to_str().and_then(|n| n.parse::<u128>().ok()) else {
                continue;
            };
            if !e.file_type().is_ok_and(|t| t.is_dir()) {
                continue;
            }
            match service_tags(config, &e.path()) {
                Some(tags) if dead.contains(&id) => by_dead.extend(tags),
                Some(tags) => by_other.extend(tags),
                None => all_read = false,
            }
        }
    } else {
        all_read = false;
    }
    let mut removed = 0;
    for e in in_creation {
        let name = e.file_name().to_string_lossy().to_string();
        let hash = &name[prefix.len()..name.len() - suffix.len()];
        if by_other.contains(hash) {
            continue; // a live (or unknown) node tags it: maybe its creator
        }
        let orphan = if by_dead.contains(hash) {
            true
        } else {
            // No node tags it. Created before the tags were read (its creator's tag,
            // written first, would have been seen) and older than a live creation.
            let created_before = e
                .metadata()
                .and_then(|m| m.modified())
                .is_ok_and(|t| t + min_age <= started);
            all_read && created_before
        };
        if !orphan {
            continue;
        }
        let service = std::fs::read_to_string(e.path())
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("service_name"))
                    .map(String::from)
            })
            .unwrap_or_else(|| format!("{hash} (empty)"));
        match std::fs::remove_file(e.path()) {
            Ok(()) => {
                tracing::warn!(
                    "removed an iceoryx2 service left in creation by a dead process: {service}"
                );
                removed += 1;
            }
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
            Err(err) => failed.push((stuck_what(&e.path(), &service), err.to_string())),
        }
    }
    removed
}

/// How a service file that cannot be removed is named to the user.
fn stuck_what(path: &Path, service: &str) -> String {
    format!(
        "the service stuck in creation {} ({service})",
        path.display()
    )
}

/// Remove the static files of services of the namespace `service_prefix`
/// (`rover/<ns>/`) that are stuck in creation: a process SIGKILLed while it was
/// creating a service leaves the file in its initial state (owner read-write, not yet
/// made read-only), and every later open of the service then fails with
/// `HangsInCreation`, forever. Found by `rover soak`: a set whose executive was killed
/// inside `open_or_create` never recovered. A creator finishes in microseconds; a
/// file still in that state after `min_age` (at least iceoryx2's own creation
/// timeout) belongs to a dead one. The next `open_or_create` creates the service anew.
pub fn cleanup_stuck_services(
    config: &Config,
    service_prefix: &str,
    min_age: std::time::Duration,
    failed: &mut Leftovers,
) -> u64 {
    let dir = std::path::PathBuf::from(config.global.service_dir().to_string());
    let suffix = config
        .global
        .service
        .static_config_storage_suffix
        .to_string();
    let want = format!("service_name = \"{service_prefix}");
    let mut removed = 0;
    // 0o600: iceoryx2's INIT_PERMISSIONS; a finished service file is 0o400.
    for e in left_in_creation(&dir, 0o600, min_age, |name, _| name.ends_with(&suffix)) {
        let Ok(text) = std::fs::read_to_string(e.path()) else {
            continue;
        };
        if !text.contains(&want) {
            continue; // another set's (or another program's) service
        }
        let service = text
            .lines()
            .find(|l| l.starts_with("service_name"))
            .unwrap_or("?")
            .to_string();
        match std::fs::remove_file(e.path()) {
            Ok(()) => {
                tracing::warn!(
                    "removed an iceoryx2 service stuck in creation by a dead process: {service}"
                );
                removed += 1;
            }
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
            Err(err) => failed.push((stuck_what(&e.path(), &service), err.to_string())),
        }
    }
    removed
}

/// The regular files of `dir` that `wanted` (name, metadata) picks, still with
/// iceoryx2's initial permission `mode` and unchanged for at least `min_age`: what a
/// process killed while creating them leaves behind (a live creator finishes within
/// iceoryx2's creation timeout, which `min_age` is at least).
fn left_in_creation(
    dir: &std::path::Path,
    mode: u32,
    min_age: std::time::Duration,
    wanted: impl Fn(&str, &std::fs::Metadata) -> bool,
) -> Vec<std::fs::DirEntry> {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter(|e| {
            let Ok(meta) = e.metadata() else { return false };
            let name = e.file_name();
            let Some(name) = name.to_str() else {
                return false;
            };
            let old = meta
                .modified()
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_some_and(|age| age >= min_age);
            meta.is_file()
                && meta.permissions().mode() & 0o777 == mode
                && old
                && wanted(name, &meta)
        })
        .collect()
}

/// Where POSIX shared memory objects live on Linux.
const SHM_DIR: &str = "/dev/shm";

/// Remove iceoryx2 shared memory objects (`/dev/shm/<prefix>...`) that a process was
/// SIGKILLed while creating: created write-only (iceoryx2's initial permission) and
/// killed before it gave them a size. iceoryx2 0.10 waits for such an object to be
/// finished without its timeout (`MappingSizeIsZero` is retried every 1 ms, forever),
/// so every later open of it, the dead-node cleanup's included, hangs. Found by the
/// kill-any fault test: the executive killed 42 ms after start left a zero-size
/// `.connection`, and `rover up` spun on it until the test's 240 s limit, and so did
/// every later `rover up` of this user. A creator sizes the object right after
/// creating it; one still empty and write-only after `min_age` (at least iceoryx2's
/// creation timeout) belongs to a dead process, whichever program it was.
pub fn cleanup_unsized_shared_memory(
    config: &Config,
    min_age: std::time::Duration,
    failed: &mut Leftovers,
) -> u64 {
    cleanup_unsized_in(
        std::path::Path::new(SHM_DIR),
        &config.global.prefix.to_string(),
        min_age,
        failed,
    )
}

fn cleanup_unsized_in(
    dir: &std::path::Path,
    prefix: &str,
    min_age: std::time::Duration,
    failed: &mut Leftovers,
) -> u64 {
    let mut removed = 0;
    // 0o200: iceoryx2's INIT_PERMISSIONS for dynamic storage (owner write only).
    let empty = |name: &str, meta: &std::fs::Metadata| name.starts_with(prefix) && meta.len() == 0;
    for e in left_in_creation(dir, 0o200, min_age, empty) {
        let name = e.file_name();
        let name = name.to_string_lossy();
        match std::fs::remove_file(e.path()) {
            Ok(()) => {
                tracing::warn!("removed an iceoryx2 shared memory object left unsized by a dead process: {name}");
                removed += 1;
            }
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
            Err(err) => failed.push((
                format!("the unsized shared memory object {}", e.path().display()),
                err.to_string(),
            )),
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;
    use std::time::{Duration, SystemTime};

    /// A fake static service file in the real service directory.
    fn fake(
        dir: &std::path::Path,
        tag: &str,
        service: &str,
        mode: u32,
        age: Duration,
    ) -> std::path::PathBuf {
        let p = dir.join(format!(
            "iox2_rover_test_{tag}_{}.service",
            std::process::id()
        ));
        std::fs::write(
            &p,
            format!("service_hash = \"x\"\nservice_name = \"{service}\"\n"),
        )
        .unwrap();
        let f = std::fs::File::options().write(true).open(&p).unwrap();
        f.set_modified(SystemTime::now() - age).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        p
    }

    #[test]
    fn only_old_empty_write_only_objects_are_removed() {
        let dir = std::env::temp_dir().join(format!("rover-unsized-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = |name: &str, mode: u32, bytes: &[u8], age: Duration| {
            let p = dir.join(name);
            std::fs::write(&p, bytes).unwrap();
            let f = std::fs::File::options().write(true).open(&p).unwrap();
            f.set_modified(SystemTime::now() - age).unwrap();
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
            p
        };
        let old = Duration::from_secs(30);
        let stuck = file("iox2_a.connection", 0o200, b"", old);
        let young = file("iox2_b.connection", 0o200, b"", Duration::ZERO);
        let sized = file("iox2_c.connection", 0o200, b"x", old);
        let finished = file("iox2_d.connection", 0o600, b"", old);
        let foreign = file("other_e.connection", 0o200, b"", old);
        let removed = cleanup_unsized_in(&dir, "iox2_", Duration::from_secs(5), &mut Vec::new());
        let exists: Vec<bool> = [&stuck, &young, &sized, &finished, &foreign]
            .iter()
            .map(|p| p.exists())
            .collect();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(removed, 1);
        assert_eq!(exists, vec![false, true, true, true, true]);
    }

    #[test]
    fn only_old_unfinished_services_of_the_set_are_removed() {
        let config = rover_transport::ipc_config().unwrap().clone();
        let dir = std::path::PathBuf::from(config.global.service_dir().to_string());
        std::fs::create_dir_all(&dir).unwrap();
        let ns = format!("rover/stuck-test-{}/", std::process::id());
        let old = Duration::from_secs(30);
        let stuck = fake(&dir, "stuck", &format!("{ns}outcome"), 0o600, old);
        let young = fake(
            &dir,
            "young",
            &format!("{ns}command"),
            0o600,
            Duration::ZERO,
        );
        let done = fake(&dir, "done", &format!("{ns}progress"), 0o400, old);
        let other = fake(&dir, "other", "rover/another-set/outcome", 0o600, old);
        let removed = cleanup_stuck_services(&config, &ns, Duration::from_secs(5), &mut Vec::new());
        let exists: Vec<bool> = [&stuck, &young, &done, &other]
            .iter()
            .map(|p| p.exists())
            .collect();
        for p in [&stuck, &young, &done, &other] {
            let _ = std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o600));
            let _ = std::fs::remove_file(p);
        }
        assert_eq!(removed, 1);
        assert_eq!(exists, vec![false, true, true, true]);
    }
}
