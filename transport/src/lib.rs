//! The iceoryx2 plumbing shared by every process (docs/architecture.md): service names
//! under a per-run namespace, node creation, the waiting strategies, and small typed
//! ports for each message of [`crate::msg`].
//!
//! Waking: a subscriber or server has no event of its own, so every receiving
//! process owns one *wake* event service (`event/<role>`); a sender notifies the
//! receiver's wake event right after sending. The receiver polls its ports, and
//! between polls waits on that ONE listener according to its [`WaitMode`]. The
//! event is a futex in shared memory ([`IpcService`], `futex.rs`), waited on with
//! a timeout, so no WaitSet is needed and a dead peer costs a waiter its timeout.

pub mod msg;

mod decision;
mod error;
mod futex;
mod library;
mod names;
mod node;
mod pubsub;
mod role;
mod service;
pub mod store;
mod wait;

pub use decision::{DecisionClient, DecisionServer, PendingDecision};
pub use error::TransportError;
pub use library::{LibraryPublisher, LibrarySample, LibrarySubscriber};
pub use names::{Namespace, Role};
pub use node::{create_named_node, create_node, ipc_config, ipc_dir, IpcNode, IPC_DIR_ENV};
pub use pubsub::{Receiver, Sender, Topic};
pub use role::{
    push_flag, push_path, RoleArgs, RoleCommandLine, RoleStart, RoleStartError, StopFlag,
};
pub use service::IpcService;
pub use wait::{
    polls_in_busy_set, WaitMode, WaitSession, Waiter, Waker, BUSY_POLLERS, DEFAULT_SPIN,
};
