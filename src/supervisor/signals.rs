//! SIGINT / SIGTERM / SIGHUP of the supervisor. Either a stop flag that the caller's
//! loop checks ([`install_signal_handlers`]) or a channel its event loop waits on
//! ([`signal_channel`]); then `Supervisor::stop` with a grace period. A second signal
//! while the first is being handled exits at once (status 130); the children then
//! die through their parent watch.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use crossbeam_channel::Receiver;
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

const STOP_SIGNALS: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

/// Install the handlers and return the stop flag.
pub fn install_signal_handlers() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in STOP_SIGNALS {
        // Order matters: the conditional shutdown sees the flag as it was before this
        // signal, so only a *second* signal exits.
        if let Err(e) =
            signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&flag))
                .and_then(|_| signal_hook::flag::register(sig, Arc::clone(&flag)))
        {
            tracing::warn!("cannot install a handler for signal {sig}: {e}");
        }
    }
    flag
}

/// Install the handlers and return a channel that receives each stop signal (from a
/// signal-hook thread), for an event loop's `select!`.
pub fn signal_channel() -> Receiver<i32> {
    let flag = install_signal_handlers();
    let (tx, rx) = crossbeam_channel::unbounded();
    let mut signals = match signal_hook::iterator::Signals::new(STOP_SIGNALS) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!("cannot watch the stop signals: {e}");
            return rx;
        }
    };
    let spawned = std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            let _flag = flag;
            for sig in signals.forever() {
                if tx.send(sig).is_err() {
                    return;
                }
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("cannot start the signal thread: {e}");
    }
    rx
}
