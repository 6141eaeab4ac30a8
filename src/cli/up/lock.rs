//! One `rover up` per run directory: the supervisor holds an exclusive lock on
//! `RUN_DIR/up.lock` for as long as it runs, so `rover up --resume RUN_DIR` on a run
//! that is still going is refused at once, before it touches anything of the live
//! set (its journal, its logs, its iceoryx2 services). A killed `rover up` leaves no
//! stale lock: the kernel releases it with the process.

use std::fs::File;
use std::io::Write;
use std::os::fd::AsRawFd;
use std::path::Path;

use crate::cli::user_error;

/// File of the lock in the run directory.
pub const UP_LOCK: &str = "up.lock";

/// The held lock (released on drop or at exit).
pub struct RunLock {
    _file: File,
}

/// Take the run directory's lock, or refuse with one clear line (exit 1) naming the
/// `rover up` that holds it.
pub fn acquire(run_dir: &Path) -> anyhow::Result<RunLock> {
    let path = run_dir.join(UP_LOCK);
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| anyhow::anyhow!("cannot open {}: {e}", path.display()))?;
    // SAFETY: flock(2) on a descriptor we own; no memory is shared with the kernel.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc != 0 {
        let e = std::io::Error::last_os_error();
        if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
            let holder = std::fs::read_to_string(&path).unwrap_or_default();
            let holder = holder.trim();
            return Err(user_error(format!(
                "{} is still running (rover up pid {}); it cannot be resumed or reused until it ends",
                run_dir.display(),
                if holder.is_empty() { "?" } else { holder }
            )));
        }
        return Err(anyhow::anyhow!("cannot lock {}: {e}", path.display()));
    }
    // Who holds it, for the refusal above (the lock itself is what counts).
    let _ = file.set_len(0);
    let _ = write!(file, "{}", std::process::id());
    Ok(RunLock { _file: file })
}
