//! Helpers of the end-to-end tests: run the real `rover` binary, read what it wrote.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rover_executive::record::{DecisionSource, Record};
use rover_journal::Journal;

pub fn rover() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rover"))
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh run directory under the target dir (kept for inspection).
pub fn run_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rover-e2e-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `rover up ... --json --run-dir DIR`: the parsed summary (panics with the output
/// on failure, so a failing test shows why).
pub fn up(args: &[&str], dir: &Path) -> serde_json::Value {
    let out = rover()
        .arg("up")
        .args(args)
        .arg("--json")
        .arg("--run-dir")
        .arg(dir)
        .output()
        .expect("spawning rover up");
    parse(&out)
}

pub fn parse(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "rover up failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("bad JSON ({e}):\n{}", String::from_utf8_lossy(&out.stdout)))
}

pub fn journal(dir: &Path) -> Vec<Record> {
    let rec = Journal::<Record>::read(&dir.join("journal")).expect("reading the journal");
    assert_eq!(
        rec.truncated_bytes, 0,
        "journal has a torn tail: {:?}",
        rec.reason
    );
    rec.records
}

pub fn log(dir: &Path, role: &str) -> String {
    std::fs::read_to_string(dir.join("logs").join(format!("{role}.log"))).unwrap_or_default()
}

pub fn f(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("summary has no number {key}: {v}"))
}

/// Per-episode rewards, decisions and fallback decisions recomputed from the journal.
pub struct FromJournal {
    pub rewards: Vec<f64>,
    pub decisions: u64,
    pub fallbacks: u64,
    pub plan_changes: u64,
}

pub fn from_journal(records: &[Record]) -> FromJournal {
    let mut j = FromJournal {
        rewards: Vec::new(),
        decisions: 0,
        fallbacks: 0,
        plan_changes: 0,
    };
    let mut episode_sum = 0.0;
    for r in records {
        match r {
            Record::EpisodeStart { .. } => episode_sum = 0.0,
            Record::ActivityDone { reward, .. } => episode_sum += reward,
            Record::EpisodeEnd { reward, .. } => {
                assert!(
                    (reward - episode_sum).abs() < 1e-9,
                    "episode reward {reward} != sum of activities {episode_sum}"
                );
                j.rewards.push(*reward);
            }
            Record::Step(s) => {
                j.decisions += 1;
                if s.source != DecisionSource::Controller {
                    j.fallbacks += 1;
                }
            }
            Record::PlanChange { .. } => j.plan_changes += 1,
            _ => {}
        }
    }
    j
}

/// The journal's invariants: every plan step exactly once per episode, resources
/// never negative (u64, and never above the allocation), each command id once.
pub fn check_invariants(records: &[Record], initial: &[u64]) {
    let mut ids = std::collections::HashSet::new();
    let mut seen = std::collections::HashSet::new();
    for r in records {
        if let Record::Step(s) = r {
            assert!(
                seen.insert((s.episode, s.position, s.level)),
                "step {:?} journaled twice",
                (s.episode, s.position, s.level)
            );
            if s.command_id != 0 {
                assert!(
                    ids.insert(s.command_id),
                    "command {} completed twice",
                    s.command_id
                );
            }
            for (a, &i) in s.resources_after.iter().zip(initial) {
                assert!(
                    *a <= i,
                    "resources {:?} above the allocation",
                    s.resources_after
                );
            }
        }
    }
}

/// Journal records of a running set that match `pred`; 0 before the journal exists.
/// Tolerates a torn tail (the executive may be writing it).
pub fn journal_count(dir: &Path, pred: impl Fn(&Record) -> bool) -> usize {
    Journal::<Record>::read(&dir.join("journal"))
        .map(|j| j.records.iter().filter(|r| pred(r)).count())
        .unwrap_or(0)
}

/// Pids of `rover <role> ... --run-dir DIR ...` processes.
pub fn role_pids(dir: &Path, role: &str) -> Vec<u32> {
    let want = dir.display().to_string();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        if args.get(1).map(String::as_str) == Some(role) && args.iter().any(|a| a == &want) {
            out.push(pid);
        }
    }
    out
}

/// SIGKILL one pid; false if it was already gone.
pub fn kill(pid: u32) -> bool {
    Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .unwrap()
        .success()
}

/// For each `(role, at)` in turn: wait until `progress(dir)` reaches `at`, then SIGKILL
/// every process of that role in the set. Returns the kills that landed; panics if the
/// set makes no progress for `patience`.
pub fn kill_at_progress(
    dir: &Path,
    plan: &[(&str, usize)],
    progress: impl Fn(&Path) -> usize,
    patience: std::time::Duration,
) -> u32 {
    let start = std::time::Instant::now();
    let mut kills = 0;
    for &(role, at) in plan {
        while progress(dir) < at {
            assert!(start.elapsed() < patience, "no progress");
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        for pid in role_pids(dir, role) {
            kills += u32::from(kill(pid));
        }
    }
    kills
}

/// `rover up ARGS --json --run-dir DIR` with stdout piped (the summary) and stderr
/// dropped, ready to spawn: for tests that act on the set while it runs.
pub fn up_command(args: &[&str], dir: &Path) -> Command {
    let mut c = rover();
    c.arg("up")
        .args(args)
        .arg("--json")
        .arg("--run-dir")
        .arg(dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null());
    c
}
