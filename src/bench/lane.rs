//! One measured path under one waiting mode: the answering process, the
//! requesting client in this process, and what was measured so far. The harness
//! runs the lanes of a mode in alternation (only one lane's server unfrozen at a
//! time) so every path sees the same machine state and a busy-polling server never
//! steals the core of the path being measured.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use super::child::Proc;
use super::cpu::{pid_cpu_ns, self_cpu_ns, CpuTally};
use super::report::Recorder;

/// A client that does checked round trips. It runs a whole batch itself so it can
/// hold per-batch state (a WaitSet attachment borrows the listener) across samples.
pub trait RoundTrip {
    /// `n` round trips with sequence numbers `first..first+n`, each preceded by a
    /// sleep of `gap` if given; `sample` gets each round trip's duration.
    fn batch(
        &mut self,
        first: u64,
        n: usize,
        gap: Option<Duration>,
        sample: &mut dyn FnMut(Duration),
    ) -> Result<()>;
}

/// The usual batch loop for clients whose round trip needs no per-batch state.
pub fn simple_batch(
    first: u64,
    n: usize,
    gap: Option<Duration>,
    sample: &mut dyn FnMut(Duration),
    mut rt: impl FnMut(u64) -> Result<()>,
) -> Result<()> {
    for seq in first..first + n as u64 {
        if let Some(g) = gap {
            std::thread::sleep(g);
        }
        let t = Instant::now();
        rt(seq)?;
        sample(t.elapsed());
    }
    Ok(())
}

pub struct Lane {
    /// Key in the JSON ("decision", "iceoryx2_raw", "unix_socket").
    pub path: &'static str,
    pub server: Proc,
    pub client: Box<dyn RoundTrip>,
    /// Back-to-back round trips.
    pub rec: Recorder,
    pub cpu: CpuTally,
    /// Round trips spaced by a gap (the rover's real cadence is far slower than
    /// back to back; a waiting mode's CPU cost shows in the gaps).
    pub paced: Recorder,
    pub paced_cpu: CpuTally,
    /// Freeze the server (SIGSTOP) between its batches. Only busy-polling servers
    /// need it (the others sleep when idle), and a server frozen inside a blocking
    /// wait was seen to miss its next wake-up after SIGCONT.
    pub freeze: bool,
}

impl Lane {
    pub fn new(path: &'static str, server: Proc, client: Box<dyn RoundTrip>) -> Self {
        Lane {
            path,
            server,
            client,
            rec: Recorder::new(),
            cpu: CpuTally::default(),
            paced: Recorder::new(),
            paced_cpu: CpuTally::default(),
            freeze: false,
        }
    }

    /// Unfreeze the server (if frozen), warm up, measure `n` round trips (spaced by `gap` if
    /// given), freeze it again.
    pub fn batch(
        &mut self,
        seq: &mut u64,
        n: usize,
        warmup: usize,
        gap: Option<Duration>,
    ) -> Result<()> {
        self.server.check_alive()?;
        if self.freeze {
            self.server.resume()?;
        }
        let r = self.measure(seq, n, warmup, gap);
        // Freeze even after an error so a spinning server cannot skew what follows.
        let p = if self.freeze {
            self.server.pause()
        } else {
            Ok(())
        };
        r.and(p)
            .with_context(|| format!("path {} (server {})", self.path, self.server.name()))
    }

    fn measure(
        &mut self,
        seq: &mut u64,
        n: usize,
        warmup: usize,
        gap: Option<Duration>,
    ) -> Result<()> {
        self.client.batch(*seq + 1, warmup, None, &mut |_| {})?;
        *seq += warmup as u64;
        let pid = self.server.pid();
        let (c0, s0) = self.cpu_now(pid)?;
        let rec = if gap.is_none() {
            &mut self.rec
        } else {
            &mut self.paced
        };
        self.client
            .batch(*seq + 1, n, gap, &mut |d| rec.record(d))?;
        *seq += n as u64;
        let (c1, s1) = self.cpu_now(pid)?;
        let cpu = if gap.is_none() {
            &mut self.cpu
        } else {
            &mut self.paced_cpu
        };
        cpu.add(c1.saturating_sub(c0), s1.saturating_sub(s0), n as u64);
        Ok(())
    }

    /// CPU time of both sides. schedstat's counter of a task that has been running
    /// without a break lags by up to a scheduler tick, so first make both sides
    /// leave the CPU: sleep here (which also lets a spin-then-block server reach its
    /// blocking wait) and freeze a busy-polling server for the reading.
    fn cpu_now(&self, pid: u32) -> Result<(u64, u64)> {
        if self.freeze {
            self.server.pause()?;
        }
        std::thread::sleep(Duration::from_millis(2));
        let r = (self_cpu_ns()?, pid_cpu_ns(pid)?);
        if self.freeze {
            self.server.resume()?;
        }
        Ok(r)
    }
}
