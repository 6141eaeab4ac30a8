//! CPU time of a process, in nanoseconds, from /proc/<pid>/task/*/schedstat (its
//! first field is the time the task ran on a CPU, in ns). getrusage and
//! /proc/<pid>/stat count in clock ticks (10 ms), too coarse to split a few
//! microseconds per decision over a short batch; schedstat is exact and works for
//! a process that is not our child too. Summing over tasks covers any helper
//! threads a process has.

use std::io;

/// CPU time consumed so far by every thread of `pid` ("self" for this process).
pub fn cpu_ns(pid: &str) -> io::Result<u64> {
    let mut total = 0u64;
    for entry in std::fs::read_dir(format!("/proc/{pid}/task"))? {
        let path = entry?.path().join("schedstat");
        // A thread may exit between read_dir and the read: skip it.
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        total += parse_schedstat(&text).ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("bad {}: {text:?}", path.display()),
            )
        })?;
    }
    Ok(total)
}

pub fn self_cpu_ns() -> io::Result<u64> {
    cpu_ns("self")
}

pub fn pid_cpu_ns(pid: u32) -> io::Result<u64> {
    cpu_ns(&pid.to_string())
}

fn parse_schedstat(text: &str) -> Option<u64> {
    text.split_whitespace().next()?.parse().ok()
}

/// CPU consumed on both sides of a path during the measured batches.
#[derive(Debug, Default, Clone, Copy)]
pub struct CpuTally {
    pub client_ns: u64,
    pub server_ns: u64,
    pub ops: u64,
}

impl CpuTally {
    pub fn add(&mut self, client_ns: u64, server_ns: u64, ops: u64) {
        self.client_ns += client_ns;
        self.server_ns += server_ns;
        self.ops += ops;
    }

    pub fn per_op(&self) -> CpuPerOp {
        let per = |ns: u64| {
            if self.ops == 0 {
                0.0
            } else {
                (ns as f64 / self.ops as f64 / 10.0).round() / 100.0
            }
        };
        CpuPerOp {
            client_us: per(self.client_ns),
            server_us: per(self.server_ns),
            total_us: per(self.client_ns + self.server_ns),
            ops: self.ops,
        }
    }
}

/// CPU microseconds per operation (decision, round trip): each side and both.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct CpuPerOp {
    pub client_us: f64,
    pub server_us: f64,
    pub total_us: f64,
    pub ops: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_first_field() {
        assert_eq!(parse_schedstat("123456 789 10\n"), Some(123_456));
        assert_eq!(parse_schedstat(""), None);
        assert_eq!(parse_schedstat("x 1 2"), None);
    }

    #[test]
    fn own_cpu_time_grows_with_work() {
        let a = self_cpu_ns().unwrap();
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
        }
        // schedstat counters are brought up to date when a task leaves the CPU, so
        // sleep once before the second reading.
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = self_cpu_ns().unwrap();
        assert!(b > a);
    }
}
