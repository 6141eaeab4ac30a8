//! The few POSIX calls the supervisor needs that `std` does not offer.
//!
//! Each is a plain FFI call with integer arguments and no memory shared with the
//! kernel, so the only unsafety is the `extern "C"` boundary itself.

use std::io;

/// Send `sig` to process `pid`. `Ok(false)` when the process no longer exists.
pub fn kill(pid: u32, sig: i32) -> io::Result<bool> {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return Ok(false);
    };
    if pid <= 0 {
        // 0 and negative pids address process groups; never by accident.
        return Err(io::Error::from(io::ErrorKind::InvalidInput));
    }
    // SAFETY: kill(2) takes two integers and touches no memory of ours.
    let rc = unsafe { libc::kill(pid, sig) };
    check(rc)
}

/// Send `sig` to every process of group `pgid`. `Ok(false)` when the group is empty.
pub fn killpg(pgid: u32, sig: i32) -> io::Result<bool> {
    let Ok(pgid) = libc::pid_t::try_from(pgid) else {
        return Ok(false);
    };
    if pgid <= 1 {
        return Err(io::Error::from(io::ErrorKind::InvalidInput));
    }
    // SAFETY: killpg(3) takes two integers and touches no memory of ours.
    let rc = unsafe { libc::killpg(pgid, sig) };
    check(rc)
}

/// Whether process `pid` exists (it may be a zombie).
pub fn alive(pid: u32) -> bool {
    kill(pid, 0).unwrap_or(true)
}

fn check(rc: libc::c_int) -> io::Result<bool> {
    if rc == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::ESRCH) => Ok(false),
        // The process exists but is not ours to signal.
        Some(libc::EPERM) => Ok(true),
        _ => Err(e),
    }
}

/// In a freshly forked child, before exec: ask the kernel to SIGKILL us when the
/// parent (thread) dies, then make sure the parent did not die before we asked.
/// Only async-signal-safe calls (prctl, getppid) are made here.
pub fn pdeathsig_in_child(expected_parent: u32) -> io::Result<()> {
    // SAFETY: prctl(PR_SET_PDEATHSIG, sig) takes integers only and is async-signal-safe.
    let rc = unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGKILL as libc::c_ulong,
            0,
            0,
            0,
        )
    };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: getppid(2) has no arguments and is async-signal-safe.
    let ppid = unsafe { libc::getppid() };
    if ppid as i64 != expected_parent as i64 {
        // No allocation after fork: a raw OS error only.
        return Err(io::Error::from_raw_os_error(libc::ESRCH));
    }
    Ok(())
}

/// Set PR_SET_PDEATHSIG for the calling thread's process (used by `watch_parent` in a
/// role that was not started through `pdeathsig_in_child`).
pub fn set_pdeathsig(sig: i32) -> io::Result<()> {
    // SAFETY: prctl(PR_SET_PDEATHSIG, sig) takes integers only.
    let rc = unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, sig as libc::c_ulong, 0, 0, 0) };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}
