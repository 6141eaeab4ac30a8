//! SIGINT / SIGTERM / SIGHUP of the supervisor: set a stop flag that the caller's loop
//! checks (then `Supervisor::stop` with a grace period). A second signal while the
//! flag is already set exits at once (status 130); the children then die through
//! their parent watch.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// Install the handlers and return the stop flag.
pub fn install_signal_handlers() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM, SIGHUP] {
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
