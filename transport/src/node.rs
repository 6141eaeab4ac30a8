//! One iceoryx2 node per process, named after its role, and the iceoryx2
//! configuration every rover process shares.
//!
//! iceoryx2's own defaults put its registrations in `/tmp/iceoryx2/` and create its
//! global management segment (the node counter every node creation reads) in
//! `/dev/shm` with mode 0666: any local user could write into it, and every later
//! `rover up` of every user failed with `UnableToGenerateUniqueNodeId`. Rover's
//! configuration keeps every file iceoryx2 creates for it in a directory only this
//! user can enter ([`ipc_dir`]), and its service type keeps the global management
//! segment there too (a file, see `service.rs`). The shared memory objects left in
//! `/dev/shm` (payload segments, connections, event and service state) are created
//! owner read-write only by iceoryx2.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::PathBuf;
use std::sync::OnceLock;

use iceoryx2::prelude::*;

use super::error::ipc;
use super::{IpcService, Role, TransportError};

pub type IpcNode = Node<IpcService>;

/// Create the process's node. iceoryx2's own signal handling is disabled: each role
/// installs signal-hook handlers and checks its stop flag in its main loop (a signal
/// interrupts a blocking wait, so it is seen at once).
pub fn create_node(role: Role) -> Result<IpcNode, TransportError> {
    create_named_node(role.name())
}

/// [`create_node`] with any node name (the supervisor's fault-test roles).
pub fn create_named_node(name: &str) -> Result<IpcNode, TransportError> {
    let name = NodeName::new(name).map_err(ipc("node name"))?;
    NodeBuilder::new()
        .name(&name)
        .config(ipc_config()?)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<IpcService>()
        .map_err(ipc("node create"))
}

/// Environment variable naming another private directory for the sets (see
/// [`ipc_dir`]): sets under different directories do not see each other's nodes and
/// services (the fault tests give a set that plants leftovers its own).
pub const IPC_DIR_ENV: &str = "ROVER_IPC_DIR";

/// The private directory of this user's rover process sets: `$ROVER_IPC_DIR`, or
/// `/dev/shm/rover-<uid>/`; mode 0700. Every set of the user shares it (the
/// supervisor cleans the leftovers of dead nodes of earlier sets in it).
///
/// It is on tmpfs: iceoryx2 writes and fsyncs a file for a node's details and for
/// each service and port a process opens (10-30 per role). Under `/tmp` on a disk
/// that was 4-12 ms per fsync on a busy machine, 40-360 ms per start of a role,
/// which a kill storm (a kill every 30-100 ms) never let any role finish.
pub fn ipc_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os(IPC_DIR_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(dir);
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    PathBuf::from(format!("/dev/shm/rover-{uid}"))
}

/// The iceoryx2 configuration of every rover process: the global one (iceoryx2's
/// defaults or the user's `iceoryx2.toml`) with its root in [`ipc_dir`], which is
/// created on first use and refused when it is not this user's alone (another user
/// could have created it to read or corrupt the set's files).
pub fn ipc_config() -> Result<&'static Config, TransportError> {
    static CONFIG: OnceLock<Result<Config, TransportError>> = OnceLock::new();
    CONFIG
        .get_or_init(|| {
            let dir = ipc_dir();
            private_dir(&dir)?;
            let root = format!("{}/iceoryx2/", dir.display());
            let root = Path::new(root.as_bytes()).map_err(ipc("root path"))?;
            let mut config = Config::global_config().clone();
            config.global.set_root_path(&root);
            // The supervisor cleans the dead nodes (at the set's start, after each
            // death, at its stop). A node that does it too when it is created or
            // dropped made every start of a role scan every dead node of the user
            // (50-160 ms with a few hundred, competing with the supervisor for each
            // one), so a role killed every few hundred ms never reached its main
            // loop. Opening a service still removes that service's dead nodes.
            config.global.node.cleanup_dead_nodes_on_creation = false;
            config.global.node.cleanup_dead_nodes_on_destruction = false;
            Ok(config)
        })
        .as_ref()
        .map_err(Clone::clone)
}

/// Create `dir` (mode 0700) or check that the one there is a directory (not a
/// symbolic link) of this user that nobody else can enter.
fn private_dir(dir: &std::path::Path) -> Result<(), TransportError> {
    let unsafe_dir = |detail: String| TransportError::PrivateDir {
        path: dir.display().to_string(),
        detail,
    };
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(unsafe_dir(format!("cannot create it: {e}"))),
    }
    let meta = std::fs::symlink_metadata(dir).map_err(|e| unsafe_dir(e.to_string()))?;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    if !meta.file_type().is_dir() {
        return Err(unsafe_dir("it is not a directory".into()));
    }
    if meta.uid() != uid {
        return Err(unsafe_dir(format!(
            "it belongs to uid {}, not to this user (uid {uid})",
            meta.uid()
        )));
    }
    if meta.mode() & 0o077 != 0 {
        // Ours, only too open (created by hand, or under another umask): close it.
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| unsafe_dir(format!("cannot make it private: {e}")))?;
    }
    Ok(())
}
