//! `rover fault-inject` (test build only): publishes bad input on the real services of
//! a RUNNING process set, for the fault tests (bad input at every process boundary).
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
use rover_transport::msg::forge::{bad_command, bad_outcome, bad_progress, bad_request};
use rover_transport::msg::{Command, LibraryHeaderMsg, Outcome, Progress};
use rover_transport::{
    create_node, store, DecisionClient, LibraryPublisher, Namespace, Receiver, Role, Sender, Topic,
    WaitMode,
};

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
