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
