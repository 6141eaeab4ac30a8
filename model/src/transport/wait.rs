//! Waiting strategies. A process polls its ports; between two polls it waits on its
//! wake event according to its [`WaitMode`]:
//!
//! - `block` (default): a WaitSet on the wake listener; no CPU while idle.
//! - `busy`: never sleeps; re-polls in a tight loop (lowest latency, one core).
//! - `spin`: busy for at most `spin` (bounded), then blocks like `block`.
//!
//! Senders always notify, so a receiver in any mode works with senders in any mode.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use super::error::ipc;
use super::{IpcNode, Namespace, Role, TransportError};

/// Spin budget of `spin` mode unless told otherwise.
pub const DEFAULT_SPIN: Duration = Duration::from_micros(50);

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Event driven: a WaitSet on the wake listener.
    #[default]
    Block,
    /// Busy polling.
    Busy,
    /// Spin for a bounded time, then block.
    Spin,
}

impl WaitMode {
    pub fn name(self) -> &'static str {
        match self {
            WaitMode::Block => "block",
            WaitMode::Busy => "busy",
            WaitMode::Spin => "spin",
        }
    }
}

impl std::fmt::Display for WaitMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for WaitMode {
    type Err = String;
    fn from_str(s: &str) -> Result<WaitMode, String> {
        match s {
            "block" | "waitset" => Ok(WaitMode::Block),
            "busy" | "poll" => Ok(WaitMode::Busy),
            "spin" | "spin-then-block" => Ok(WaitMode::Spin),
            other => Err(format!("unknown wait mode {other:?} (block, busy, spin)")),
        }
    }
}

/// Whether this process's senders skip wake-ups (every process of the set polls).
static QUIET_SENDERS: AtomicBool = AtomicBool::new(false);

/// Declare this process's waiting mode. When the whole set busy-polls (`rover up
/// --wait busy` passes the same mode to every role), wake-ups are pure overhead (a
/// syscall per message), so senders created afterwards skip them.
pub fn set_process_wait_mode(mode: WaitMode) {
    QUIET_SENDERS.store(mode == WaitMode::Busy, Ordering::Relaxed);
}

/// Sends wake-ups to one role's wake event.
#[derive(Debug)]
pub struct Waker {
    notifier: Notifier<ipc::Service>,
    quiet: bool,
}

impl Waker {
    pub fn open(node: &IpcNode, ns: &Namespace, target: Role) -> Result<Waker, TransportError> {
        Self::open_named(node, ns, &format!("event/{}", target.name()))
    }

    pub(crate) fn open_named(
        node: &IpcNode,
        ns: &Namespace,
        name: &str,
    ) -> Result<Waker, TransportError> {
        let service = open_event(node, ns, name)?;
        let notifier = service
            .notifier_builder()
            .create()
            .map_err(ipc("notifier create"))?;
        Ok(Waker {
            notifier,
            quiet: QUIET_SENDERS.load(Ordering::Relaxed),
        })
    }

    /// Skip (or not) every wake-up of this waker.
    pub fn set_quiet(&mut self, quiet: bool) {
        self.quiet = quiet;
    }

    /// Wake every listener of the target. A failure only costs the receiver a poll
    /// period, so it is reported, not fatal.
    pub fn wake(&self) -> Result<(), TransportError> {
        if self.quiet {
            return Ok(());
        }
        self.notifier.notify().map(|_| ()).map_err(ipc("notify"))
    }
}

