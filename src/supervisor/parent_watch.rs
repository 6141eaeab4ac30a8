//! Children never outlive their supervisor.
//!
//! Two layers: the supervisor sets PR_SET_PDEATHSIG (SIGKILL) in each child before exec
//! (see `spawn`), and every role started with `ROVER_PARENT_PID` in its environment
//! runs [`watch_parent`]: a thread that checks every [`WATCH_EVERY`] that its parent is
//! still the supervisor and still alive, and otherwise ends the process. The watch
//! covers what the death signal does not (the signal follows the *thread* that forked,
//! is lost across some exec paths, and is never set when a role is started by hand
//! with the variable).

use std::time::Duration;

use super::sys;

/// Environment variable holding the supervisor's pid.
pub const PARENT_ENV: &str = "ROVER_PARENT_PID";
/// How often the watch thread looks at its parent.
pub const WATCH_EVERY: Duration = Duration::from_millis(50);
/// Test knob: when set (to anything) in the supervisor's environment, no death signal
/// is set, so that a test can show the parent watch alone keeps children from
/// outliving the supervisor.
pub const NO_PDEATHSIG_ENV: &str = "ROVER_TEST_NO_PDEATHSIG";

pub(super) fn pdeathsig_wanted() -> bool {
    std::env::var_os(NO_PDEATHSIG_ENV).is_none()
}

/// Exit status of a role that ended because its supervisor died.
pub const ORPHAN_EXIT: i32 = 70;

/// Start the parent watch if `ROVER_PARENT_PID` is set (no-op otherwise). Call it first
/// thing in a role's process.
pub fn watch_parent() {
    let Some(parent) = std::env::var(PARENT_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<u32>().ok())
    else {
        return;
    };
    // First line of defence, again from inside (harmless if already set).
    if pdeathsig_wanted() {
        let _ = sys::set_pdeathsig(libc::SIGKILL);
    }
    if orphaned(parent) {
        leave(parent);
    }
    let spawned = std::thread::Builder::new()
        .name("parent-watch".into())
        .spawn(move || loop {
            std::thread::sleep(WATCH_EVERY);
            if orphaned(parent) {
                leave(parent);
            }
        });
    if let Err(e) = spawned {
        tracing::warn!("cannot start the parent watch thread: {e}");
    }
}

fn orphaned(parent: u32) -> bool {
    std::os::unix::process::parent_id() != parent || !sys::alive(parent)
}

fn leave(parent: u32) -> ! {
    tracing::error!("supervisor (pid {parent}) is gone; this process exits");
    crate::errln!("rover: supervisor (pid {parent}) is gone; exiting");
    std::process::exit(ORPHAN_EXIT)
}
