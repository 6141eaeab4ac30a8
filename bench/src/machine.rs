//! What the machine can do: the f64 FMA peak and the process's peak memory.

use serde::Serialize;

/// The f64 FMA peak, computed as cores x FMA units per core x f64 lanes x clock.
#[derive(Debug, Clone, Serialize)]
pub struct Peak {
    pub cores: usize,
    /// FMA units per core: 2 on AVX-512 Xeons (Skylake-SP Gold/Platinum and later
    /// server cores), an assumption: the CPU does not report it.
    pub fma_units: usize,
    /// f64 lanes of the widest vector unit the kernels use.
    pub lanes: usize,
    /// Nominal clock from /proc/cpuinfo ("cpu MHz"), GHz.
    pub ghz: f64,
    /// FMAs per second (one outcome backup is one FMA).
    pub fma_per_s: f64,
    pub isa: &'static str,
}

pub fn peak() -> Peak {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let ghz = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("cpu MHz"))
                .and_then(|l| l.split(':').nth(1))
                .and_then(|v| v.trim().parse::<f64>().ok())
        })
        .map(|mhz| mhz / 1e3)
        .unwrap_or(2.0);
    let lanes = crate::solve::isa_lanes();
    let fma_units = 2;
    Peak {
        cores,
        fma_units,
        lanes,
        ghz,
        fma_per_s: cores as f64 * fma_units as f64 * lanes as f64 * ghz * 1e9,
        isa: crate::solve::isa_name(),
    }
}

/// Peak resident set size of this process so far (getrusage ru_maxrss), bytes.
pub fn peak_rss_bytes() -> u64 {
    // SAFETY: getrusage only writes into the struct we pass; a zeroed rusage is a
    // valid value of that plain C struct.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer to an rusage struct.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    if rc != 0 {
        return 0;
    }
    // Linux reports kilobytes.
    usage.ru_maxrss.max(0) as u64 * 1024
}

/// CPU time of this process so far (user + system, all threads), seconds.
pub fn cpu_seconds() -> f64 {
    // SAFETY: as in `peak_rss_bytes`: getrusage fills a plain C struct we own.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer to an rusage struct.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return 0.0;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(usage.ru_utime) + tv(usage.ru_stime)
}
