//! The iceoryx2 plumbing shared by every process (DESIGN section 5): service names
//! under a per-run namespace, node creation, the waiting strategies, and small typed
//! ports for each message of [`crate::msg`].
//!
//! Waking: a subscriber or server cannot be attached to a WaitSet, so every receiving
//! process owns one *wake* event service (`event/<role>`); a sender notifies the
//! receiver's wake event right after sending. The receiver polls its ports, and
//! between polls waits according to its [`WaitMode`].

mod decision;
mod error;
mod library;
mod names;
mod node;
mod pubsub;
mod role;
pub mod store;
mod wait;

pub use decision::{DecisionClient, DecisionServer, PendingDecision};
pub use error::TransportError;
pub use library::{LibraryPublisher, LibrarySample, LibrarySubscriber};
pub use names::{Namespace, Role};
pub use node::{create_node, IpcNode};
pub use pubsub::{Receiver, Sender, Topic};
pub use role::{RoleArgs, StopFlag};
pub use wait::{set_process_wait_mode, WaitMode, WaitSession, Waiter, Waker, DEFAULT_SPIN};
