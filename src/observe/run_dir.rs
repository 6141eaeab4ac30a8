//! A run directory as the operator tools read it: what `rover up` leaves behind
//! (`run.json`, `mission.toml`, the executive's `journal`, `refreshes.jsonl`,
//! `events.jsonl`, `logs/<role>.log`, `summary.json` once the run is over), checked
//! before anything is drawn from it.
//!
//! Refused, with one line each (exit 1): a path that is not a directory, a directory
//! without `run.json` (not a run directory) or with a half-written one, a journal that
//! is not a rover journal or belongs to another mission. A run still in progress is
//! read as far as it got and flagged [`RunDir::live`].

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::Context;
use rover_executive::record::Record;
use rover_journal::{Journal, JournalError};
use rover_model::wire::RoleMission;
use serde::Deserialize;

use crate::cli::user_error;

/// The options `rover up` recorded at the start of the run (`run.json`).
#[derive(Debug, Clone, Deserialize)]
pub struct RunOptions {
    pub mission_name: String,
    pub mission_hash: u64,
    pub runs: u64,
    pub seed: u64,
    pub policy: String,
    /// `--store`: a region store built by `rover compile` (else the compiler builds
    /// one into the run directory).
    #[serde(default)]
    pub store: Option<PathBuf>,
}

/// One line of `refreshes.jsonl` (written by the compiler at every publication).
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
pub struct Refresh {
    pub epoch: u64,
    pub region: u32,
    pub plan_version: u64,
    pub position: u32,
    pub bytes: u64,
    pub reason: String,
}

/// A run directory, read.
pub struct RunDir {
    pub dir: PathBuf,
    pub options: RunOptions,
    /// The mission the run executed (the run directory's own copy).
    pub rm: RoleMission,
    /// Every good record of the journal, in order.
    pub records: Vec<Record>,
    /// Bytes after the last good record (a torn tail: the run is live or was cut).
    pub truncated_bytes: u64,
    /// `summary.json`, written by `rover up` once every run is done.
    pub summary: Option<serde_json::Value>,
    /// An executive holds the journal, or the supervisor is still alive.
    pub live: bool,
    pub refreshes: Vec<Refresh>,
    /// What the supervisor saw: deaths, hangs, restarts, recoveries (`events.jsonl`).
    pub events: Vec<super::events::Event>,
}

impl RunDir {
    pub fn open(dir: &Path) -> anyhow::Result<RunDir> {
        if !dir.is_dir() {
            return Err(user_error(format!(
                "{} is not a run directory (no such directory)",
                dir.display()
            )));
        }
        let run_json = dir.join("run.json");
        let text = std::fs::read_to_string(&run_json).map_err(|_| {
            user_error(format!(
                "{} is not a run directory (no run.json; `rover up` writes one at start)",
                dir.display()
            ))
        })?;
        let options: RunOptions = serde_json::from_str(&text).map_err(|e| {
            user_error(format!(
                "{}: half-written or damaged run.json: {e}",
                dir.display()
            ))
        })?;
        let mission_file = dir.join("mission.toml");
        let mission_text = std::fs::read_to_string(&mission_file).map_err(|_| {
            user_error(format!(
                "{}: half-written run directory (no mission.toml)",
                dir.display()
            ))
        })?;
        let rm = rover_model::wire::parse(&mission_text, &mission_file.display().to_string())
            .map_err(|e| user_error(format!("{}: mission.toml: {e}", dir.display())))?;
        if rm.hash != options.mission_hash {
            return Err(user_error(format!(
                "{}: mission.toml is not the mission run.json names ({})",
                dir.display(),
                options.mission_name
            )));
        }
        let jpath = dir.join(rover_executive::JOURNAL);
        if !jpath.is_file() {
            return Err(user_error(format!(
                "{}: half-written run directory (no journal yet)",
                dir.display()
            )));
        }
        let rec = Journal::<Record>::read(&jpath).map_err(|e| match e {
            JournalError::Io { .. } => anyhow::Error::new(e),
            other => user_error(format!("{}: foreign journal: {other}", dir.display())),
        })?;
        match rec.records.first() {
            Some(Record::Start { mission_hash, .. }) if *mission_hash != options.mission_hash => {
                return Err(user_error(format!(
                    "{}: foreign journal: written for another mission (hash {mission_hash:#x}, run.json says {:#x})",
                    dir.display(),
                    options.mission_hash
                )))
            }
            Some(Record::Start { .. }) | None => {}
            Some(_) => {
                return Err(user_error(format!(
                    "{}: foreign journal: it does not begin with a start record",
                    dir.display()
                )))
            }
        }
        let summary = match std::fs::read_to_string(dir.join("summary.json")) {
            Ok(t) => Some(
                serde_json::from_str(&t)
                    .with_context(|| format!("{}: damaged summary.json", dir.display()))
                    .map_err(|e| user_error(format!("{e:#}")))?,
            ),
            Err(_) => None,
        };
        let live = journal_locked(&jpath) || (summary.is_none() && supervisor_alive(dir));
        Ok(RunDir {
            dir: dir.to_path_buf(),
            options,
            rm,
            records: rec.records,
            truncated_bytes: rec.truncated_bytes,
            summary,
            live,
            refreshes: read_refreshes(dir),
            events: super::events::read(dir),
        })
    }

    /// The mission as the run directory's file says.
    pub fn mission(&self) -> &rover_model::Mission {
        &self.rm.mission
    }

    /// How far the run got, in words (for the page and the error line of a live run).
    pub fn state_line(&self) -> String {
        let done = self
            .records
            .iter()
            .filter(|r| matches!(r, Record::EpisodeEnd { .. }))
            .count();
        let what = if self.live {
            "live (still running)"
        } else if self.summary.is_some() && (done as u64) < self.options.runs {
            "stopped before its last episode"
        } else if self.summary.is_some() {
            "finished"
        } else {
            "interrupted (no summary.json)"
        };
        format!("{what}: {done} of {} episode(s) done", self.options.runs)
    }

    /// Episodes done, for one-line messages.
    pub fn progress_line(&self) -> String {
        let done = self
            .records
            .iter()
            .filter(|r| matches!(r, Record::EpisodeEnd { .. }))
            .count();
        format!("{done} of {} episode(s) done", self.options.runs)
    }
}

/// The executive holds an exclusive lock on the journal while it runs (see
/// `rover_journal`); a shared lock is refused exactly then.
fn journal_locked(path: &Path) -> bool {
    let Ok(f) = File::open(path) else {
        return false;
    };
    matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock))
}

/// The supervisor's pid is part of the set's namespace (`up-<pid>-<millis>`, see
/// `set.json`); between an executive's death and its restart nobody holds the journal.
fn supervisor_alive(dir: &Path) -> bool {
    set_namespace(dir)
        .and_then(|ns| supervisor_pid(&ns))
        .is_some_and(|pid| {
            std::fs::read_to_string(format!("/proc/{pid}/comm")).is_ok_and(|c| c.trim() == "rover")
        })
}

/// The namespace of the set that ran in `dir` (`set.json`).
pub fn set_namespace(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join("set.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v.get("ns")?.as_str().map(str::to_string)
}

/// `up-<pid>-<millis>` -> pid.
pub fn supervisor_pid(ns: &str) -> Option<u32> {
    ns.strip_prefix("up-")?.split('-').next()?.parse().ok()
}

fn read_refreshes(dir: &Path) -> Vec<Refresh> {
    std::fs::read_to_string(dir.join("refreshes.jsonl"))
        .map(|t| {
            t.lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()
        })
        .unwrap_or_default()
}
