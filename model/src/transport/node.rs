//! One iceoryx2 node per process, named after its role.

use iceoryx2::prelude::*;

use super::error::ipc;
use super::{IpcService, Role, TransportError};

pub type IpcNode = Node<IpcService>;

/// Create the process's node. iceoryx2's own signal handling is disabled: each role
/// installs signal-hook handlers and checks its stop flag in its main loop (a signal
/// interrupts a blocking wait, so it is seen at once).
pub fn create_node(role: Role) -> Result<IpcNode, TransportError> {
    let name = NodeName::new(role.name()).map_err(ipc("node name"))?;
    NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<IpcService>()
        .map_err(ipc("node create"))
}
