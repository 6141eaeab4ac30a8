//! Decisions: request/response between the executive (client) and the controller
//! (server). The client wakes the controller's event after sending; the server wakes
//! `event/decision-response` after answering.

use std::time::Duration;

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;

use super::error::ipc;
use super::{IpcNode, IpcService, Namespace, Role, TransportError, WaitMode, Waiter, Waker};
use crate::msg::{DecisionRequest, DecisionResponse};

const SERVICE: &str = "decision";
const RESPONSE_EVENT: &str = "event/decision-response";

type Factory = iceoryx2::service::port_factory::request_response::PortFactory<
    IpcService,
    DecisionRequest,
    (),
    DecisionResponse,
    (),
>;

fn open_service(node: &IpcNode, ns: &Namespace) -> Result<Factory, TransportError> {
    node.service_builder(&ns.service(SERVICE)?)
        .request_response::<DecisionRequest, DecisionResponse>()
        .max_active_requests_per_client(4)
        .max_response_buffer_size(4)
        .max_servers(4)
        .max_clients(16)
        .max_nodes(32)
        .enable_safe_overflow_for_requests(true)
        .enable_safe_overflow_for_responses(true)
        .open_or_create()
        .map_err(ipc("request-response service open"))
}

/// The executive's (or the latency harness's) side.
#[derive(Debug)]
pub struct DecisionClient {
    client: Client<IpcService, DecisionRequest, (), DecisionResponse, ()>,
    controller: Waker,
    waiter: Waiter,
}

/// A request in flight.
pub struct PendingDecision {
    pending: PendingResponse<IpcService, DecisionRequest, (), DecisionResponse, ()>,
    seq: u64,
}

impl PendingDecision {
    /// The answer, if it has arrived (answers to other sequence numbers are dropped).
    pub fn try_take(&self) -> Result<Option<DecisionResponse>, TransportError> {
        while let Some(r) = self.pending.receive().map_err(ipc("receive response"))? {
            let r = *r.payload();
            if r.seq == self.seq {
                return Ok(Some(r));
            }
        }
        Ok(None)
    }
}

impl DecisionClient {
    pub fn open(
        node: &IpcNode,
        ns: &Namespace,
        wait: WaitMode,
        spin: Duration,
    ) -> Result<Self, TransportError> {
        let service = open_service(node, ns)?;
        let client = service
            .client_builder()
            .create()
            .map_err(ipc("client create"))?;
        let controller = Waker::open(node, ns, Role::Controller)?;
        Ok(DecisionClient {
            client,
            controller,
            waiter: Waiter::open_named(node, ns, RESPONSE_EVENT, wait, spin)?,
        })
    }

    /// Send a request and wake the controller.
    pub fn send(&self, req: &DecisionRequest) -> Result<PendingDecision, TransportError> {
        let pending = self.client.send_copy(*req).map_err(ipc("send request"))?;
        let _ = self.controller.wake();
        Ok(PendingDecision {
            pending,
            seq: req.seq,
        })
    }

    /// Wait for the answer of `pending` until `deadline` (from now) has passed.
    pub fn wait(
        &self,
        pending: &PendingDecision,
        deadline: Duration,
    ) -> Result<DecisionResponse, TransportError> {
        self.waiter
            .wait_for(deadline, || pending.try_take())?
            .ok_or(TransportError::Timeout(deadline))
    }

    /// Round trip: send, then wait at most `deadline`.
    pub fn decide(
        &mut self,
        req: &DecisionRequest,
        deadline: Duration,
    ) -> Result<DecisionResponse, TransportError> {
        let pending = self.send(req)?;
        self.wait(&pending, deadline)
    }
}

/// The controller's side.
#[derive(Debug)]
pub struct DecisionServer {
    server: Server<IpcService, DecisionRequest, (), DecisionResponse, ()>,
    responded: Waker,
}

impl DecisionServer {
    pub fn open(node: &IpcNode, ns: &Namespace) -> Result<Self, TransportError> {
        let service = open_service(node, ns)?;
        let server = service
            .server_builder()
            .create()
            .map_err(ipc("server create"))?;
        Ok(DecisionServer {
            server,
            responded: Waker::open_named(node, ns, RESPONSE_EVENT)?,
        })
    }

    pub fn has_requests(&self) -> Result<bool, TransportError> {
        self.server.has_requests().map_err(ipc("has requests"))
    }

    /// Answer every pending request with `decide`; returns how many were answered.
    pub fn serve(
        &self,
        mut decide: impl FnMut(&DecisionRequest) -> DecisionResponse,
    ) -> Result<usize, TransportError> {
        let mut n = 0;
        while let Some(active) = self.server.receive().map_err(ipc("receive request"))? {
            let resp = decide(active.payload());
            // The client may have given up (deadline) and dropped its request.
            let _ = active.send_copy(resp);
            n += 1;
        }
        if n > 0 {
            let _ = self.responded.wake();
        }
        Ok(n)
    }
}
