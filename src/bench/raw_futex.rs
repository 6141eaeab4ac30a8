//! EXPERIMENT: the raw request/response floor of the blocking mode when the wake-up
//! event is a shared-memory semaphore ([`FutexIpc`]) instead of iceoryx2's default
//! Unix-datagram event. Same payloads and protocol as `raw_ipc`; both sides wait in
//! the listener itself (a semaphore cannot join a WaitSet), with `blocking_wait`
//! (sem_wait): iceoryx2's `timed_wait` on a semaphore is an adaptive spin/sleep
//! loop, which would make this look fast by burning CPU. A blocking wait has no
//! timeout, so the harness stops the server by notifying it (see `serve`), and a
//! client only waits while its server process is alive and answering.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;

use super::futex_service::FutexIpc;
use super::lane::{simple_batch, RoundTrip};
use super::payload::Exchange;

fn name(ns: &str, leaf: &str) -> Result<ServiceName> {
    let s = format!("rover-bench/{ns}/futex/{leaf}");
    ServiceName::new(&s).map_err(|e| anyhow::anyhow!("service name {s}: {e:?}"))
}

fn err<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> anyhow::Error {
    move |e| anyhow::anyhow!("{what}: {e:?}")
}

struct Ports {
    node: Node<FutexIpc>,
    notifier: Notifier<FutexIpc>,
    listener: Listener<FutexIpc>,
}

fn ports(ns: &str, listen: &str, notify: &str) -> Result<Ports> {
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<FutexIpc>()
        .map_err(err("node"))?;
    let l = node
        .service_builder(&name(ns, listen)?)
        .event()
        .open_or_create()
        .map_err(err("event service"))?;
    let n = node
        .service_builder(&name(ns, notify)?)
        .event()
        .open_or_create()
        .map_err(err("event service"))?;
    Ok(Ports {
        listener: l.listener_builder().create().map_err(err("listener"))?,
        notifier: n.notifier_builder().create().map_err(err("notifier"))?,
        node,
    })
}

/// Wake the server of `ns` (from another thread: its own node and notifier), so a
/// server blocked in `blocking_wait` sees its stop flag.
pub fn wake_server(ns: &str) -> Result<()> {
    let p = ports(ns, "resp", "req")?;
    p.notifier.notify().map_err(err("notify"))?;
    Ok(())
}

/// The bare answering side (`rover bench latency-peer --kind futex`), blocking only.
pub fn serve<E: Exchange>(ns: &str, stop: &AtomicBool) -> Result<()> {
    let p = ports(ns, "req", "resp")?;
    let svc = p
        .node
        .service_builder(&name(ns, "rr")?)
        .request_response::<E::Req, E::Resp>()
        .open_or_create()
        .map_err(err("request/response service"))?;
    let server: Server<FutexIpc, E::Req, (), E::Resp, ()> =
        svc.server_builder().create().map_err(err("server"))?;
    while !stop.load(Ordering::Relaxed) {
        p.listener.blocking_wait(|_| {}).map_err(err("wait"))?;
        while let Some(req) = server.receive().map_err(err("receive"))? {
            req.send_copy(E::answer(req.payload()))
                .map_err(err("respond"))?;
            p.notifier.notify().map_err(err("notify"))?;
        }
    }
    Ok(())
}

pub struct FutexClient<E: Exchange> {
    client: Client<FutexIpc, E::Req, (), E::Resp, ()>,
    p: Ports,
}

impl<E: Exchange> FutexClient<E> {
    pub fn connect(ns: &str, timeout: Duration) -> Result<Self> {
        let p = ports(ns, "resp", "req")?;
        let svc = p
            .node
            .service_builder(&name(ns, "rr")?)
            .request_response::<E::Req, E::Resp>()
            .open_or_create()
            .map_err(err("request/response service"))?;
        let client = svc.client_builder().create().map_err(err("client"))?;
        let me = Self { client, p };
        let t0 = Instant::now();
        let mut seq = u64::MAX / 2;
        loop {
            seq += 1;
            match me.one(seq, Duration::from_millis(50)) {
                Ok(()) => return Ok(me),
                Err(e) if t0.elapsed() > timeout => {
                    return Err(e).context("futex peer never answered")
                }
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }

    fn one(&self, seq: u64, timeout: Duration) -> Result<()> {
        let pending = self
            .client
            .send_copy(E::request(seq))
            .map_err(err("send request"))?;
        // A request no server received would be waited for forever (no timeout).
        if pending.number_of_server_connections() == 0 {
            bail!("futex: no server connected yet");
        }
        self.p.notifier.notify().map_err(err("notify"))?;
        let t0 = Instant::now();
        loop {
            match pending.receive().map_err(err("receive"))? {
                Some(r) if E::seq_of(&r) == seq => return Ok(()),
                Some(r) => bail!("futex: answer {} to request {seq}", E::seq_of(&r)),
                None => {}
            }
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                bail!("futex: no answer within {timeout:?}");
            }
            let _ = left;
            self.p.listener.blocking_wait(|_| {}).map_err(err("wait"))?;
        }
    }
}

impl<E: Exchange> RoundTrip for FutexClient<E> {
    fn batch(
        &mut self,
        first: u64,
        n: usize,
        gap: Option<Duration>,
        sample: &mut dyn FnMut(Duration),
    ) -> Result<()> {
        simple_batch(first, n, gap, sample, |seq| {
            self.one(seq, Duration::from_secs(5))
        })
    }
}
