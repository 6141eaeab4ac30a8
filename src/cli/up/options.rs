//! The options of a run, recorded in `RUN_DIR/run.json` when it starts, and
//! `--resume RUN_DIR`: reading them back, checking the run directory is resumable
//! (a journal of the same mission), and saying what the journal scan found.

use std::path::{Path, PathBuf};

use rover_executive::record::Record;
use rover_journal::Journal;
use rover_model::wire;
use serde::{Deserialize, Serialize};
use tracing::{info, warn};

use super::Args;
use crate::cli::user_error;

/// File of the run's options in the run directory.
pub const RUN_OPTIONS: &str = "run.json";
/// Version of `run.json`.
const FORMAT: u32 = 1;

/// What shapes a run (everything `--resume` must reproduce).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunOptions {
    pub format: u32,
    pub mission_name: String,
    pub mission_hash: u64,
    pub runs: u64,
    pub seed: u64,
    pub policy: String,
    pub scenario: Option<PathBuf>,
    pub store: Option<PathBuf>,
    pub speed: f64,
    pub wait: String,
    pub spin_us: u64,
    pub deadline_us: u64,
    /// `--order` (absent in files written before it: the default).
    #[serde(default = "dynamic")]
    pub order: String,
    /// xxh3 of the options above (this struct serialised with `checksum: None`), in
    /// hex: `--resume` refuses a file whose options changed since the run started (a
    /// resumed run with another seed or policy would silently be another run). Absent
    /// in files written before it, which are resumed unchecked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
    /// `--cpu-budget` / `--mem-budget` (absent in files written before them: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_budget: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mem_budget: Option<String>,
}

fn dynamic() -> String {
    "dynamic".into()
}

impl RunOptions {
    /// The options of `args` (paths already absolute) for a mission.
    pub fn of(args: &Args, mission_name: &str, mission_hash: u64) -> RunOptions {
        RunOptions {
            format: FORMAT,
            mission_name: mission_name.to_string(),
            mission_hash,
            runs: args.runs,
            seed: args.seed,
            policy: args.policy.clone(),
            scenario: args.scenario.clone(),
            store: args.store.clone(),
            speed: args.speed,
            wait: args.wait.to_string(),
            spin_us: args.spin_us,
            deadline_us: args.deadline_us,
            order: args.order.clone(),
            checksum: None,
            cpu_budget: args.cpu_budget.clone(),
            mem_budget: args.mem_budget.clone(),
        }
    }

    /// The checksum of the options (whatever `checksum` holds).
    fn digest(&self) -> String {
        let bare = RunOptions {
            checksum: None,
            ..self.clone()
        };
        // Serialising a plain struct of numbers and strings cannot fail.
        let text = serde_json::to_string(&bare).unwrap_or_default();
        format!("{:016x}", xxhash_rust::xxh3::xxh3_64(text.as_bytes()))
    }

    pub fn write(&self, run_dir: &Path) -> anyhow::Result<()> {
        let path = run_dir.join(RUN_OPTIONS);
        let sealed = RunOptions {
            checksum: Some(self.digest()),
            ..self.clone()
        };
        std::fs::write(&path, serde_json::to_string_pretty(&sealed)?)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
    }

    /// `Err(found checksum)` when the file's options are not those it was written with.
    fn check(&self) -> Result<(), String> {
        match &self.checksum {
            Some(c) if *c != self.digest() => Err(c.clone()),
            _ => Ok(()),
        }
    }
}

/// What the journal scan before a resume found.
#[derive(Debug, Clone, Serialize)]
pub struct JournalScan {
    /// Good records (what the executive resumes from).
    pub records: usize,
    /// Bytes after the last good record, which the executive discards.
    pub truncated_bytes: u64,
    /// Why (torn tail, checksum mismatch, ...); `None` when the journal is clean.
    pub reason: Option<String>,
}

/// A resume in progress.
#[derive(Debug, Clone)]
pub struct Resume {
    pub scan: JournalScan,
}

