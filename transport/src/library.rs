//! The library in shared memory: a dynamic `[u8]` publish-subscribe sample (history 1)
//! whose payload is the library blob and whose user header is a
//! [`LibraryHeaderMsg`]. The controller (and the executive, for its fallback) keeps
//! the received sample and reads the tables where they lie.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use super::error::ipc;
use super::{IpcNode, IpcService, Namespace, Role, TransportError, Waker};
use crate::msg::LibraryHeaderMsg;

const SERVICE: &str = "library";
/// Blob alignment in shared memory (the library's table alignment).
pub const LIBRARY_ALIGN: usize = 64;

pub type LibrarySample = Sample<IpcService, [u8], LibraryHeaderMsg>;

type Factory = iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    IpcService,
    [u8],
    LibraryHeaderMsg,
>;

fn open_service(node: &IpcNode, ns: &Namespace) -> Result<Factory, TransportError> {
    let align = Alignment::new(LIBRARY_ALIGN).ok_or(TransportError::Ipc {
        op: "alignment",
        detail: "64 is not a power of two".into(),
    })?;
    node.service_builder(&ns.service(SERVICE)?)
        .publish_subscribe::<[u8]>()
        .user_header::<LibraryHeaderMsg>()
        .payload_alignment(align)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(2)
        .enable_safe_overflow(true)
        .max_publishers(2)
        .max_subscribers(4)
        .max_nodes(32)
        .open_or_create()
        .map_err(ipc("library service open"))
}

/// The compiler's (or the latency harness's) side.
#[derive(Debug)]
pub struct LibraryPublisher {
    publisher: Publisher<IpcService, [u8], LibraryHeaderMsg>,
    wakers: Vec<Waker>,
}

impl LibraryPublisher {
    /// `initial_max_bytes`: the first sample size to reserve; larger libraries grow the
    /// segment (power of two).
    pub fn open(
        node: &IpcNode,
        ns: &Namespace,
        initial_max_bytes: usize,
    ) -> Result<Self, TransportError> {
        let service = open_service(node, ns)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(initial_max_bytes.max(4096))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(1)
            .create()
            .map_err(ipc("library publisher create"))?;
        let wakers = [Role::Controller, Role::Executive]
            .iter()
            .map(|&r| Waker::open(node, ns, r))
            .collect::<Result<_, _>>()?;
        Ok(LibraryPublisher { publisher, wakers })
    }

    /// Loan `len` bytes of shared memory, let `fill` write the blob in place, then
    /// send it with `header` and wake the controller and the executive.
    pub fn publish<E>(
        &self,
        header: LibraryHeaderMsg,
        len: usize,
        fill: impl FnOnce(&mut [u8]) -> Result<(), E>,
    ) -> Result<Result<(), E>, TransportError> {
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(ipc("library loan"))?;
        *sample.user_header_mut() = header;
        if let Err(e) = fill(sample.payload_mut()) {
            return Ok(Err(e));
        }
        sample.send().map_err(ipc("library send"))?;
        for w in &self.wakers {
            let _ = w.wake();
        }
        Ok(Ok(()))
    }

    /// Publish a copy of `blob`.
    pub fn publish_bytes(
        &self,
        header: LibraryHeaderMsg,
        blob: &[u8],
    ) -> Result<(), TransportError> {
        self.publish::<()>(header, blob.len(), |buf| {
            buf.copy_from_slice(blob);
            Ok(())
        })?
        .map_err(|_| TransportError::Ipc {
            op: "library fill",
            detail: "copy failed".into(),
        })
    }

    /// Hand the history sample to subscribers that connected since the last send.
    pub fn update_connections(&self) -> Result<(), TransportError> {
        self.publisher
            .update_connections()
            .map_err(ipc("library update connections"))
    }
}

/// The controller's / executive's side.
#[derive(Debug)]
pub struct LibrarySubscriber {
    subscriber: Subscriber<IpcService, [u8], LibraryHeaderMsg>,
}

impl LibrarySubscriber {
    pub fn open(node: &IpcNode, ns: &Namespace) -> Result<Self, TransportError> {
        let service = open_service(node, ns)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(ipc("library subscriber create"))?;
        Ok(LibrarySubscriber { subscriber })
    }

    /// The newest library sample waiting, if any. At most one received sample is
    /// held here at a time (plus the one the caller keeps in force), so two borrowed
    /// samples per subscriber are enough however many arrive.
    pub fn latest(&self) -> Result<Option<LibrarySample>, TransportError> {
        let mut last = None;
        while self.has_data()? {
            drop(last.take());
            last = self.subscriber.receive().map_err(ipc("library receive"))?;
        }
        Ok(last)
    }

    pub fn has_data(&self) -> Result<bool, TransportError> {
        self.subscriber
            .has_samples()
            .map_err(ipc("library has samples"))
    }
}
