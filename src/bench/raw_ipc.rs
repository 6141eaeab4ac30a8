//! The transport's floor: a bare iceoryx2 request/response round trip between two
//! processes, with the decision service's payload types and the same three waiting
//! modes, and no work on the answering side beyond echoing the sequence number.
//!
//! Each direction has an event service beside the request/response service: the
//! requester notifies `…/req` after sending, the server notifies `…/resp` after
//! answering, and each side waits on its one listener with a timed wait, exactly as
//! the process set's `Waiter` does. Generic over the service type: the process
//! set's [`IpcService`] (futex event) is the floor the decision path is held to;
//! `ipc::Service` (iceoryx2's default Unix-datagram event) is measured beside it
//! in the blocking mode to show what the event costs. Busy mode sends no events
//! (nobody sleeps), as a busy-polling transport would.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;
pub use rover_transport::IpcService;

use super::payload::Exchange;
use super::wait::WaitMode;

/// How long the server sleeps in a WaitSet before it looks at its stop flag.
const STOP_POLL: Duration = Duration::from_millis(100);

fn name(ns: &str, leaf: &str) -> Result<ServiceName> {
    let s = format!("rover-bench/{ns}/raw/{leaf}");
    ServiceName::new(&s).map_err(|e| anyhow::anyhow!("service name {s}: {e:?}"))
}

/// Sleep on `listener` until a wake-up or `timeout` (consumes the wake-ups).
fn block<S: Service>(listener: &Listener<S>, timeout: Duration) -> Result<()> {
    match listener.timed_wait(|_| {}, timeout) {
        Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(anyhow::anyhow!("listener wait: {e:?}")),
    }
}

fn node<S: Service>() -> Result<Node<S>> {
    NodeBuilder::new()
        // The bench handles its own stop (stdin EOF); SIGTERM keeps its default.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| anyhow::anyhow!("iceoryx2 node: {e:?}"))
}

struct Events<S: Service> {
    notifier: Notifier<S>,
    listener: Listener<S>,
}

fn events<S: Service>(node: &Node<S>, ns: &str, listen: &str, notify: &str) -> Result<Events<S>> {
    let l = node
        .service_builder(&name(ns, listen)?)
        .event()
        .event_id_max_value(1)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("event service {listen}: {e:?}"))?;
    let n = node
        .service_builder(&name(ns, notify)?)
        .event()
        .event_id_max_value(1)
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("event service {notify}: {e:?}"))?;
    Ok(Events {
        listener: l
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("listener: {e:?}"))?,
        notifier: n
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("notifier: {e:?}"))?,
    })
}

/// The bare answering side, run by `rover bench latency-peer --kind iceoryx2`.
/// Returns when `stop` is set.
pub fn serve<S: Service, E: Exchange>(
    ns: &str,
    mode: WaitMode,
    spin: Duration,
    stop: &AtomicBool,
) -> Result<()> {
    let node = node::<S>()?;
    let svc = node
        .service_builder(&name(ns, "rr")?)
        .request_response::<E::Req, E::Resp>()
        .open_or_create()
        .map_err(|e| anyhow::anyhow!("request/response service: {e:?}"))?;
    let server: Server<S, E::Req, (), E::Resp, ()> = svc
        .server_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("server: {e:?}"))?;
    let ev = events(&node, ns, "req", "resp")?;

    // Answer everything that is there; true if anything was.
    let drain = || -> Result<bool> {
        let mut any = false;
        while let Some(req) = server
            .receive()
            .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
        {
            req.send_copy(E::answer(req.payload()))
                .map_err(|e| anyhow::anyhow!("respond: {e:?}"))?;
            any = true;
            if mode.needs_wakeup() {
                ev.notifier
                    .notify()
                    .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
            }
        }
        Ok(any)
    };
    let budget = mode.spin_budget(spin);
    while !stop.load(Ordering::Relaxed) {
        // Poll phase (busy: forever, spin: bounded, block: none).
        if let Some(b) = budget {
            let t0 = Instant::now();
            let mut idle = 0u32;
            loop {
                if drain()? {
                    break;
                }
                std::hint::spin_loop();
                idle = idle.wrapping_add(1);
                // Look at the clock/stop flag only now and then: they cost more than a poll.
                if idle.is_multiple_of(256) && (t0.elapsed() >= b || stop.load(Ordering::Relaxed)) {
                    break;
                }
            }
            if b == Duration::MAX || drain()? {
                continue;
            }
        }
        // Block phase: sleep until the requester's event (or the stop poll).
        block(&ev.listener, STOP_POLL)?;
        drain()?;
    }
    Ok(())
}

