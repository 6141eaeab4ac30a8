//! The real decision path: a `rover controller` process (the role's own code,
//! services and waiting) answering DecisionRequests from a library in force,
//! driven by the executive's `DecisionClient`. Every answer is checked: its
//! sequence number and an `Ok` status (a controller without a library, or one that
//! rejects the request, would otherwise look fast).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use rover_model::Mission;
use rover_transport::msg::{DecisionRequest, DecisionResponse, DecisionStatus};
use rover_transport::{create_node, DecisionClient, IpcNode, Namespace, Role};

use super::child::Proc;
use super::fixture::Library;
use super::lane::{simple_batch, Lane, RoundTrip};
use super::wait::WaitMode;

const DEADLINE: Duration = Duration::from_secs(5);

pub struct DecisionPath {
    client: DecisionClient,
    mission_hash: u64,
    initial: Vec<u64>,
    _node: IpcNode,
}

impl DecisionPath {
    pub fn open(
        ns: &str,
        mode: WaitMode,
        spin: Duration,
        mission: &Mission,
    ) -> Result<DecisionPath> {
        let node = create_node(Role::Monitor).context("iceoryx2 node")?;
        let wait = mode.arg().parse().map_err(|e: String| anyhow::anyhow!(e))?;
        let client = DecisionClient::open(&node, &Namespace::new(ns)?, wait, spin)
            .context("decision client")?;
        Ok(DecisionPath {
            client,
            mission_hash: mission.model_hash(),
            initial: mission.resources.iter().map(|r| r.initial).collect(),
            _node: node,
        })
    }

    /// Activity 0, level 0, quality 0; the resources walk over the grid with the
    /// sequence number so the lookups are not all the same table cell.
    pub fn request(&self, seq: u64) -> DecisionRequest {
        let mut r = [0u64; rover_model::MAX_RESOURCES];
        for (i, (&init, slot)) in self.initial.iter().zip(r.iter_mut()).enumerate() {
            *slot = seq.wrapping_mul(2_654_435_761).rotate_left(i as u32 * 7) % (init + 1);
        }
        DecisionRequest::new(
            self.mission_hash,
            seq,
            0,
            0,
            0,
            0,
            0,
            &r[..self.initial.len()],
        )
    }

    /// One decision round trip, any status (the answer's sequence number checked).
    pub fn decide_any(&mut self, seq: u64, deadline: Duration) -> Result<DecisionResponse> {
        let req = self.request(seq);
        let resp = self
            .client
            .decide(&req, deadline)
            .context("decision round trip")?;
        if resp.seq != seq {
            bail!("decision answer {} to request {seq}", resp.seq);
        }
        Ok(resp)
    }

    /// One checked decision; returns the library epoch it came from.
    pub fn decide(&mut self, seq: u64, deadline: Duration) -> Result<u64> {
        let resp = self.decide_any(seq, deadline)?;
        if resp.status != DecisionStatus::Ok as u32 {
            bail!(
                "controller answered status {} ({:?})",
                resp.status,
                resp.status()
            );
        }
        Ok(resp.epoch)
    }

    /// Decide until an answer comes: an `Ok` one if `need_library`, else any (the
    /// controller is up, its ports exist).
    pub fn wait_ready(
        &mut self,
        timeout: Duration,
        server: &mut Proc,
        need_library: bool,
    ) -> Result<()> {
        let t0 = Instant::now();
        let mut seq = u64::MAX / 4;
        loop {
            seq += 1;
            let r = if need_library {
                self.decide(seq, Duration::from_millis(100)).map(|_| ())
            } else {
                self.decide_any(seq, Duration::from_millis(100)).map(|_| ())
            };
            match r {
                Ok(()) => return Ok(()),
                Err(e) if t0.elapsed() > timeout => {
                    return Err(e).context("controller never answered Ok")
                }
                Err(_) => {
                    server.check_alive()?;
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
        }
    }
}

impl RoundTrip for DecisionPath {
    fn batch(
        &mut self,
        first: u64,
        n: usize,
        gap: Option<Duration>,
        sample: &mut dyn FnMut(Duration),
    ) -> Result<()> {
        simple_batch(first, n, gap, sample, |seq| {
            self.decide(seq, DEADLINE).map(|_| ())
        })
    }
}

/// Start `rover controller` with its own flags for `mode`, serving a library file.
pub fn spawn_controller(
    ns: &str,
    mode: WaitMode,
    spin: Duration,
    logs: &Path,
    mission_file: Option<&Path>,
    library: Option<&Path>,
) -> Result<Proc> {
    let run_dir = logs.join(format!("run-{ns}"));
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    let mut args: Vec<String> = ["controller", "--ns", ns, "--wait", mode.arg(), "--spin-us"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.push(spin.as_micros().to_string());
    args.push("--run-dir".into());
    args.push(run_dir.display().to_string());
    if let Some(m) = mission_file {
        args.push("--mission".into());
        args.push(m.display().to_string());
    }
    if let Some(l) = library {
        args.push("--library".into());
        args.push(l.display().to_string());
    }
    Proc::spawn(
        "controller",
        &args,
        &logs.join(format!("controller-{ns}.log")),
    )
}

/// The decision lane of `mode`: the embedded default mission, a library of its
/// first activity type written to a file the controller loads at start.
pub fn lane(ns: &str, mode: WaitMode, spin: Duration, logs: &Path) -> Result<Lane> {
    let ns = format!("{ns}-dec");
    // Busy: the roles poll for their spin budget, then sleep (what `rover up --wait
    // busy` runs). Here the budget never runs out, so the lane polls all the time as
    // the raw busy lane does: the two differ only by the decision path's own work.
    let spin = match mode {
        WaitMode::Busy => Duration::from_secs(3600),
        _ => spin,
    };
    let mission = rover_model::mission::parse_str(
        rover_model::mission::DEFAULT_MISSION,
        rover_model::mission::DEFAULT_MISSION_ORIGIN,
    )
    .context("embedded mission")?;
    let lib_path = logs.join("decision-library.bin");
    if !lib_path.exists() {
        let lib = Library::skip_tables(&mission, [0], 1);
        std::fs::write(&lib_path, lib.to_vec()?)
            .with_context(|| format!("writing {}", lib_path.display()))?;
    }
    let mut server = spawn_controller(&ns, mode, spin, logs, None, Some(&lib_path))?;
    let mut client = DecisionPath::open(&ns, mode, spin, &mission)?;
    client.wait_ready(Duration::from_secs(15), &mut server, true)?;
    Ok(Lane::new("decision", server, Box::new(client)))
}
