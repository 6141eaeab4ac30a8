//! Bad input injected into a RUNNING process set ("bad input at every
//! boundary"): `rover fault-inject` (tests/programs: a purpose-made role of the rover
//! binary) publishes malformed and out-of-range messages on the real service names
//! of the set, and libraries with a bad checksum, another mission's hash or a foreign
//! format version. Each must be refused with one log line by its receiver, counted
//! in the summary's `refusals`, and change nothing: the mission completes with the
//! journal invariants and the controller keeps serving the library it held.

mod programs;

use std::path::Path;
use std::process::Command;

use programs::journal_check::{check_run_dir, check_sim_journal, check_summary, log_lines};
use programs::up::{finish, spawn_new, wait_journal};
use programs::*;
use rover_executive::record::{DecisionSource, Record};
use rover_journal::Journal;

const RUNS: u64 = 40;

/// Run a mission, inject `what` mid-mission, finish; returns (summary, sent).
fn inject(tag: &str, what: &str, count: u64) -> (serde_json::Value, u64, TempDir) {
    let d = TempDir::new(tag);
    let run_dir = d.path().join("run");
    let up = spawn_new(&run_dir, RUNS, 11, &[]);
    // Mid-mission: some steps journaled (the library is in the store by then).
    assert!(wait_journal(&run_dir, 2500), "the mission did not start");
    let out = Command::new(rover())
        .args([
            "fault-inject",
            "--what",
            what,
            "--count",
            &count.to_string(),
        ])
        .arg("--run-dir")
        .arg(&run_dir)
        .output()
        .expect("run rover fault-inject");
    assert!(
        out.status.success(),
        "fault-inject failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sent: u64 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
    let summary = finish(up, &run_dir);
    let facts = check_run_dir(&run_dir, RUNS);
    check_summary(&summary, &facts);
    check_sim_journal(&run_dir);
    eprintln!("{what}: {sent} sent, refusals {}", summary["refusals"]);
    (summary, sent, d)
}

fn refusals(summary: &serde_json::Value, role: &str) -> u64 {
    summary["refusals"][role].as_u64().unwrap_or(0)
}

#[test]
fn malformed_commands_are_refused_by_the_sim() {
    let (summary, sent, d) = inject("inj-command", "command", 27);
    let run_dir = d.path().join("run");
    // One line per refused message (a message can be lost to the topic's safe
    // overflow on a loaded machine, never accepted: the journal checks passed).
    let n = log_lines(&run_dir, "sim", "sim rejected command") as u64;
    assert!(n >= 1 && n <= sent, "{n} refusals of {sent}");
    assert_eq!(refusals(&summary, "sim"), n, "{summary}");
}

#[test]
fn forged_outcomes_are_refused_by_the_executive() {
    let (summary, sent, d) = inject("inj-outcome", "outcome", 24);
    let run_dir = d.path().join("run");
    assert!(sent > 0);
    // A forged answer that arrives after the real one is a stale answer (dropped
    // quietly when its header is good); every one that arrives first is refused.
    let n = log_lines(&run_dir, "executive", "executive rejected an outcome");
    assert!(n >= 1, "no forged outcome was refused ({sent} sent)");
    assert!(refusals(&summary, "executive") >= 1, "{summary}");
}

#[test]
fn forged_progress_is_refused_by_rover_up_and_the_compiler() {
    // Each forged message claims "all runs done"; had one been taken, `rover up`
    // would have ended early and the journal check (every run complete) would fail.
    let (summary, sent, d) = inject("inj-progress", "progress", 24);
    let run_dir = d.path().join("run");
    let up = summary["refusals"]["up"].as_u64().unwrap();
    assert!(up >= 1 && up <= sent, "{summary}");
    assert!(log_lines(&run_dir, "compiler", "compiler rejected a progress message") >= 1);
}

#[test]
fn malformed_decision_requests_are_refused_by_the_controller() {
    let (summary, sent, d) = inject("inj-decision", "decision", 24);
    let run_dir = d.path().join("run");
    let n = log_lines(
        &run_dir,
        "controller",
        "controller rejected decision request",
    ) as u64;
    assert!(n >= 1 && n <= sent, "{n} refusals of {sent}");
    assert_eq!(refusals(&summary, "controller"), n, "{summary}");
}

/// The epochs the controller's decisions came from.
fn controller_epochs(run_dir: &Path) -> std::collections::BTreeSet<u64> {
    Journal::<Record>::read(&run_dir.join("journal"))
        .unwrap()
        .records
        .iter()
        .filter_map(|r| match r {
            Record::Step(s) if s.source == DecisionSource::Controller => Some(s.epoch),
            _ => None,
        })
        .collect()
}

fn bad_library(tag: &str, what: &str, why: &str) {
    let (summary, sent, d) = inject(tag, what, 6);
    let run_dir = d.path().join("run");
    // The controller and the executive (its fallback copy) each refused every one.
    let c = log_lines(&run_dir, "controller", "controller refused a library");
    let e = log_lines(&run_dir, "executive", "executive refused a library");
    assert!(
        c >= 1 && e >= 1,
        "controller {c}, executive {e} refusals of {sent}"
    );
    let lines: String = std::fs::read_to_string(run_dir.join("logs/controller.log")).unwrap();
    assert!(
        lines
            .lines()
            .filter(|l| l.contains("refused a library"))
            .all(|l| l.contains(why)),
        "refusal reason should say {why:?}"
    );
    // It kept serving its library: no switch to a forged epoch (all > 1000).
    let epochs = controller_epochs(&run_dir);
    assert!(!epochs.is_empty(), "the controller answered no decision");
    assert!(
        epochs.iter().all(|&e| e < 1000),
        "served a forged library: {epochs:?}"
    );
    assert_eq!(summary["library_switches"].as_u64(), Some(0), "{summary}");
}

#[test]
fn a_library_with_a_bad_checksum_is_refused_and_the_old_one_kept() {
    bad_library("inj-lib-crc", "library-checksum", "checksum");
}

#[test]
fn a_library_of_another_mission_is_refused_and_the_old_one_kept() {
    bad_library("inj-lib-hash", "library-hash", "mission");
}

#[test]
fn a_library_of_a_foreign_format_version_is_refused_and_the_old_one_kept() {
    bad_library("inj-lib-version", "library-version", "version");
}