/// Turn the command line into the options of the run: as given for a new run, or
/// those recorded in the run directory for `--resume`.
pub fn resolve(args: Args) -> anyhow::Result<(Args, Option<Resume>)> {
    let Some(dir) = args.resume.clone() else {
        if let Some(d) = &args.run_dir {
            let journal = d.join(rover_executive::JOURNAL);
            if std::fs::metadata(&journal).is_ok_and(|m| m.len() > 0) {
                return Err(user_error(format!(
                    "{} already holds a journal; continue that run with `rover up --resume {}` or pick another --run-dir",
                    d.display(),
                    d.display()
                )));
            }
        }
        return Ok((args, None));
    };
    if !dir.is_dir() {
        return Err(user_error(format!(
            "cannot resume {}: no such run directory",
            dir.display()
        )));
    }
    let dir = dir.canonicalize().unwrap_or(dir);
    let jpath = dir.join(rover_executive::JOURNAL);
    if !jpath.is_file() {
        return Err(user_error(format!(
            "cannot resume {}: it has no journal (nothing to resume)",
            dir.display()
        )));
    }
    let opts_path = dir.join(RUN_OPTIONS);
    let text = std::fs::read_to_string(&opts_path).map_err(|e| {
        user_error(format!(
            "cannot resume {}: cannot read {RUN_OPTIONS} ({e}); was it started by `rover up`?",
            dir.display()
        ))
    })?;
    let opts: RunOptions = serde_json::from_str(&text).map_err(|e| {
        user_error(format!(
            "cannot resume {}: {} is damaged: {e}",
            dir.display(),
            opts_path.display()
        ))
    })?;
    if opts.format != FORMAT {
        return Err(user_error(format!(
            "cannot resume {}: {RUN_OPTIONS} has format {}, this build reads {FORMAT}",
            dir.display(),
            opts.format
        )));
    }
    if opts.check().is_err() {
        return Err(user_error(format!(
            "cannot resume {}: its {RUN_OPTIONS} changed since the run started (its checksum does not match its options); the run can only continue with the options it started with",
            dir.display()
        )));
    }
    let mission_file = dir.join("mission.toml");
    // wire: the hash a run records is its wire hash (the base model hash for a
    // base mission, mixed with the extension data otherwise).
    let run_mission = wire::load(Some(&mission_file))
        .map_err(|e| user_error(format!("cannot resume {}: {e}", dir.display())))?;
    if run_mission.hash != opts.mission_hash {
        return Err(user_error(format!(
            "cannot resume {}: its mission.toml changed since the run started (hash {:#x}, run.json says {:#x})",
            dir.display(),
            run_mission.hash,
            opts.mission_hash
        )));
    }
    if let Some(given) = &args.mission {
        let m = wire::load(Some(given)).map_err(|e| user_error(format!("{e}")))?;
        if m.hash != opts.mission_hash {
            return Err(user_error(format!(
                "cannot resume {}: it is a run of mission `{}` (hash {:#x}), not of {} (mission `{}`, hash {:#x})",
                dir.display(),
                opts.mission_name,
                opts.mission_hash,
                given.display(),
                m.mission.name,
                m.hash
            )));
        }
    }
    let scan = scan_journal(&jpath, opts.mission_hash, opts.runs)?;
    match &scan.reason {
        None => info!(
            "resuming {}: journal clean, {} records",
            dir.display(),
            scan.records
        ),
        Some(reason) => warn!(
            "resuming {}: journal damaged; recovering up to the last good record ({} records kept, {} bytes discarded): {reason}",
            dir.display(),
            scan.records,
            scan.truncated_bytes
        ),
    }
    let wait = opts.wait.parse().map_err(|e| {
        user_error(format!(
            "cannot resume {}: wait mode `{}` in {RUN_OPTIONS}: {e}",
            dir.display(),
            opts.wait
        ))
    })?;
    let resumed = Args {
        mission: Some(mission_file),
        runs: opts.runs,
        seed: opts.seed,
        policy: opts.policy,
        json: args.json,
        run_dir: Some(dir),
        scenario: opts.scenario,
        speed: opts.speed,
        wait,
        spin_us: opts.spin_us,
        deadline_us: opts.deadline_us,
        store: opts.store,
        order: opts.order,
        cpu_budget: opts.cpu_budget,
        mem_budget: opts.mem_budget,
        train_on_board: args.train_on_board,
        timeout_s: args.timeout_s,
        resume: args.resume,
    };
    Ok((resumed, Some(Resume { scan })))
}

/// Read the journal (without touching it) and check it belongs to the mission.
fn scan_journal(path: &Path, mission_hash: u64, runs: u64) -> anyhow::Result<JournalScan> {
    let rec =
        Journal::<Record>::read(path).map_err(|e| user_error(format!("cannot resume: {e}")))?;
    if let Some(Record::Start {
        mission_hash: found,
        runs: journaled,
    }) = rec.records.first()
    {
        if *journaled != runs {
            return Err(user_error(format!(
                "cannot resume: the journal {} is of a run of {journaled} episode(s), {RUN_OPTIONS} says {runs}",
                path.display()
            )));
        }
        if *found != mission_hash {
            return Err(user_error(format!(
                "cannot resume: the journal {} belongs to another mission (hash {found:#x}, the run's is {mission_hash:#x})",
                path.display()
            )));
        }
    }
    Ok(JournalScan {
        records: rec.records.len(),
        truncated_bytes: rec.truncated_bytes,
        reason: rec.reason,
    })
}
