//! `rover fault-inject` (hidden): publishes bad input on the real services of a
//! RUNNING process set, for the fault tests (issue 6, "bad input at every boundary").
//!
//! It reads the set's namespace from `RUN_DIR/set.json` and the mission from
//! `RUN_DIR/mission.toml`, then sends `--count` messages of the kind `--what`, every
//! `--every-ms`, cycling through its variants. Every message is built to FAIL its
//! receiver's validation in exactly one way (none may be accepted: a forged valid
//! command would be executed), so each must be refused with one log line:
//!
//! - `command`: to the sim (bad version, wrong mission hash, activity, level, module,
//!   quality or plan position out of range, resources above the allocation, wrong
//!   resource count), with command ids the executive never uses;
//! - `outcome`: to the executive, forged answers to the commands it really sends
//!   (quality, status, resources used, episode, version, hash out of range);
//! - `progress`: to `rover up` and the compiler, forged "all runs done" messages each
//!   broken in one field (a valid one would end the runs early);
//! - `decision`: requests to the controller with bad fields;
//! - `library-checksum`, `library-hash`, `library-version`: the library in force (from
//!   the store on disk) re-published with a newer epoch and a bad checksum, another
//!   mission's hash (checksum fixed up) or a foreign format version (checksum fixed up).

use crate::{errln, outln};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context};
use rover_model::library::checksum::blob_checksum;
use rover_model::library::layout::{H_CHECKSUM, H_EPOCH, H_MISSION_HASH, H_MODE, H_VERSION};
use rover_model::msg::{
    Command, DecisionRequest, LibraryHeaderMsg, Outcome, OutcomeStatus, Progress, RunState,
    MAX_PLAN, PROTOCOL_VERSION,
};
use rover_model::transport::{
    create_node, store, DecisionClient, LibraryPublisher, Namespace, Receiver, Role, Sender, Topic,
    WaitMode,
};
use rover_model::{Mission, MAX_RESOURCES};

#[derive(clap::Args, Debug)]
pub struct InjectArgs {
    /// Run directory of the running set (set.json, mission.toml, library store).
    #[arg(long)]
    run_dir: PathBuf,
    /// command, outcome, progress, decision, library-checksum, library-hash,
    /// library-version.
    #[arg(long)]
    what: String,
    #[arg(long, default_value_t = 20)]
    count: u64,
    #[arg(long, default_value_t = 10)]
    every_ms: u64,
}

