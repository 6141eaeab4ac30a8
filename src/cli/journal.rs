//! `rover journal RUN_DIR [--json]`: what a run's journal holds, read without touching
//! it (the same scan a resume does).
//!
//! `--json` prints `{"records": {kind: n}, "episodes", "steps", "duplicates",
//! "last_good_offset"}` and more: `episodes` counts the episodes started,
//! `episodes_ended` those finished, `steps` the level steps journaled (base and
//! extension), `duplicates` the steps journaled more than once (the same episode,
//! plan position, level and attempt, or the same command id completed twice: 0 in
//! every sound run), `last_good_offset` the byte offset just past the last good
//! record (where a resumed executive appends; equal to `bytes` when the journal is
//! clean), `truncated_bytes` and `damage` what a resume would discard and why.
//! The journal format is described in `docs/journal-format.md`.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use rover_executive::record::ExtRecord;
use rover_executive::record::Record;
use rover_journal::{Journal, Recovery};
use serde::Serialize;

use crate::cli::user_error;
use crate::outln;

/// Inspect the journal of a run directory.
#[derive(clap::Args)]
pub struct Args {
    /// Run directory of `rover up` (or the journal file itself).
    pub run_dir: PathBuf,
    /// Print the figures as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What the journal holds (the `--json` output).
#[derive(Debug, Serialize, PartialEq)]
pub struct Inspection {
    pub journal: String,
    pub bytes: u64,
    /// Records by kind (only kinds present).
    pub records: BTreeMap<&'static str, u64>,
    pub episodes: u64,
    pub episodes_ended: u64,
    pub steps: u64,
    pub duplicates: u64,
    pub last_good_offset: u64,
    pub truncated_bytes: u64,
    pub damage: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let path = journal_path(&args.run_dir)?;
    let bytes = std::fs::metadata(&path)
        .map_err(|e| user_error(format!("cannot read {}: {e}", path.display())))?
        .len();
    let rec = Journal::<Record>::read(&path).map_err(|e| user_error(e.to_string()))?;
    let i = inspect(&path, bytes, &rec);
    if args.json {
        outln!("{}", serde_json::to_string(&i)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    let state = match &i.damage {
        None => "clean".to_string(),
        Some(why) => format!(
            "damaged: {} bytes after the last good record would be discarded ({why})",
            i.truncated_bytes
        ),
    };
    outln!(
        "journal           {} ({} bytes, {state})",
        i.journal,
        i.bytes
    )?;
    let kinds: Vec<String> = i.records.iter().map(|(k, n)| format!("{k} {n}")).collect();
    let total: u64 = i.records.values().sum();
    outln!("records           {total}: {}", kinds.join(", "))?;
    outln!(
        "episodes          {} started, {} ended",
        i.episodes,
        i.episodes_ended
    )?;
    let dup = match i.duplicates {
        0 => "no step or command twice".to_string(),
        n => format!("{n} DUPLICATE step(s) or command(s)"),
    };
    outln!("steps             {} ({dup})", i.steps)?;
    outln!("last good offset  {}", i.last_good_offset)?;
    Ok(ExitCode::SUCCESS)
}

/// The journal of `arg`: `arg/journal` for a run directory, `arg` for a file.
fn journal_path(arg: &Path) -> anyhow::Result<PathBuf> {
    if arg.is_file() {
        return Ok(arg.to_path_buf());
    }
    if !arg.is_dir() {
        return Err(user_error(format!(
            "{}: no such run directory",
            arg.display()
        )));
    }
    let p = arg.join(rover_executive::JOURNAL);
    if !p.is_file() {
        return Err(user_error(format!(
            "{} has no journal (not a run directory of `rover up`, or the run never started)",
            arg.display()
        )));
    }
    Ok(p)
}

/// The record kinds, as named in the output.
fn kind(r: &Record) -> &'static str {
    match r {
        Record::Start { .. } => "start",
        Record::EpisodeStart { .. } => "episode_start",
        Record::PlanChange { .. } => "plan_change",
        Record::Commanded { .. } => "commanded",
        Record::Step(_) => "step",
        Record::ActivityDone { .. } => "activity_done",
        Record::EpisodeEnd { .. } => "episode_end",
        Record::Ext(ExtRecord::Step(_)) => "ext_step",
        Record::Ext(ExtRecord::Repair(_)) => "ext_repair",
        Record::Ext(ExtRecord::Graph(_)) => "ext_graph",
        Record::Ext(ExtRecord::Order(_)) => "ext_order",
    }
}

/// Count what `rec` (the scan of `path`, a file of `bytes` bytes) holds.
pub fn inspect(path: &Path, bytes: u64, rec: &Recovery<Record>) -> Inspection {
    let mut records = BTreeMap::new();
    let (mut episodes, mut ended, mut steps, mut duplicates) = (HashSet::new(), 0, 0, 0);
    // (episode, position, level, attempt): a level is journaled once per attempt.
    let mut seen = HashSet::new();
    let mut commands = HashSet::new();
    for r in &rec.records {
        *records.entry(kind(r)).or_insert(0u64) += 1;
        let step = match r {
            Record::EpisodeStart { episode } => {
                episodes.insert(*episode);
                None
            }
            Record::EpisodeEnd { .. } => {
                ended += 1;
                None
            }
            Record::Step(s) => Some((s, 0)),
            Record::Ext(e) => e.step().map(|x| (&x.step, x.attempt)),
            _ => None,
        };
        if let Some((s, attempt)) = step {
            steps += 1;
            let twice = !seen.insert((s.episode, s.position, s.level, attempt))
                || (s.command_id != 0 && !commands.insert(s.command_id));
            duplicates += u64::from(twice);
        }
    }
    Inspection {
        journal: path.display().to_string(),
        bytes,
        records,
        episodes: episodes.len() as u64,
        episodes_ended: ended,
        steps,
        duplicates,
        last_good_offset: bytes.saturating_sub(rec.truncated_bytes),
        truncated_bytes: rec.truncated_bytes,
        damage: rec.reason.clone(),
    }
}
