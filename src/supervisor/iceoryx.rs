//! Cleaning the iceoryx2 resources (shared memory, service registrations) of nodes whose
//! process died without releasing them (SIGKILL, a crash). iceoryx2 sees such a node as
//! `NodeState::Dead` as soon as the process is gone.

use iceoryx2::config::Config;
use iceoryx2::node::{NodeCleanupFailure, NodeState, NodeView};
use iceoryx2::prelude::{CallbackProgression, Node};
use rover_model::transport::IpcService;

/// What one cleanup pass did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeCleanup {
    /// Dead nodes whose resources were removed (by us or by a concurrent cleaner).
    pub removed: u64,
    /// Dead nodes that could not be removed (permissions, internal errors).
    pub failed: u64,
}

/// Remove the resources of every dead node under `config`.
pub fn cleanup_dead_nodes(config: &Config) -> NodeCleanup {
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
    let mut out = NodeCleanup::default();
    for view in dead {
        let name = view
            .details()
            .as_ref()
            .map(|d| d.name().to_string())
            .unwrap_or_else(|| "?".into());
        match view.try_remove_stale_resources() {
            Ok(())
            | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp)
            | Err(NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode) => {
                tracing::info!(node = %name, "removed the iceoryx2 resources of a dead node");
                out.removed += 1;
            }
            Err(e) => {
                tracing::warn!(node = %name, "cannot remove the resources of a dead node: {e:?}");
                out.failed += 1;
            }
        }
    }
    out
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
            Err(err) => tracing::warn!("cannot remove the stuck service {service}: {err}"),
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
pub fn cleanup_unsized_shared_memory(config: &Config, min_age: std::time::Duration) -> u64 {
    cleanup_unsized_in(
        std::path::Path::new(SHM_DIR),
        &config.global.prefix.to_string(),
        min_age,
    )
}

fn cleanup_unsized_in(dir: &std::path::Path, prefix: &str, min_age: std::time::Duration) -> u64 {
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
            Err(err) => {
                tracing::warn!("cannot remove the unsized shared memory object {name}: {err}")
            }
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
        let removed = cleanup_unsized_in(&dir, "iox2_", Duration::from_secs(5));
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
        let config = rover_model::transport::ipc_config().unwrap().clone();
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
        let removed = cleanup_stuck_services(&config, &ns, Duration::from_secs(5));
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
