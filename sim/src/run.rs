//! The sim's main loop.

use std::collections::{HashMap, VecDeque};
use std::time::Duration;

use anyhow::Context;

use rover_journal::{Durability, Journal};
use rover_model::{heartbeat, testhook, Mission, MAX_RESOURCES};
use rover_transport::msg::{Command, Expect, Outcome, OutcomeStatus, Telemetry};
use rover_transport::{Receiver, Role, RoleStart, Sender, Topic};
use serde::{Deserialize, Serialize};
use tracing::{info, warn};

use crate::scenario::Scenario;
use crate::truth::{clock_resource, sample};
use crate::Args;

const IDLE: Duration = Duration::from_millis(50);
/// Outcomes remembered in memory for repeats (the journal keeps them all).
const CACHE: usize = 1 << 16;

/// One executed command, as journaled in `RUN_DIR/sim.journal` (read by the fault
/// tests: each command id executed at most once).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Executed {
    pub command_id: u64,
    pub episode: u64,
    pub status: u32,
    pub quality_out: u32,
    pub used: [u64; MAX_RESOURCES],
    pub sim_time_us: u64,
}

struct Hardware {
    episode: u64,
    clock_us: u64,
    left: Vec<u64>,
}

pub(crate) fn run(args: Args) -> anyhow::Result<()> {
    let RoleStart { stop, rm, ns } = args.role.start()?;
    // The wire mission: the real one for a base file (extensions: `crate::renewal`).
    let (mission, hash) = (rm.wire.clone(), rm.hash);
    let scenario = match &args.scenario {
        Some(p) => Scenario::load(p, &mission)?,
        None => Scenario::default(),
    };
    let seed = scenario.seed.unwrap_or(args.seed);
    let (node, waiter) = RoleStart::open_node(Role::Sim, &ns, &args.role)?;
    let commands = Receiver::<Command>::open(&node, &ns, Topic::COMMAND)?;
    let outcomes = Sender::<Outcome>::open(&node, &ns, Topic::OUTCOME, &[Role::Executive])?;
    let telemetry = Sender::<Telemetry>::open(&node, &ns, Topic::TELEMETRY, &[])?;
    let ex = Expect::new(&mission, hash);

    let jpath = args.role.run_dir.join(crate::SIM_JOURNAL);
    // No fsync per record: a killed sim's writes survive in the page cache, and the
    // executive's own journal (synced) is the record of what the mission did.
    let (mut journal, recovery) = Journal::<Executed>::open_with(&jpath, Durability::Unsynced)
        .with_context(|| format!("opening the sim journal {}", jpath.display()))?;
    let mut done: HashMap<u64, Outcome> = HashMap::new();
    let mut order: VecDeque<u64> = VecDeque::new();
    let mut hw = Hardware {
        episode: u64::MAX,
        clock_us: 0,
        left: mission.initial(),
    };
    for r in recovery.records.iter().rev().take(CACHE) {
        done.insert(r.command_id, to_outcome(r, hash, mission.resources.len()));
        order.push_front(r.command_id);
    }
    if let Some(r) = recovery.records.last() {
        hw.episode = r.episode;
        hw.clock_us = r.sim_time_us;
    }
    info!(
        "sim ready on {} (seed {seed}, speed {}, {} perturbations, {} failures, {} outcomes recovered)",
        ns.as_str(),
        args.speed,
        scenario.perturb.len(),
        scenario.failure.len(),
        recovery.records.len()
    );

    let (mut executed, mut repeats, mut rejected) = (0u64, 0u64, 0u64);
    let mut session = waiter.session()?;
    while !stop.stopped() {
        while let Some(cmd) = commands.try_recv()? {
            if let Err(e) = cmd.validate(&ex) {
                rejected += 1;
                warn!("sim rejected command {}: {e}", cmd.command_id);
                continue;
            }
            if let Some(o) = done.get(&cmd.command_id) {
                repeats += 1;
                info!(
                    "sim: command {} is a repeat; answering the recorded outcome",
                    cmd.command_id
                );
                outcomes.send(&crate::renewal::with_renewal(&rm, seed, &cmd, *o))?;
                continue;
            }
            testhook::point("received");
            let mut out = execute(&mission, &scenario, seed, &cmd, &mut hw, args.speed);
            if rm.extended() {
                out = crate::renewal::with_renewal(&rm, seed, &cmd, out);
                hw.left = crate::renewal::left_after(&rm, &cmd, &out);
            }
            let rec = Executed {
                command_id: cmd.command_id,
                episode: cmd.episode,
                status: out.status,
                quality_out: out.quality_out,
                used: out.used,
                sim_time_us: out.sim_time_us,
            };
            journal
                .append(&rec)
                .context("appending to the sim journal")?;
            executed += 1;
            done.insert(cmd.command_id, out);
            order.push_back(cmd.command_id);
            if order.len() > CACHE {
                if let Some(old) = order.pop_front() {
                    done.remove(&old);
                }
            }
            testhook::point("executed");
            outcomes.send(&out)?;
            let t = Telemetry::new(
                hash,
                hw.episode,
                hw.clock_us,
                executed,
                repeats,
                rejected,
                &hw.left,
            );
            let _ = telemetry.send(&t);
        }
        heartbeat::beat();
        session.wait_until(IDLE, || commands.has_data().unwrap_or(true))?;
    }
    info!("sim stopping: {executed} commands executed, {repeats} repeats answered, {rejected} rejected");
    Ok(())
}

fn execute(
    mission: &Mission,
    scenario: &Scenario,
    seed: u64,
    cmd: &Command,
    hw: &mut Hardware,
    speed: f64,
) -> Outcome {
    if cmd.episode != hw.episode {
        hw.episode = cmd.episode;
        hw.clock_us = 0;
    }
    let s = sample(mission, scenario, seed, cmd);
    let n = mission.resources.len();
    let seconds = clock_resource(mission).map(|c| s.used[c]).unwrap_or(0);
    let duration_us = seconds.saturating_mul(1_000_000);
    if speed > 0.0 && duration_us > 0 {
        // Real time: sleep in slices, beating, so a long module is not taken for a hang.
        let total = Duration::from_micros((duration_us as f64 / speed) as u64)
            .min(Duration::from_secs(600));
        let start = std::time::Instant::now();
        while let Some(left) = total.checked_sub(start.elapsed()).filter(|d| !d.is_zero()) {
            std::thread::sleep(left.min(Duration::from_millis(20)));
            heartbeat::beat();
        }
    }
    hw.clock_us = hw.clock_us.saturating_add(duration_us);
    hw.left = (0..n)
        .map(|i| cmd.resources_before[i].saturating_sub(s.used[i]))
        .collect();
    if s.status != OutcomeStatus::Ok {
        info!(
            "sim: command {} ({:?}) quality {} used {:?}",
            cmd.command_id,
            s.status,
            s.quality_out,
            &s.used[..n]
        );
    }
    Outcome::new(cmd, s.status, s.quality_out, &s.used[..n], hw.clock_us)
}

fn to_outcome(r: &Executed, hash: u64, n: usize) -> Outcome {
    Outcome {
        version: rover_transport::msg::PROTOCOL_VERSION,
        status: r.status,
        mission_hash: hash,
        command_id: r.command_id,
        episode: r.episode,
        quality_out: r.quality_out,
        n_resources: n as u32,
        used: r.used,
        sim_time_us: r.sim_time_us,
        // Not journaled: `crate::renewal::with_renewal` re-derives it on a repeat.
        renewed: [0; MAX_RESOURCES],
    }
}
