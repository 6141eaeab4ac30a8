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

/// The private directory of this user's rover process sets: `/tmp/rover-<uid>/`,
/// mode 0700. Every set of the user shares it (the supervisor cleans the leftovers of
/// dead nodes of earlier sets in it).
pub fn ipc_dir() -> PathBuf {
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    PathBuf::from(format!("/tmp/rover-{uid}"))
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
