//! Waiting strategies. A process polls its ports; between two polls it waits on its
//! wake event according to its [`WaitMode`]:
//!
//! - `block` (default): a timed wait on the wake listener (a futex sleep, see
//!   `futex.rs`); no CPU while idle.
//! - `busy`: the roles on the decision path (executive, controller) poll in a tight
//!   loop for at most `spin`, then block like `block`; the other roles block.
//! - `spin`: every role polls for at most `spin`, then blocks like `block`.
//!
//! Why `busy` sleeps too: a poller that never sleeps is, to the kernel's scheduler, a
//! CPU hog. On a machine where the decision path does not own its cores (two cores
//! here, shared with the sim, the supervisor and everything else) every other
//! runnable process preempts it for a whole scheduler slice, and a decision that
//! arrives then waits milliseconds: 866-1,367 of 1,600 decisions fell back that way
//! (`bench/RESULTS.md`). A poller that sleeps between bursts keeps a sleeper's place
//! in the run queue and is back on a core within microseconds of its wake-up.
//!
//! Senders always notify (a syscall only when the receiver sleeps), so a receiver in
//! any mode works with senders in any mode.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;

use super::error::ipc;
use super::{IpcNode, IpcService, Namespace, Role, TransportError};

/// Spin budget of `spin` mode unless told otherwise.
pub const DEFAULT_SPIN: Duration = Duration::from_micros(50);

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitMode {
    /// Event driven: a timed wait on the wake listener.
    #[default]
    Block,
    /// The decision path's roles poll for the spin budget, then block.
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

/// The roles that poll under `rover up --wait busy`: the two on the decision path
/// (the executive waits for each answer, the controller for each request). The sim
/// and the compiler block: four pollers on a two-core machine starve each other (and
/// the decision path with them), and neither is on the path of a decision.
pub fn polls_in_busy_set(role: Role) -> bool {
    matches!(role, Role::Executive | Role::Controller)
}

/// How many roles [`polls_in_busy_set`] (the cores a busy set needs).
pub const BUSY_POLLERS: usize = 2;

/// Sends wake-ups to one role's wake event.
#[derive(Debug)]
pub struct Waker {
    notifier: Notifier<IpcService>,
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
        Ok(Waker { notifier })
    }

    /// Wake every listener of the target. A failure only costs the receiver a poll
    /// period, so it is reported, not fatal.
    pub fn wake(&self) -> Result<(), TransportError> {
        self.notifier.notify().map(|_| ()).map_err(ipc("notify"))
    }
}

pub(crate) fn open_event(
    node: &IpcNode,
    ns: &Namespace,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<IpcService>, TransportError> {
    node.service_builder(&ns.service(name)?)
        .event()
        // Every wake-up uses event id 0. A listener drains one counter per id on
        // every wait (iceoryx2's default of 256 ids costs ~1 us per wake-up).
        .event_id_max_value(EVENT_ID_MAX)
        .max_listeners(16)
        .max_notifiers(32)
        .max_nodes(32)
        .open_or_create()
        .map_err(ipc("event service open"))
}

/// Polls between two looks at the clock while spinning.
const CLOCK_EVERY: u32 = 32;

/// Largest event id of the wake events (only 0 is used).
const EVENT_ID_MAX: usize = 1;

/// Waits on one wake event with a [`WaitMode`].
#[derive(Debug)]
pub struct Waiter {
    mode: WaitMode,
    spin: Duration,
    listener: Listener<IpcService>,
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
        Ok(Waiter {
            mode,
            spin,
            listener,
        })
    }

    pub fn mode(&self) -> WaitMode {
        self.mode
    }

    /// Call `poll` until it yields `Some` or `timeout` has passed, waiting between
    /// calls according to the mode. `Ok(None)` on timeout.
    pub fn wait_for<T, E>(
        &self,
        timeout: Duration,
        mut poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<Option<T>, E>
    where
        E: From<TransportError>,
    {
        self.wait_fresh(timeout, |_| poll())
    }

    /// As [`Waiter::wait_for`], telling `poll` whether this is its first call or the
    /// first after a wake-up from a block (`fresh`): a caller whose wait has a rare,
    /// costly condition beside a frequent, cheap one can look at the rare one on fresh
    /// polls and only now and then while spinning, since a block ends with a fresh
    /// poll whatever woke it.
    pub fn wait_fresh<T, E>(
        &self,
        timeout: Duration,
        mut poll: impl FnMut(bool) -> Result<Option<T>, E>,
    ) -> Result<Option<T>, E>
    where
        E: From<TransportError>,
    {
        let start = Instant::now();
        let mut fresh = true;
        let mut spins = 0u32;
        loop {
            // No drain after a hit: a wake-up left pending costs one spurious loop
            // later, draining would cost work on every message.
            if let Some(x) = poll(fresh)? {
                return Ok(Some(x));
            }
            // While spinning, the clock is read only every few polls: reading it costs
            // about as much as a poll, and a poll's place in the loop is what an answer
            // waits for. Overshooting the spin budget or the timeout by a few polls
            // (a microsecond or two) is harmless.
            if !fresh {
                spins = spins.wrapping_add(1);
                if !spins.is_multiple_of(CLOCK_EVERY) {
                    std::hint::spin_loop();
                    continue;
                }
            }
            fresh = false;
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Ok(None);
            }
            match self.mode {
                WaitMode::Busy | WaitMode::Spin if elapsed < self.spin => std::hint::spin_loop(),
                _ => {
                    self.block(timeout - elapsed)?;
                    fresh = true;
                }
            }
        }
    }

    /// Kept for callers that wait in a loop; there is nothing to attach any more
    /// (one listener, no WaitSet), so a session is the waiter itself.
    pub fn session(&self) -> Result<WaitSession<'_>, TransportError> {
        Ok(WaitSession { waiter: self })
    }

    /// Sleep until a wake-up, a signal, or `timeout`; consumes the wake-ups.
    fn block(&self, timeout: Duration) -> Result<(), TransportError> {
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) => Ok(()),
            // A signal: the caller's loop re-polls and looks at its stop flag.
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(ipc("listener wait")(e)),
        }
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

/// A [`Waiter`] used for many waits (API kept from the WaitSet days).
pub struct WaitSession<'w> {
    waiter: &'w Waiter,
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
        self.waiter.wait_for(timeout, poll)
    }

    /// As [`Waiter::wait_fresh`].
    pub fn wait_fresh<T, E>(
        &mut self,
        timeout: Duration,
        poll: impl FnMut(bool) -> Result<Option<T>, E>,
    ) -> Result<Option<T>, E>
    where
        E: From<TransportError>,
    {
        self.waiter.wait_fresh(timeout, poll)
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
