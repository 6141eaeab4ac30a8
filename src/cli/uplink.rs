//! `rover uplink PLAN.toml`: send a plan update to a running process set. The
//! activities the executive has not started yet are replaced by the file's `[[plan]]`
//! entries, between two activities. Waits until the executive acknowledges it.

use crate::outln;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use rover_model::mission;
use rover_transport::msg::{Expect, PlanUpdate, Progress};
use rover_transport::{create_node, Namespace, Receiver, Role, Sender, Topic, WaitMode, Waiter};

use super::user_error;

#[derive(clap::Args)]
pub struct Args {
    /// Plan file: `[[plan]]` tables naming the mission's activities.
    pub plan: PathBuf,
    /// Run directory of the running set (default: the newest under runs/).
    #[arg(long)]
    pub run_dir: Option<PathBuf>,
    /// Seconds to wait for the executive to apply the update.
    #[arg(long, default_value_t = 30)]
    pub timeout_s: u64,
    /// Print JSON instead of human output.
    #[arg(long)]
    pub json: bool,
}

fn newest_run_dir() -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir("runs")
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("set.json").is_file())
        .collect();
    dirs.sort_by_key(|p| {
        std::fs::metadata(p.join("set.json"))
            .and_then(|m| m.modified())
            .ok()
    });
    dirs.pop()
}

fn read_set(run_dir: &Path) -> anyhow::Result<(String, PathBuf)> {
    let path = run_dir.join("set.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        user_error(format!(
            "{} is not a running set's directory: {e}",
            run_dir.display()
        ))
    })?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let ns = v["ns"].as_str().context("set.json has no ns")?.to_string();
    let mission = PathBuf::from(v["mission"].as_str().context("set.json has no mission")?);
    Ok((ns, mission))
}

/// Whether the executive of the set `ns` is alive: a process `rover executive ...
/// --ns NS` (the supervisor spawns each role with its namespace on the command line).
fn executive_running(ns: &str) -> bool {
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return true; // cannot tell: let the wait decide
    };
    procs.flatten().any(|e| {
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            return false;
        };
        let args: Vec<&[u8]> = cmd.split(|&b| b == 0).collect();
        args.get(1) == Some(&&b"executive"[..])
            && args
                .windows(2)
                .any(|w| w[0] == b"--ns" && w[1] == ns.as_bytes())
    })
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let run_dir = match &args.run_dir {
        Some(d) => d.clone(),
        None => newest_run_dir()
            .ok_or_else(|| user_error("no running set found under runs/; give --run-dir"))?,
    };
    let (ns, mission_path) = read_set(&run_dir)?;
    // A finished or killed set leaves its set.json: without this, the update waited
    // the whole --timeout-s for an executive that was not there.
    if !executive_running(&ns) {
        return Err(user_error(format!(
            "no process set is running in {} (no executive of namespace {ns}); nothing to uplink to",
            run_dir.display()
        )));
    }
    // Extension files too: the set runs on their wire mission and hash.
    let rm =
        rover_model::wire::load(Some(&mission_path)).map_err(|e| user_error(format!("{e}")))?;
    let m = rm.wire.clone();
    let text = std::fs::read_to_string(&args.plan)
        .map_err(|e| user_error(format!("cannot read plan {}: {e}", args.plan.display())))?;
    let plan = mission::plan_from_str(&text, &args.plan.display().to_string(), &m)
        .map_err(|e| user_error(format!("{e}")))?;
    let hash = rm.hash;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let update_id = (now.as_nanos() as u64).max(1);
    let update =
        PlanUpdate::new(hash, update_id, &plan).map_err(|e| user_error(format!("plan: {e}")))?;

    let ns = Namespace::new(&ns)?;
    let node = create_node(Role::Monitor).context("creating the iceoryx2 node")?;
    let progress = Receiver::<Progress>::open(&node, &ns, Topic::PROGRESS)?;
    let sender = Sender::<PlanUpdate>::open(&node, &ns, Topic::UPLINK, &[Role::Executive])?;
    let waiter = Waiter::open(&node, &ns, Role::Monitor, WaitMode::Block, Duration::ZERO)?;
    sender.send(&update)?;
    let ex = Expect::new(&m, hash);
    let start = Instant::now();
    let timeout = Duration::from_secs(args.timeout_s);
    // The publisher's data leaves with this process: stay until the executive says
    // it applied the update (Progress::last_update_id).
    let applied = loop {
        if start.elapsed() > timeout {
            break None;
        }
        let got = waiter.wait_for(
            Duration::from_millis(100),
            || -> anyhow::Result<Option<(Progress, Vec<rover_model::PlanEntry>)>> {
                while let Some(p) = progress.try_recv()? {
                    match p.validate(&ex) {
                        Ok(inforce) if p.last_update_id == update_id => {
                            return Ok(Some((p, inforce)))
                        }
                        _ => {}
                    }
                }
                Ok(None)
            },
        )?;
        if got.is_some() {
            break got;
        }
        let _ = sender.update_connections();
    };
    match applied {
        Some((p, inforce)) => {
            // The executive may have repaired an infeasible update: the plan
            // in force then differs from what was sent.
            let rest = inforce.get(p.plan_position as usize..).unwrap_or_default();
            let repaired = rest != plan.as_slice();
            if args.json {
                outln!(
                    "{}",
                    serde_json::json!({"applied": true, "update_id": update_id, "plan_version": p.plan_version,
                        "position": p.plan_position, "activities": plan.len(), "repaired": repaired,
                        "activities_in_force": rest.len()})
                )?;
            } else {
                if repaired {
                    outln!(
                        "the executive repaired the update (see its log and the summary's repairs): {} of {} activities in force",
                        rest.len(),
                        plan.len()
                    )?;
                }
                outln!(
                    "plan update {update_id} applied at plan position {} ({} activities, plan version {})",
                    p.plan_position,
                    plan.len(),
                    p.plan_version
                )?;
            }
            Ok(ExitCode::SUCCESS)
        }
        None => anyhow::bail!("the executive did not apply the update within {timeout:?}"),
    }
}
