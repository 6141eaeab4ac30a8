//! Each role's CPU time over a run, read from outside its processes: the kernel's
//! per-process CPU clock (`clock_getcpuclockid`: every thread of the process, the
//! ones that ended included, in nanoseconds), so the summary can say what the
//! decision path costs in CPU per decision whatever budget the role runs under.
//!
//! Sampled now and then while the set runs and once before it stops; a process that
//! dies between two samples (a kill) loses what it used since the last one.

use std::collections::BTreeMap;

/// The last reading of every process seen, by pid.
#[derive(Debug, Default)]
pub struct CpuTimes {
    seen: BTreeMap<u32, (&'static str, u64)>,
}

impl CpuTimes {
    /// Read the CPU clock of each running process of the set.
    pub fn sample(&mut self, pids: &[(&'static str, u32)]) {
        for &(role, pid) in pids {
            if let Some(ns) = process_cpu_ns(pid) {
                let e = self.seen.entry(pid).or_insert((role, 0));
                // A pid reused by another role's process starts over.
                if e.0 != role {
                    *e = (role, 0);
                }
                e.1 = e.1.max(ns);
            }
        }
    }

    /// CPU seconds per role, every process of the role (restarts included) summed.
    pub fn seconds(&self) -> BTreeMap<&'static str, f64> {
        let mut out = BTreeMap::new();
        for &(role, ns) in self.seen.values() {
            *out.entry(role).or_insert(0.0) += ns as f64 * 1e-9;
        }
        out
    }
}

/// CPU time of process `pid` so far (all its threads), ns; `None` if it is gone.
fn process_cpu_ns(pid: u32) -> Option<u64> {
    let mut clock: libc::clockid_t = 0;
    // SAFETY: `clock` is a valid out-pointer for the call's duration.
    if unsafe { libc::clock_getcpuclockid(pid as libc::pid_t, &mut clock) } != 0 {
        return None;
    }
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; `clock` came from the kernel just now (if
    // the process has exited since, the call fails and nothing is read).
    if unsafe { libc::clock_gettime(clock, &mut ts) } != 0 {
        return None;
    }
    Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_process_that_burns_cpu_and_sums_per_role() {
        let me = std::process::id();
        let mut t = CpuTimes::default();
        t.sample(&[("executive", me)]);
        let before = t.seconds()["executive"];
        // Burn some CPU in this process (the clock counts every thread).
        let start = std::time::Instant::now();
        let mut x = 0u64;
        while start.elapsed() < std::time::Duration::from_millis(30) {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(x);
        t.sample(&[("executive", me)]);
        let after = t.seconds()["executive"];
        assert!(after > before, "{before} -> {after}");
        // A process that is gone (reaped) is skipped, not an error.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        child.wait().unwrap();
        t.sample(&[("sim", child.id())]);
        assert!(!t.seconds().contains_key("sim"));
    }
}