pub(crate) fn open_event(
    node: &IpcNode,
    ns: &Namespace,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, TransportError> {
    node.service_builder(&ns.service(name)?)
        .event()
        .max_listeners(16)
        .max_notifiers(32)
        .max_nodes(32)
        .open_or_create()
        .map_err(ipc("event service open"))
}

/// Waits on one wake event with a [`WaitMode`].
#[derive(Debug)]
pub struct Waiter {
    mode: WaitMode,
    spin: Duration,
    listener: Listener<ipc::Service>,
    waitset: WaitSet<ipc::Service>,
}

impl Waiter {
    /// The waiter of `role`'s own wake event.
    pub fn open(
        node: &IpcNode,
        ns: &Namespace,
        role: Role,
        mode: WaitMode,
        spin: Duration,
    ) -> Result<Waiter, TransportError> {
        Self::open_named(node, ns, &format!("event/{}", role.name()), mode, spin)
    }

    pub(crate) fn open_named(
        node: &IpcNode,
        ns: &Namespace,
        name: &str,
        mode: WaitMode,
        spin: Duration,
    ) -> Result<Waiter, TransportError> {
        let service = open_event(node, ns, name)?;
        let listener = service
            .listener_builder()
            .create()
            .map_err(ipc("listener create"))?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ipc("waitset create"))?;
        Ok(Waiter {
            mode,
            spin,
            listener,
            waitset,
        })
    }

    pub fn mode(&self) -> WaitMode {
        self.mode
    }

    /// Call `poll` until it yields `Some` or `timeout` has passed, waiting between
    /// calls according to the mode. `Ok(None)` on timeout. The wake listener is
    /// attached to the WaitSet at most once per call (only if it has to block); a
    /// long-lived loop should use [`Waiter::session`] to attach once for good.
    pub fn wait_for<T, E>(
        &self,
        timeout: Duration,
        poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<Option<T>, E>
    where
        E: From<TransportError>,
    {
        let mut guard = None;
        self.wait_with(&mut guard, timeout, poll)
    }

    /// Attach the wake listener to the WaitSet once, for many waits.
    pub fn session(&self) -> Result<WaitSession<'_>, TransportError> {
        let guard = match self.mode {
            WaitMode::Busy => None,
            _ => Some(
                self.waitset
                    .attach_notification(&self.listener)
                    .map_err(ipc("waitset attach"))?,
            ),
        };
        Ok(WaitSession {
            waiter: self,
            guard,
        })
    }

    fn wait_with<'w, T, E>(
        &'w self,
        guard: &mut Option<WaitSetGuard<'w, 'w, ipc::Service>>,
        timeout: Duration,
        mut poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<Option<T>, E>
    where
        E: From<TransportError>,
    {
        let start = Instant::now();
        loop {
            // No drain after a hit: a wake-up left pending costs one spurious loop
            // later, draining would cost a syscall on every message.
            if let Some(x) = poll()? {
                return Ok(Some(x));
            }
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Ok(None);
            }
            match self.mode {
                WaitMode::Busy => std::hint::spin_loop(),
                WaitMode::Spin if elapsed < self.spin => std::hint::spin_loop(),
                _ => {
                    if guard.is_none() {
                        *guard = Some(
                            self.waitset
                                .attach_notification(&self.listener)
                                .map_err(ipc("waitset attach"))?,
                        );
                    }
                    if let Some(g) = guard.as_ref() {
                        self.block(g, timeout - elapsed)?;
                    }
                }
            }
        }
    }

    /// Block on the WaitSet for at most `timeout`; consumes the wake-ups that ended it.
    fn block(
        &self,
        guard: &WaitSetGuard<'_, '_, ipc::Service>,
        timeout: Duration,
    ) -> Result<(), TransportError> {
        self.waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(guard) {
                        let _ = self.listener.try_wait(|_| {});
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map(|_| ())
            .map_err(ipc("waitset wait"))
    }

    /// Wait until `ready` is true or `timeout` passed (see [`Waiter::wait_for`]).
    pub fn wait_until(
        &self,
        timeout: Duration,
        mut ready: impl FnMut() -> bool,
    ) -> Result<bool, TransportError> {
        Ok(self
            .wait_for::<(), TransportError>(timeout, || Ok(ready().then_some(())))?
            .is_some())
    }
}

/// A [`Waiter`] with its listener attached to the WaitSet for the session's life
/// (no epoll_ctl per wait).
pub struct WaitSession<'w> {
    waiter: &'w Waiter,
    guard: Option<WaitSetGuard<'w, 'w, ipc::Service>>,
}

impl WaitSession<'_> {
    /// As [`Waiter::wait_for`].
    pub fn wait_for<T, E>(
        &mut self,
        timeout: Duration,
        poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<Option<T>, E>
    where
        E: From<TransportError>,
    {
        self.waiter.wait_with(&mut self.guard, timeout, poll)
    }

    /// As [`Waiter::wait_until`].
    pub fn wait_until(
        &mut self,
        timeout: Duration,
        mut ready: impl FnMut() -> bool,
    ) -> Result<bool, TransportError> {
        Ok(self
            .wait_for::<(), TransportError>(timeout, || Ok(ready().then_some(())))?
            .is_some())
    }
}