/// The requesting side: round trips waiting as `mode` says.
pub struct RawClient<S: Service, E: Exchange> {
    client: Client<S, E::Req, (), E::Resp, ()>,
    ev: Events<S>,
    mode: WaitMode,
    spin: Duration,
    _node: Node<S>,
}

impl<S: Service, E: Exchange> RawClient<S, E> {
    /// Open the services and wait (up to `timeout`) until a server answers.
    pub fn connect(ns: &str, mode: WaitMode, spin: Duration, timeout: Duration) -> Result<Self> {
        let node = node::<S>()?;
        let svc = node
            .service_builder(&name(ns, "rr")?)
            .request_response::<E::Req, E::Resp>()
            .open_or_create()
            .map_err(|e| anyhow::anyhow!("request/response service: {e:?}"))?;
        let client = svc
            .client_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("client: {e:?}"))?;
        let ev = events(&node, ns, "resp", "req")?;
        let me = Self {
            client,
            ev,
            mode,
            spin,
            _node: node,
        };
        let t0 = Instant::now();
        let mut seq = u64::MAX / 2;
        loop {
            seq += 1;
            match me.one(seq, Duration::from_millis(50)) {
                Ok(()) => break,
                Err(e) if t0.elapsed() > timeout => {
                    return Err(e).context("raw iceoryx2 peer never answered")
                }
                Err(_) => {}
            }
        }
        Ok(me)
    }

    fn one(&self, seq: u64, timeout: Duration) -> Result<()> {
        let pending = self
            .client
            .send_copy(E::request(seq))
            .map_err(|e| anyhow::anyhow!("send request: {e:?}"))?;
        if self.mode.needs_wakeup() {
            self.ev
                .notifier
                .notify()
                .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        }
        let check = || -> Result<bool> {
            match pending
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                Some(resp) if E::seq_of(&resp) == seq => Ok(true),
                Some(resp) => bail!("raw iceoryx2: answer {} to request {seq}", E::seq_of(&resp)),
                None => Ok(false),
            }
        };
        let t0 = Instant::now();
        // Poll phase: forever (busy), bounded (spin) or a single look (block).
        let budget = self.mode.spin_budget(self.spin).unwrap_or(Duration::ZERO);
        let mut n = 0u32;
        loop {
            if check()? {
                return Ok(());
            }
            if budget.is_zero() {
                break;
            }
            n = n.wrapping_add(1);
            // The clock costs more than a poll: look at it now and then.
            if n.is_multiple_of(64) {
                let el = t0.elapsed();
                if el > timeout {
                    bail!("raw iceoryx2: no answer within {timeout:?}");
                }
                if el >= budget {
                    break;
                }
            }
            std::hint::spin_loop();
        }
        if !self.mode.needs_wakeup() {
            bail!("raw iceoryx2: busy mode has no event to block on");
        }
        // Block phase: the server's event, re-checking the port after each wake.
        loop {
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                bail!("raw iceoryx2: no answer within {timeout:?}");
            }
            block(&self.ev.listener, left)?;
            if check()? {
                return Ok(());
            }
        }
    }
}

impl<S: Service, E: Exchange> super::lane::RoundTrip for RawClient<S, E> {
    fn batch(
        &mut self,
        first: u64,
        n: usize,
        gap: Option<Duration>,
        sample: &mut dyn FnMut(Duration),
    ) -> Result<()> {
        for seq in first..first + n as u64 {
            if let Some(g) = gap {
                std::thread::sleep(g);
            }
            let t = Instant::now();
            self.one(seq, Duration::from_secs(5))?;
            sample(t.elapsed());
        }
        Ok(())
    }
}
