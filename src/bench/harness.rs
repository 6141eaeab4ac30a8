//! The alternation of paths within a waiting mode: start every lane's server,
//! freeze them, then for each round unfreeze one lane at a time, warm it up and
//! measure a batch, rotating which lane goes first so no path always runs right
//! after another one's cache or scheduler footprint.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result};

use super::child::Proc;
use super::exchange::Decision;
use super::lane::{simple_batch, Lane, RoundTrip};
use super::payload::{req_len, resp_len};
use super::raw_ipc::RawClient;
use super::uds::{socket_path, UdsClient};
use super::wait::WaitMode;

/// How much to measure.
#[derive(Debug, Clone, Copy)]
pub struct Plan {
    /// Back-to-back round trips per path and mode.
    pub samples: usize,
    /// Batches they are split into (alternation granularity).
    pub rounds: usize,
    /// Round trips thrown away after each unfreeze.
    pub warmup: usize,
    /// Paced round trips per path and mode, and their spacing.
    pub paced_samples: usize,
    pub gap: Duration,
    pub spin: Duration,
}

const CONNECT: Duration = Duration::from_secs(10);

impl RoundTrip for UdsClient {
    fn batch(
        &mut self,
        first: u64,
        n: usize,
        gap: Option<Duration>,
        sample: &mut dyn FnMut(Duration),
    ) -> Result<()> {
        simple_batch(first, n, gap, sample, |seq| self.round_trip(seq))
    }
}

fn peer_args(kind: &str, ns: &str, mode: WaitMode, spin: Duration) -> Vec<String> {
    [
        "bench",
        "latency-peer",
        "--kind",
        kind,
        "--ns",
        ns,
        "--wait",
        mode.arg(),
        "--spin-us",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([spin.as_micros().to_string()])
    .collect()
}

pub fn raw_lane(ns: &str, mode: WaitMode, spin: Duration, logs: &Path) -> Result<Lane> {
    let ns = format!("{ns}-raw");
    let server = Proc::spawn(
        "iceoryx2 peer",
        &peer_args("iceoryx2", &ns, mode, spin),
        &logs.join("peer-iceoryx2.log"),
    )?;
    let client =
        RawClient::<super::raw_ipc::IpcService, Decision>::connect(&ns, mode, spin, CONNECT)?;
    Ok(Lane::new("iceoryx2_raw", server, Box::new(client)))
}

pub fn uds_lane(ns: &str, mode: WaitMode, spin: Duration, logs: &Path) -> Result<Lane> {
    let ns = format!("{ns}-uds");
    let server = Proc::spawn(
        "unix socket peer",
        &peer_args("uds", &ns, mode, spin),
        &logs.join("peer-uds.log"),
    )?;
    let client = UdsClient::connect(
        &socket_path(&ns),
        req_len::<Decision>(),
        resp_len::<Decision>(),
        mode,
        spin,
        CONNECT,
    )?;
    Ok(Lane::new("unix_socket", server, Box::new(client)))
}

/// Blocking mode only: raw iceoryx2 with its default service type, whose event is
/// a Unix datagram socket (what the process set used before the futex event).
pub fn dgram_lane(ns: &str, mode: WaitMode, spin: Duration, logs: &Path) -> Result<Lane> {
    let ns = format!("{ns}-dgram");
    let server = Proc::spawn(
        "iceoryx2 datagram-event peer",
        &peer_args("iceoryx2-dgram", &ns, mode, spin),
        &logs.join("peer-iceoryx2-dgram.log"),
    )?;
    let client =
        RawClient::<iceoryx2::prelude::ipc::Service, Decision>::connect(&ns, mode, spin, CONNECT)?;
    Ok(Lane::new("iceoryx2_raw_dgram", server, Box::new(client)))
}

/// Measure every lane of one mode in alternation. The lanes' servers must be
/// running; busy-polling ones are frozen between batches and left frozen.
pub fn alternate(lanes: &mut [Lane], mode: WaitMode, plan: &Plan) -> Result<()> {
    for l in lanes.iter_mut() {
        l.freeze = mode == WaitMode::Busy;
        if l.freeze {
            l.server.pause()?;
        }
    }
    let rounds = plan.rounds.max(1);
    // Round `i`'s share of `total`, so the shares add up to exactly `total`.
    let share = |total: usize, i: usize| total * (i + 1) / rounds - total * i / rounds;
    let mut seq = 0u64;
    for round in 0..rounds {
        let k = lanes.len();
        for j in 0..k {
            let lane = &mut lanes[(round + j) % k];
            lane.batch(&mut seq, share(plan.samples, round), plan.warmup, None)?;
            let paced = share(plan.paced_samples, round);
            if paced > 0 {
                lane.batch(&mut seq, paced, plan.warmup.min(10), Some(plan.gap))?;
            }
        }
    }
    Ok(())
}

/// Start the baseline lanes (and the decision lane from `decision`) for `mode`
/// and measure them.
pub fn run_mode(
    ns: &str,
    mode: WaitMode,
    plan: &Plan,
    logs: &Path,
    decision: &mut dyn FnMut(&str, WaitMode) -> Result<Option<Lane>>,
) -> Result<Vec<Lane>> {
    let ns = format!("{ns}-{}", mode.arg());
    let mut lanes = Vec::new();
    if let Some(d) = decision(&ns, mode).context("starting the decision path")? {
        lanes.push(d);
    }
    lanes.push(raw_lane(&ns, mode, plan.spin, logs).context("starting the raw iceoryx2 baseline")?);
    lanes.push(uds_lane(&ns, mode, plan.spin, logs).context("starting the unix socket baseline")?);
    if mode == WaitMode::Block {
        lanes.push(
            dgram_lane(&ns, mode, plan.spin, logs)
                .context("starting the datagram-event baseline")?,
        );
    }
    alternate(&mut lanes, mode, plan).with_context(|| format!("waiting mode {}", mode.arg()))?;
    Ok(lanes)
}