pub fn run(a: InjectArgs) -> anyhow::Result<ExitCode> {
    let set: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(a.run_dir.join("set.json")).context("reading set.json")?,
    )
    .context("parsing set.json")?;
    let ns = set["ns"].as_str().context("set.json has no ns")?;
    let ns = Namespace::new(ns)?;
    let mission = rover_model::mission::load(&a.run_dir.join("mission.toml"))?;
    let hash = mission.model_hash();
    let node = create_node(Role::Monitor).context("creating the injector's node")?;
    let every = Duration::from_millis(a.every_ms);
    let sent = match a.what.as_str() {
        "command" => {
            let tx = Sender::<Command>::open(&node, &ns, Topic::COMMAND, &[Role::Sim])?;
            let mut n = 0;
            for i in 0..a.count {
                tx.send(&bad_command(&mission, hash, i))?;
                n += 1;
                std::thread::sleep(every);
            }
            n
        }
        "outcome" => {
            // Forge an answer to each real command as it goes by.
            let rx = Receiver::<Command>::open(&node, &ns, Topic::COMMAND)?;
            let tx = Sender::<Outcome>::open(&node, &ns, Topic::OUTCOME, &[Role::Executive])?;
            let (mut n, mut idle) = (0, 0u64);
            while n < a.count && idle < 30_000 {
                match rx.try_recv()? {
                    Some(cmd) if cmd.mission_hash == hash => {
                        tx.send(&bad_outcome(&cmd, n))?;
                        n += 1;
                    }
                    Some(_) => {}
                    None => {
                        idle += 1;
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            }
            n
        }
        "progress" => {
            let tx = Sender::<Progress>::open(
                &node,
                &ns,
                Topic::PROGRESS,
                &[Role::Compiler, Role::Monitor],
            )?;
            let mut n = 0;
            for i in 0..a.count {
                tx.send(&bad_progress(&mission, hash, i)?)?;
                n += 1;
                std::thread::sleep(every);
            }
            n
        }
        "decision" => {
            let client = DecisionClient::open(&node, &ns, WaitMode::Block, Duration::ZERO)?;
            let mut n = 0;
            for i in 0..a.count {
                let req = bad_request(&mission, hash, i);
                let pending = client.send(&req)?;
                // The answer (Rejected) is not needed; wait a little so the request
                // is not dropped with its pending handle before it is served.
                let _ = client.wait(&pending, Duration::from_millis(20));
                n += 1;
                std::thread::sleep(every);
            }
            n
        }
        kind @ ("library-checksum" | "library-hash" | "library-version") => {
            // The compiler saves to the store right after publishing: wait for it.
            let start = std::time::Instant::now();
            let (pv, blob) = loop {
                if let (Some(found), _) = store::load_latest(&a.run_dir) {
                    break found;
                }
                if start.elapsed() > Duration::from_secs(60) {
                    bail!("no library in the run's store after 60 s");
                }
                std::thread::sleep(Duration::from_millis(20));
            };
            let publisher = LibraryPublisher::open(&node, &ns, blob.len())?;
            let mut n = 0;
            for i in 0..a.count {
                let (header, forged) = bad_library(kind, &blob, hash, pv, i)?;
                publisher.publish_bytes(header, &forged)?;
                n += 1;
                std::thread::sleep(every);
            }
            n
        }
        other => bail!("unknown --what {other}"),
    };
    outln!("{sent}")?;
    errln!("fault-inject: sent {sent} bad {} message(s)", a.what);
    Ok(ExitCode::SUCCESS)
}

fn bad_command(m: &Mission, hash: u64, i: u64) -> Command {
    let n = m.resources.len();
    let mut c = Command {
        version: PROTOCOL_VERSION,
        n_resources: n as u32,
        mission_hash: hash,
        // Far above any id the executive issues.
        command_id: u64::MAX - i,
        episode: 0,
        plan_position: 0,
        activity: 0,
        level: 0,
        module: 1,
        quality_in: 0,
        reserved: 0,
        resources_before: rover_model::msg::to_wire(&m.initial()),
    };
    match i % 9 {
        0 => c.version = PROTOCOL_VERSION + 6,
        1 => c.mission_hash ^= 1,
        2 => c.activity = 999,
        3 => c.level = 999,
        4 => c.module = 999,
        5 => c.quality_in = 999,
        6 => c.resources_before[0] = m.resources[0].initial + 1,
        7 => c.n_resources = (n + 1) as u32,
        _ => c.plan_position = MAX_PLAN as u32 + 5,
    }
    c
}

fn bad_outcome(cmd: &Command, i: u64) -> Outcome {
    let n = cmd.n_resources as usize;
    let mut o = Outcome::new(cmd, OutcomeStatus::Ok, 0, &vec![0; n.min(MAX_RESOURCES)], 0);
    match i % 6 {
        0 => o.quality_out = 999,
        1 => o.status = 99,
        2 => o.used[0] = cmd.resources_before[0] + 1,
        3 => o.episode = o.episode.wrapping_add(1),
        4 => o.version = PROTOCOL_VERSION + 6,
        _ => o.mission_hash ^= 1,
    }
    o
}

fn bad_progress(m: &Mission, hash: u64, i: u64) -> anyhow::Result<Progress> {
    let initial = m.initial();
    let mut p = Progress::new(
        hash,
        RunState::Done,
        1_000_000,
        1_000_000,
        1_000_000,
        1,
        0,
        0,
        &initial,
        &vec![0; initial.len()],
        &m.plan,
    )?;
    match i % 6 {
        0 => p.version = PROTOCOL_VERSION + 6,
        1 => p.mission_hash ^= 1,
        2 => p.state = 99,
        3 => p.n_resources += 1,
        4 => p.resources[0] = m.resources[0].initial + 1,
        _ => p.plan.entries[0].activity = 999,
    }
    Ok(p)
}

fn bad_request(m: &Mission, hash: u64, i: u64) -> DecisionRequest {
    let mut r = DecisionRequest::new(hash, 1 << 40 | i, 1, 0, 0, 0, 0, &m.initial());
    match i % 6 {
        0 => r.version = PROTOCOL_VERSION + 6,
        1 => r.mission_hash ^= 1,
        2 => r.activity = 999,
        3 => r.level = 999,
        4 => r.quality = 999,
        _ => r.resources[0] = m.resources[0].initial + 1,
    }
    r
}

fn put_u64(b: &mut [u8], at: usize, v: u64) {
    b[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

fn get_u64(b: &[u8], at: usize) -> u64 {
    let mut x = [0u8; 8];
    x.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(x)
}

/// The library in force made newer (epoch + 1000 + i, so that it would replace it if
/// accepted) and broken one way.
fn bad_library(
    kind: &str,
    blob: &[u8],
    hash: u64,
    plan_version: u64,
    i: u64,
) -> anyhow::Result<(LibraryHeaderMsg, Vec<u8>)> {
    let mut b = blob.to_vec();
    if b.len() < 128 {
        bail!("library blob too short");
    }
    let epoch = get_u64(&b, H_EPOCH) + 1000 + i;
    put_u64(&mut b, H_EPOCH, epoch);
    let mode = u32::from_le_bytes(b[H_MODE..H_MODE + 4].try_into().context("mode")?);
    match kind {
        "library-checksum" => {
            // Checksum of the original bytes, so it no longer matches; and one bit
            // of a table flipped.
            let last = b.len() - 1;
            b[last] ^= 0x01;
        }
        "library-hash" => {
            put_u64(&mut b, H_MISSION_HASH, hash ^ 0x5a5a);
            let c = blob_checksum(&b);
            put_u64(&mut b, H_CHECKSUM, c);
        }
        _ => {
            b[H_VERSION..H_VERSION + 4].copy_from_slice(&99u32.to_le_bytes());
            let c = blob_checksum(&b);
            put_u64(&mut b, H_CHECKSUM, c);
        }
    }
    // The shared-memory header is right (the mission's hash): the blob is what is bad.
    let header = LibraryHeaderMsg::new(mode, hash, epoch, plan_version, b.len(), 0);
    Ok((header, b))
}
