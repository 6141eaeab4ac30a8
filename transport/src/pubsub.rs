//! Typed publish-subscribe ports for the fixed-size messages, with fixed QoS per topic
//! so every opener agrees with the creator.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::error::ipc;
use super::{IpcNode, IpcService, Namespace, Role, TransportError, Waker};

/// A topic: its service name, history and buffer.
#[derive(Debug, Clone, Copy)]
pub struct Topic {
    pub name: &'static str,
    pub history: usize,
    pub buffer: usize,
}

impl Topic {
    pub const COMMAND: Topic = Topic {
        name: "command",
        history: 0,
        buffer: 16,
    };
    pub const OUTCOME: Topic = Topic {
        name: "outcome",
        history: 0,
        buffer: 16,
    };
    pub const PROGRESS: Topic = Topic {
        name: "progress",
        history: 1,
        buffer: 4,
    };
    pub const UPLINK: Topic = Topic {
        name: "uplink",
        history: 1,
        buffer: 4,
    };
    pub const ACK: Topic = Topic {
        name: "compiler-ack",
        history: 1,
        buffer: 4,
    };
    pub const TELEMETRY: Topic = Topic {
        name: "telemetry",
        history: 1,
        buffer: 4,
    };
}

type Factory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<IpcService, T, ()>;

fn open_topic<T>(node: &IpcNode, ns: &Namespace, topic: Topic) -> Result<Factory<T>, TransportError>
where
    T: std::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    node.service_builder(&ns.service(topic.name)?)
        .publish_subscribe::<T>()
        .history_size(topic.history)
        .subscriber_max_buffer_size(topic.buffer)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true)
        .max_publishers(8)
        .max_subscribers(16)
        .max_nodes(32)
        .open_or_create()
        .map_err(ipc("publish-subscribe service open"))
}

/// Publishes `T` and wakes the receiving roles.
#[derive(Debug)]
pub struct Sender<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    publisher: Publisher<IpcService, T, ()>,
    wakers: Vec<Waker>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    pub fn open(
        node: &IpcNode,
        ns: &Namespace,
        topic: Topic,
        wake: &[Role],
    ) -> Result<Self, TransportError> {
        let service = open_topic::<T>(node, ns, topic)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(ipc("publisher create"))?;
        let wakers = wake
            .iter()
            .map(|&r| Waker::open(node, ns, r))
            .collect::<Result<_, _>>()?;
        Ok(Sender { publisher, wakers })
    }

    /// Send a copy of `msg` and wake the receivers.
    pub fn send(&self, msg: &T) -> Result<(), TransportError> {
        self.publisher.send_copy(*msg).map_err(ipc("send"))?;
        for w in &self.wakers {
            let _ = w.wake();
        }
        Ok(())
    }

    /// Connect subscribers that appeared since the last send (a late or restarted
    /// subscriber gets the history only then).
    pub fn update_connections(&self) -> Result<(), TransportError> {
        self.publisher
            .update_connections()
            .map_err(ipc("update connections"))
    }
}

/// Receives copies of `T`.
#[derive(Debug)]
pub struct Receiver<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    subscriber: Subscriber<IpcService, T, ()>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    pub fn open(node: &IpcNode, ns: &Namespace, topic: Topic) -> Result<Self, TransportError> {
        let service = open_topic::<T>(node, ns, topic)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(ipc("subscriber create"))?;
        Ok(Receiver { subscriber })
    }

    /// The next message, copied out of shared memory (they are small).
    pub fn try_recv(&self) -> Result<Option<T>, TransportError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ipc("receive"))?
            .map(|s| *s.payload()))
    }

    /// Whether a message is waiting (cheap; for busy polling).
    pub fn has_data(&self) -> Result<bool, TransportError> {
        self.subscriber.has_samples().map_err(ipc("has samples"))
    }
}
